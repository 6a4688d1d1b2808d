#!/usr/bin/env bash
# Which mappings grow: per-mapping Rss of both nodes every 60 s for 8 minutes (1 kHz, defaults).
# Run it inside the loopback-only namespace: tests/netns.sh tests/bench/smaps_growth.sh
# (binaries from $FARC_BIN_DIR, default target/release: build them first).
set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=78
B=${FARC_BIN_DIR:-target/release}
$B/plant_sim >/dev/null 2>&1 &
P=$!
$B/farc_controller >/dev/null 2>&1 &
C=$!
sleep 5
for k in $(seq 0 8); do
  for pid in $C $P; do
    python3 - "$pid" "$k" <<'PY'
import sys, collections
pid, k = sys.argv[1], sys.argv[2]
name = open(f"/proc/{pid}/comm").read().strip()
agg = collections.Counter(); cur = None
for line in open(f"/proc/{pid}/smaps"):
    parts = line.split()
    if '-' in parts[0] and len(parts) >= 5 and not parts[0].endswith(':'):
        path = parts[5] if len(parts) > 5 else '[anon]'
        if path.startswith('/'): path = path.split('/')[-1]
        cur = path
    elif parts[0] == 'Rss:':
        agg[cur] += int(parts[1])
threads = len(__import__('os').listdir(f"/proc/{pid}/task"))
print(f"t={int(k)*60}s {name} threads={threads} total={sum(agg.values())} " + " ".join(f"{n}={v}" for n, v in sorted(agg.items(), key=lambda x: -x[1])[:6]), flush=True)
PY
  done
  [ "$k" -lt 8 ] && sleep 60
done
kill -INT $C $P; wait
