"""Live heap over time in one heaptrack recording: the floor (minimum) of heaptrack's
heap-consumption snapshots in each window, and the Theil-Sen slope of those floors.

    python3 bench/heaptrack_live.py FILE.zst [--from S] [--window S]

heaptrack_print writes its massif-format snapshots (one per change of the live total,
throttled) to a temporary file; a snapshot's `mem_heap_B` is the bytes live at that
instant, as requested from malloc (no allocator overhead, no chunks cached by glibc). The
256 KiB receive chunks of RustDDS come and go, which lifts single snapshots; the floor is
what stays. Used for the soak setup's controller in docs/benchmarks/2026-12-17-memory-settled.md
(bench/heaptrack_loop_bench.sh)."""
import argparse
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from memory_slopes import theil_sen_per_min  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("file")
ap.add_argument("--from", dest="frm", type=float, default=600.0, help="seconds (600)")
ap.add_argument("--window", type=float, default=300.0, help="seconds (300)")
a = ap.parse_args()
with tempfile.NamedTemporaryFile(suffix=".massif") as m:
    subprocess.run(["heaptrack_print", "-f", a.file, "-p", "0", "-a", "0", "-T", "0", "-l", "0",
                    "-n", "0", "-M", m.name, "--massif-detailed-freq", "0"],
                   check=True, stdout=subprocess.DEVNULL)
    pts, t = [], None
    for line in open(m.name):
        if line.startswith("time="):
            t = float(line[5:])
        elif line.startswith("mem_heap_B=") and t is not None and t >= a.frm:
            pts.append((t, int(line[11:])))
if not pts:
    sys.exit(f"{a.file}: no snapshots after {a.frm} s")
end = pts[-1][0]
floors = {}
for t, b in pts:
    k = int((t - a.frm) // a.window)
    floors[k] = min(floors.get(k, 1 << 62), b)
full = sorted(k for k in floors if a.frm + (k + 1) * a.window <= end + 1)
print(f"{a.file}: {len(pts)} snapshots, {a.frm / 60:.0f} to {end / 60:.1f} min")
print(f"floor of live heap [KiB], minimum per {a.window / 60:g} min: "
      + " ".join(f"{floors[k] / 1024:.1f}" for k in full))
pairs = [(a.frm + (k + 0.5) * a.window, floors[k] / 1024) for k in full]
if len(pairs) >= 2:
    print(f"Theil-Sen slope of the floors: {theil_sen_per_min(pairs):+.3f} KiB/min")
