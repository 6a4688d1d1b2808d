#!/usr/bin/env bash
# Which allocation sites grow in the soaks' own setup: loop_bench's closed phase (plant_sim,
# farc_controller and loop_bench's own ros2-client participant, 1 kHz), with farc_controller
# run under heaptrack. Two runs, each in its own loopback namespace (tests/netns.sh), side by
# side; the controller is SIGKILLed after $1 and $2 seconds, so heaptrack's "leaked" list is
# the live heap at the kill. Then the two are compared per site (bench/heaptrack_cmp.py).
#
#   bench/heaptrack_loop_bench.sh 300 1200
#
# Binaries from $FARC_BIN_DIR (default target/release: plant_sim, farc_controller,
# loop_bench); output in ${OUT:-/tmp/heaptrack_loop_bench}. heaptrack_growth.sh is the same
# with two participants (no loop_bench).
set -u
here=$(cd "$(dirname "$0")" && pwd)
B=$(cd "${FARC_BIN_DIR:-target/release}" && pwd)
OUT=${OUT:-/tmp/heaptrack_loop_bench}
mkdir -p "$OUT"
run() {  # seconds
    local dir="$OUT/bin$1"
    mkdir -p "$dir"
    ln -sf "$B/plant_sim" "$dir/plant_sim"
    # loop_bench starts "$FARC_BIN_DIR/farc_controller": make that heaptrack of the real one
    printf '#!/bin/sh\nexec heaptrack -o %s %s "$@"\n' "$OUT/k$1" "$B/farc_controller" >"$dir/farc_controller"
    chmod +x "$dir/farc_controller"
    # shellcheck disable=SC2016
    FARC_BIN_DIR=$dir "$here/../netns.sh" bash -c '
        "$0" --seconds "$(($1 + 120))" --phases closed >"$2/k$1.bench.txt" 2>&1 &
        bench=$!
        sleep 5
        c=$(pgrep -n -f "^$3/farc_controller") || { echo "no controller" >&2; kill $bench; exit 1; }
        sleep "$(($1 - 5))"
        kill -KILL "$c"
        pkill -INT -P "$bench" -x plant_sim
        sleep 2
        kill -KILL "$bench" 2>/dev/null
        wait "$bench" 2>/dev/null' "$B/loop_bench" "$1" "$OUT" "$B" 2>&1 | grep -v " Killed "
    # heaptrack (now nobody'"'"'s child) still writes its file after the controller died
    while pgrep -f "heaptrack -o $OUT/k$1 " >/dev/null; do sleep 1; done
}
run "$1" &
(sleep 8; run "$2") &
wait
python3 "$here/heaptrack_cmp.py" "$OUT/k$1.zst" "$OUT/k$2.zst"
