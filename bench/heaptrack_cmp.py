"""Live heap at SIGKILL per allocation site in two heaptrack files (bench/heaptrack_growth.sh): the
sites whose live bytes grew from the first to the second, largest first."""
import re, subprocess, sys
def sites(f):
    out = subprocess.run(["heaptrack_print", "-f", f, "-p", "0", "-a", "0", "-T", "0", "-l", "1", "-n", "60", "-s", "60"],
                         capture_output=True, text=True).stdout
    res = {}
    lines = out.splitlines()
    i = 0
    unit = {"B": 1, "K": 1024, "M": 1024**2, "G": 1024**3}
    while i < len(lines):
        m = re.match(r"^\s*([\d.]+)([KMG]?)B? leaked over (\d+) calls from:$", lines[i])
        if m:
            b = float(m.group(1)) * unit.get(m.group(2) or "B", 1)
            frames = []
            j = i + 1
            while j < len(lines) and lines[j].startswith("    ") and "leaked over" not in lines[j]:
                t = lines[j].strip()
                if not t.startswith("at ") and not t.startswith("in "):
                    frames.append(re.sub(r"::h[0-9a-f]{16}", "", t))
                j += 1
            key = " <- ".join(f for f in frames if "alloc::" not in f and "core::" not in f and "std::" not in f and not f.startswith("_R"))[:260]
            res[key] = res.get(key, (0, 0))
            res[key] = (res[key][0] + b, res[key][1] + int(m.group(3)))
            i = j
        else:
            i += 1
    return res
a, b = sites(sys.argv[1]), sites(sys.argv[2])
rows = []
for k in set(a) | set(b):
    (ba, ca), (bb, cb) = a.get(k, (0, 0)), b.get(k, (0, 0))
    rows.append((bb - ba, ba, bb, ca, cb, k))
for d, ba, bb, ca, cb, k in sorted(rows, reverse=True)[:12]:
    print(f"{d/1024:+9.1f} KiB  ({ba/1024:.1f} -> {bb/1024:.1f} KiB, {ca} -> {cb} calls)  {k}")
