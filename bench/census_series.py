"""Per-topic RustDDS cache census over time, from the CENSUS lines that a build with
bench/dds_cache_census.patch prints (CENSUS_EVERY_S=60) into each node's log.

    python3 bench/census_series.py LOG [LOG...] [--every-min 5]

For each log (one process): for every topic cache whose sample count or payload bytes ever
changed after the first minute, the count and bytes at every `--every-min` minutes, then the
total payload bytes of all caches at the same minutes, and the total's last-half range."""
import argparse
import re
from collections import defaultdict

ap = argparse.ArgumentParser()
ap.add_argument("logs", nargs="+")
ap.add_argument("--every-min", type=int, default=5, help="minutes between columns (5)")
a = ap.parse_args()
every = a.every_min
pat = re.compile(r"^CENSUS (\d+) (\S+) (\d+) (\S+) n=(\d+) max=(\d+) bytes=(\d+)$")
for log in a.logs:
    rows = defaultdict(dict)  # topic -> t -> (n, max, bytes)
    exe = "?"
    for line in open(log, errors="replace"):
        m = pat.match(line.strip())
        if m:
            t, exe, topic = int(m.group(1)), m.group(2), m.group(4)
            rows[topic][t] = (int(m.group(5)), int(m.group(6)), int(m.group(7)))
    times = sorted({t for r in rows.values() for t in r})
    if not times:
        print(f"{log}: no CENSUS lines")
        continue
    t0 = times[0]
    marks = [t for t in times if (t - t0) // 60 % every == 0]
    if marks[-1] != times[-1]:
        marks.append(times[-1])
    mins = [(t - t0) // 60 for t in marks]
    print(f"== {exe} ({log}): {len(times)} censuses over {(times[-1] - t0) / 60:.0f} min")
    print(f"{'topic (cap)':44s}" + "".join(f"{f'min {m}':>13s}" for m in mins))
    for topic in sorted(rows):
        r = rows[topic]
        late = [v for t, v in r.items() if t - t0 >= 60]
        if len({(n, b) for n, _, b in late}) <= 1:
            continue
        cap = max(v[1] for v in r.values())
        cells = "".join(f"{f'{r[t][0]}/{r[t][2]}B' if t in r else '-':>13s}" for t in marks)
        print(f"{f'{topic} ({cap})':44s}{cells}")
    total = {t: sum(r[t][2] for r in rows.values() if t in r) for t in times}
    print(f"{'all caches, payload bytes':44s}" + "".join(f"{total[t]:>13d}" for t in marks))
    half = [total[t] for t in times if t - t0 >= (times[-1] - t0) / 2]
    print(f"  second half ({len(half)} censuses): min {min(half)} B, max {max(half)} B")
