#!/usr/bin/env bash
# Which allocation sites grow: heaptrack farc_controller (next to plant_sim, 1 kHz, defaults)
# twice, killed with SIGKILL after $1 and $2 seconds, so that heaptrack's "leaked" list is the
# live heap at the kill; then compare the two per site (bench/heaptrack_cmp.py).
# Run inside the loopback-only namespace: tests/netns.sh bench/heaptrack_growth.sh 150 450
# (binaries from $FARC_BIN_DIR, default target/release; output in ${OUT:-/tmp/heaptrack_growth}).
set -u
B=${FARC_BIN_DIR:-target/release}
OUT=${OUT:-/tmp/heaptrack_growth}
mkdir -p "$OUT"
run() {  # seconds domain
    export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$2 RUST_LOG=warn
    "$B/plant_sim" >/dev/null 2>&1 &
    local p=$!
    heaptrack -o "$OUT/k$1" "$B/farc_controller" >"$OUT/k$1.out" 2>&1 &
    sleep 3
    local c
    c=$(pgrep -n -f "^$B/farc_controller")
    sleep "$1"
    kill -KILL "$c"
    sleep 5
    kill -INT "$p"
    wait
}
run "$1" 94 &
(sleep 8; run "$2" 95) &   # staggered, so each run finds its own controller
wait
python3 "$(dirname "$0")/heaptrack_cmp.py" "$OUT/k$1.zst" "$OUT/k$2.zst"
