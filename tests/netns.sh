#!/usr/bin/env bash
# Run a command in a private network namespace that has only loopback (up, multicast on,
# with a 224.0.0.0/4 route), so DDS tests hear nobody and nobody hears them.
#   tests/netns.sh python -m pytest tests/python
# Needs root (or user namespaces); with FARC_NO_NETNS=1 it runs the command as it is.
# Inside, FARC_NETNS=1 (launch_scripts/isolate.sh then runs commands as they are).
set -euo pipefail
if [[ "${FARC_NO_NETNS:-0}" == 1 ]]; then
    exec "$@"
fi
exec unshare --net env FARC_NETNS=1 bash -c '
    ip link set lo up
    ip link set lo multicast on
    ip route add 224.0.0.0/4 dev lo 2>/dev/null || true
    exec "$@"' farc-netns "$@"
