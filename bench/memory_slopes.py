"""Growth rates of a long `loop_bench --phases closed --rss-every S` run: least-squares slopes
[KiB/min] of its RSS and heap-in-use series (controller and plant), and the Theil-Sen
slope (median of pairwise slopes, which transient peaks do not move), over the samples at
t >= --from and <= --to seconds, with first, last and largest value. A slope over all
samples is what a sawtooth (RustDDS frees in batches) cannot bend much; the difference of
two end points can.

    python3 bench/memory_slopes.py OUTPUT_OF_LOOP_BENCH [--from 600] [--to 2400]
"""

from __future__ import annotations

import argparse


def series(text: str, prefix: str) -> list[tuple[float, float, float]]:
    """(t, controller, plant) from a line of loop_bench: `<prefix> (...): t: c, p; t: c, p`."""
    line = next((x for x in text.splitlines() if x.lstrip().startswith(prefix)), None)
    if line is None:
        raise SystemExit(f"no '{prefix}' line: not the output of loop_bench --phases closed?")
    body = line.split("):", 1)[1]
    out = []
    for item in body.split(";"):
        t, values = item.split(":")
        c, p = values.split(",")
        try:
            out.append((float(t), float(c), float(p)))
        except ValueError:  # "?": no /diagnostics from that node yet
            continue
    return out


def slope_per_min(points: list[tuple[float, float]]) -> float:
    n = len(points)
    mx = sum(x for x, _ in points) / n
    my = sum(y for _, y in points) / n
    sxx = sum((x - mx) ** 2 for x, _ in points)
    return 60.0 * sum((x - mx) * (y - my) for x, y in points) / sxx


def theil_sen_per_min(points: list[tuple[float, float]]) -> float:
    """Median of the pairwise slopes: a few transient peaks (a buffer that doubles for a
    moment) do not move it, where they can tilt a least-squares line."""
    slopes = sorted(
        (y2 - y1) / (x2 - x1)
        for i, (x1, y1) in enumerate(points)
        for x2, y2 in points[i + 1 :]
        if x2 != x1
    )
    n = len(slopes)
    mid = slopes[n // 2] if n % 2 else 0.5 * (slopes[n // 2 - 1] + slopes[n // 2])
    return 60.0 * mid


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("output")
    ap.add_argument("--from", dest="t_from", type=float, default=0.0)
    ap.add_argument("--to", dest="t_to", type=float, default=float("inf"))
    a = ap.parse_args()
    text = open(a.output).read()
    for name, prefix in (("RSS", "RSS series"), ("heap in use", "heap in use")):
        s = [r for r in series(text, prefix) if a.t_from <= r[0] <= a.t_to]
        if len(s) < 2:
            raise SystemExit(f"{name}: fewer than two samples in [{a.t_from}, {a.t_to}] s")
        parts = []
        for node, k in (("farc_controller", 1), ("plant_sim", 2)):
            pts = [(r[0], r[k]) for r in s]
            parts.append(
                f"{node} {slope_per_min(pts):+.2f} KiB/min (robust {theil_sen_per_min(pts):+.2f}) "
                f"({pts[0][1]:.0f} -> {pts[-1][1]:.0f}, max {max(v for _, v in pts):.0f})"
            )
        print(f"{name} [KiB], {s[0][0]:.0f}-{s[-1][0]:.0f} s, {len(s)} samples: " + "; ".join(parts))


if __name__ == "__main__":
    main()
