#!/usr/bin/env bash
# Which mappings grow: Rss of every mapping of both nodes (1 kHz, defaults) every 60 s for
# MINUTES (default 8), then, per node, the mappings whose Rss changed between minute FROM
# (default 1) and the end, and the VmRSS split (RssAnon / RssFile) at each sample.
# Run it inside the loopback-only namespace: tests/netns.sh bench/smaps_growth.sh [MINUTES [FROM]]
# (binaries from $FARC_BIN_DIR, default target/release: build them first).
set -u
MINUTES=${1:-8}
FROM=${2:-1}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-78}
B=${FARC_BIN_DIR:-target/release}
OUT=$(mktemp -d)
$B/plant_sim >/dev/null 2>&1 &
P=$!
$B/farc_controller >/dev/null 2>&1 &
C=$!
sleep 5
for k in $(seq 0 "$MINUTES"); do
  for pid in $C $P; do
    cp "/proc/$pid/smaps" "$OUT/$pid.$k" 2>/dev/null
    grep -E '^(RssAnon|RssFile):' "/proc/$pid/status" | tr -s ' \t' ' ' | tr '\n' ' ' > "$OUT/$pid.$k.status"
    echo "t=$((k * 60))s $(cat /proc/$pid/comm) threads=$(ls /proc/$pid/task | wc -l) $(cat "$OUT/$pid.$k.status")"
  done
  [ "$k" -lt "$MINUTES" ] && sleep 60
done
kill -INT $C $P; wait
for pid in $C $P; do
  python3 - "$OUT/$pid.$FROM" "$OUT/$pid.$MINUTES" "$pid" <<'PY'
import sys
def rss(path):
    out, cur = {}, None
    for line in open(path):
        parts = line.split()
        if not parts[0].endswith(':'):  # a mapping header: "start-end perms offset dev inode [path]"
            name = parts[5] if len(parts) > 5 else '[anon]'
            cur = f"{parts[0]} {parts[1]} {name.split('/')[-1]}"
        elif parts[0] == 'Rss:':
            out[cur] = out.get(cur, 0) + int(parts[1])
    return out
a, b = rss(sys.argv[1]), rss(sys.argv[2])
changed = sorted(((b.get(m, 0) - a.get(m, 0), m) for m in set(a) | set(b) if b.get(m, 0) != a.get(m, 0)), reverse=True)
print(f"pid {sys.argv[3]}: Rss {sum(a.values())} -> {sum(b.values())} KiB; mappings that changed (KiB, address perms name):")
for d, m in changed:
    print(f"  {d:+6d}  {m}  ({a.get(m, 0)} -> {b.get(m, 0)})")
PY
done
rm -rf "$OUT"
