"""Per-arena heap over time from bench/malloc_info_shim.c's files.

    python3 bench/malloc_arenas.py DIR/farc_controller-123.xml [--from S] [--to S]

For each arena ("heap nr", 0 = the main, brk arena) and for the mmapped blocks: bytes in use
(the arena's system bytes less its free chunks, fast and rest) at the first sample at or after
--from seconds, at the last one at or before --to, and the Theil-Sen slope in KiB/min over
that span; then the system bytes (what the arena took from the kernel) the same way.
Last, the floor of the bytes in use: the minimum in each --window minutes (default 10) and
the Theil-Sen slope of those minima. RustDDS's 256 KiB receive buffers come and go, which
adds +256 KiB to single samples; the floor is what stays.
"""

import argparse
import os
import re
import sys
import xml.etree.ElementTree as ET

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from memory_slopes import theil_sen_per_min  # noqa: E402


def samples(path):
    text = open(path).read()
    out = []
    for m in re.finditer(r'<sample t_ms="(\d+)">\s*(<malloc.*?</malloc>)\s*</sample>', text, re.S):
        root = ET.fromstring(m.group(2))
        arenas = {}
        for heap in root.findall("heap"):
            nr = int(heap.get("nr"))
            free = sum(int(t.get("size")) for t in heap.findall("total") if t.get("type") in ("fast", "rest"))
            system = next(int(s.get("size")) for s in heap.findall("system") if s.get("type") == "current")
            arenas[nr] = (system - free, system)
        mmap = next((int(t.get("size")) for t in root.findall("total") if t.get("type") == "mmap"), 0)
        arenas["mmap"] = (mmap, mmap)
        out.append((int(m.group(1)) / 1000.0, arenas))
    return out


def theil_sen(ts_min, vs):
    """KiB/min from times in minutes (memory_slopes.py's estimator; nan below 2 points)."""
    pts = [(60.0 * t, v) for t, v in zip(ts_min, vs)]
    return theil_sen_per_min(pts) if len({t for t, _ in pts}) > 1 else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("file")
    ap.add_argument("--from", dest="t_from", type=float, default=0.0, help="seconds after the first sample")
    ap.add_argument("--to", dest="t_to", type=float, default=float("inf"))
    ap.add_argument("--window", type=float, default=10.0, help="minutes per floor window")
    a = ap.parse_args()
    s = samples(a.file)
    if not s:
        raise SystemExit(f"{a.file}: no samples")
    t0 = s[0][0]
    s = [(t - t0, ar) for t, ar in s if a.t_from <= t - t0 <= a.t_to]
    if len(s) < 2:
        raise SystemExit(f"{a.file}: fewer than 2 samples in the span")
    keys = sorted({k for _, ar in s for k in ar}, key=lambda k: (isinstance(k, str), k))
    print(f"{a.file}: {len(s)} samples, {s[0][0] / 60:.1f} to {s[-1][0] / 60:.1f} min")
    for col, name in ((0, "in use"), (1, "system")):
        print(f"  {name} [KiB]: arena  first -> last  (Theil-Sen KiB/min)")
        total_first = total_last = 0
        for k in keys:
            ts = [t / 60 for t, ar in s if k in ar]
            vs = [ar[k][col] / 1024 for _, ar in s if k in ar]
            first, last = vs[0], vs[-1]
            total_first += first
            total_last += last
            print(f"    {str(k):>5}  {first:9.1f} -> {last:9.1f}  ({theil_sen(ts, vs):+.2f})")
        tot = [sum(ar[k][col] for k in ar) / 1024 for _, ar in s]
        print(f"    {'all':>5}  {total_first:9.1f} -> {total_last:9.1f}  ({theil_sen([t / 60 for t, _ in s], tot):+.2f})")
    print(f"  floor of in use [KiB], minimum per {a.window:g} min: arena  minima  (Theil-Sen KiB/min)")
    w0 = s[0][0]
    series = {k: {} for k in keys}
    series["all"] = {}
    for t, ar in s:
        i = int((t - w0) / 60 // a.window)
        for k in keys:
            if k in ar:
                series[k][i] = min(series[k].get(i, float("inf")), ar[k][0] / 1024)
        series["all"][i] = min(series["all"].get(i, float("inf")), sum(v[0] for v in ar.values()) / 1024)
    for k, mins in series.items():
        idx = sorted(mins)
        ts = [(i + 0.5) * a.window for i in idx]
        vs = [mins[i] for i in idx]
        print(f"    {str(k):>5}  {' '.join(f'{v:.1f}' for v in vs)}  ({theil_sen(ts, vs):+.2f})")


if __name__ == "__main__":
    main()
