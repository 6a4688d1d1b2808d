#!/usr/bin/env bash
# The main demo, on a fresh machine: build both nodes, start them on loopback
# (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), track the paper's circle on the ground for 10 s,
# switch the plant to space through its parameter service, 10 s more, print a summary
# table of the tracking errors of this run, stop everything.
#   launch_scripts/demo.sh [--ground S] [--space S] [--record DIR [--storage mcap|sqlite3]]
# --record DIR records the whole run into the rosbag2 bag DIR (launch_scripts/record.py: every
# topic and /parameter_events, MCAP unless --storage sqlite3), started before the run and
# closed after it; DIR must not exist. Other options: launch_scripts/demo_driver.py --help.
# Logs: out/demo/plant_sim.log, out/demo/farc_controller.log.
# Safe as it is: it installs and builds first, then runs the nodes and the driver inside a
# private loopback-only network namespace when it can (root or user namespaces), else warns
# (launch_scripts/isolate.sh).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$here/.."
# shellcheck source=isolate.sh
source "$here/isolate.sh"

# --record DIR is relative to the caller's directory: make it absolute before the cd below,
# and refuse an existing bag now rather than after the build.
args=()
while (($#)); do
    case "$1" in
    --record | --record=*)
        if [[ "$1" == --record=* ]]; then dir="${1#--record=}"; else
            [[ $# -ge 2 ]] || { echo "demo.sh: --record needs a directory" >&2; exit 2; }
            dir="$2"; shift
        fi
        [[ "$dir" == /* ]] || dir="$PWD/$dir"
        if [[ -e "$dir" ]]; then
            echo "demo.sh: $dir exists already (a bag is never overwritten); choose another --record DIR" >&2
            exit 2
        fi
        args+=(--record "$dir")
        ;;
    *) args+=("$1") ;;
    esac
    shift
done
cd "$repo"

if [[ "${FARC_DEMO_STAGE:-}" != run ]]; then
    # Install and build with the network; then this script again, isolated, for the run.
    "$here/setup_python.sh" >/dev/null
    echo "building the nodes (release) ..."
    cargo build --release -q -p plant_sim --bin plant_sim -p farc_controller --bin farc_controller
    FARC_DEMO_STAGE=run farc_isolated "$here/demo.sh" ${args[@]+"${args[@]}"}
    exit
fi

export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
mkdir -p out/demo
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null || true; done
    for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap cleanup EXIT

target/release/plant_sim --ros-args --params-file "$here/params/plant_sim.yaml" >out/demo/plant_sim.log 2>&1 &
pids+=($!)
target/release/farc_controller --ros-args --params-file "$here/params/farc_controller.yaml" >out/demo/farc_controller.log 2>&1 &
pids+=($!)
if [[ "${FARC_NETNS:-0}" == 1 ]]; then
    echo "nodes started on ROS_DOMAIN_ID=$ROS_DOMAIN_ID in a private loopback-only network namespace"
else
    echo "nodes started on ROS_DOMAIN_ID=$ROS_DOMAIN_ID with LOCALHOST discovery (no namespace)"
fi

# shellcheck source=python_env.sh
source "$here/python_env.sh"
python "$here/demo_driver.py" ${args[@]+"${args[@]}"}
