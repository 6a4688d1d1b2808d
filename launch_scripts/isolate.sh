# shellcheck shell=bash
# Source me: `farc_isolated CMD ARGS...` runs CMD where its DDS traffic cannot leave the
# machine, the safest way this machine allows:
# 1. already inside a FARC namespace (FARC_NETNS=1, set by tests/netns.sh): as it is;
# 2. if a network namespace can be made (root, or user namespaces): inside tests/netns.sh,
#    a private namespace with only loopback: nothing can be sent to, or heard from, a real
#    interface;
# 3. otherwise: as it is, with a warning on stderr. ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
#    is set in every case, but Fast DDS (rclpy) still sends some multicast out of real
#    interfaces with it, so on a shared network run as root.
# Install and build before calling it: a namespace has no network.
# FARC_NO_NETNS=1 skips the namespace on purpose (case 3 without the warning).

_farc_isolate_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

farc_isolated() {
    export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    if [[ "${FARC_NETNS:-0}" == 1 || "${FARC_NO_NETNS:-0}" == 1 ]]; then
        "$@"
    elif unshare --net true 2>/dev/null; then
        "$_farc_isolate_repo/tests/netns.sh" "$@"
    else
        echo "WARNING: cannot create a network namespace (needs root or user namespaces):" \
            "running with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST only; rclpy (Fast DDS) may" \
            "still send multicast on this machine's real interfaces. Run as root to isolate it." >&2
        "$@"
    fi
}
