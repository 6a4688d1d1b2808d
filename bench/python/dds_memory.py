"""Does a stock ROS 2 subscriber make our nodes grow? Heap and anonymous memory of plant_sim
and farc_controller (1 kHz, defaults) while an rclpy node (Fast DDS) subscribes to one of
their topics, against the same time with no rclpy subscriber.

Each case starts both nodes afresh, lets them settle for --settle s, then for --seconds s
keeps an rclpy node with the case's subscription (or none) and samples every node's
``Anonymous`` (``/proc/<pid>/smaps_rollup``) every 10 s, and its ``heap_in_use_kib`` (its own
``/diagnostics``, read here by rclpy: in the cases without a /diagnostics subscriber the
numbers come from a best-effort reader, which is one of the cases). Prints the growth per
minute of each node per case (least-squares slopes), and the heap's mean, minimum and
maximum, over the case's last two thirds (after the first third, in which caches fill).

Run inside the loopback-only namespace, with the Python env and release binaries:

    source launch_scripts/python_env.sh
    tests/netns.sh python bench/python/dds_memory.py --seconds 120

Cases (``--cases``, comma-separated): ``none`` (an rclpy node, no subscription),
``diag_reliable``, ``diag_best_effort`` (``/diagnostics``), ``commands_reliable``,
``commands_best_effort`` (``/effort_controller/commands`` at 1 kHz), ``states_reliable``
(``/joint_states`` at 1 kHz). ``--load N`` runs N busy processes next to each case (a
loaded machine); ``--late`` makes the case's subscription join only after the settling time;
``--depth`` sets its history depth; ``--series`` prints the samples.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "python"))
from nodes import COMMANDS, DIAGNOSTICS, JOINT_STATES  # noqa: E402  (the tests' topic names)

BIN = Path(os.environ.get("FARC_BIN_DIR", ROOT / "target" / "release"))

CASES = {
    "none": None,
    "diag_reliable": (DiagnosticArray, DIAGNOSTICS, ReliabilityPolicy.RELIABLE),
    "diag_best_effort": (DiagnosticArray, DIAGNOSTICS, ReliabilityPolicy.BEST_EFFORT),
    "commands_reliable": (Float64MultiArray, COMMANDS, ReliabilityPolicy.RELIABLE),
    "commands_best_effort": (Float64MultiArray, COMMANDS, ReliabilityPolicy.BEST_EFFORT),
    "states_reliable": (JointState, JOINT_STATES, ReliabilityPolicy.RELIABLE),
}


def anon_kib(pid: int) -> int:
    for line in open(f"/proc/{pid}/smaps_rollup"):
        if line.startswith("Anonymous:"):
            return int(line.split()[1])
    raise RuntimeError(f"no Anonymous line for {pid}")


def run_case(name: str, seconds: float, settle: float, domain: int, series: bool, late: bool, depth: int) -> dict[str, tuple[float, float, int]]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", RUST_LOG="warn")
    procs = {
        "plant_sim": subprocess.Popen([str(BIN / "plant_sim")], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
        "farc_controller": subprocess.Popen([str(BIN / "farc_controller")], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
    }
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    rclpy.init()
    node = Node(f"dds_memory_{name}")
    heap: dict[str, list[tuple[float, int, int]]] = {"/plant_sim": [], "/farc_controller": []}
    received = [0]

    case = CASES[name]
    # The heap readings come from the case's own /diagnostics reader if it has one from the
    # start, else from a best-effort reader of their own.
    own_heap_reader = late or case is None or case[1] != DIAGNOSTICS

    def on_diag(msg):
        if not own_heap_reader:
            received[0] += 1
        for st in msg.status:
            d = {kv.key: kv.value for kv in st.values}
            if st.hardware_id in heap and d.get("heap_in_use_kib", "n/a") != "n/a":
                heap[st.hardware_id].append((time.monotonic(), int(d["heap_in_use_kib"]), int(d["heap_total_kib"])))

    def on_msg(_msg):
        received[0] += 1

    if own_heap_reader:
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        node.create_subscription(DiagnosticArray, DIAGNOSTICS, on_diag, qos)

    def subscribe_case():
        if case is not None:
            msg_type, topic, reliability = case
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability)
            node.create_subscription(msg_type, topic, on_msg if own_heap_reader else on_diag, qos)

    if not late:
        subscribe_case()
    t_end_settle = time.monotonic() + settle
    while time.monotonic() < t_end_settle:
        rclpy.spin_once(node, timeout_sec=0.1)
    if late:
        subscribe_case()
    t0 = time.monotonic()
    anon = {n: [(0.0, anon_kib(p.pid))] for n, p in procs.items()}
    next_sample = t0 + 10
    while time.monotonic() < t0 + seconds:
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() >= next_sample:
            next_sample += 10
            for n, p in procs.items():
                anon[n].append((time.monotonic() - t0, anon_kib(p.pid)))
    node.destroy_node()
    rclpy.shutdown()
    for p in procs.values():
        p.send_signal(signal.SIGINT)
    for p in procs.values():
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()
    out = {}
    for n in procs:
        # Rates over the last two thirds of the case, after a reliable reader's window filled.
        t_from = t0 + seconds / 3
        a = [(t, v) for t, v in anon[n] if t >= seconds / 3]
        h = [(t, v) for t, v, _ in heap["/" + n] if t >= t_from]
        if series:
            print(f"    {n} anonymous KiB (s: value): " + ", ".join(f"{t:.0f}: {v}" for t, v in anon[n]))
            hs = [(t - t0, v, tot) for t, v, tot in heap["/" + n] if t >= t0][::10]
            print(f"    {n} heap in use / total KiB (s: values): " + ", ".join(f"{t:.0f}: {v}/{tot}" for t, v, tot in hs))
        heap_levels = [v for _, v in h]
        out[n] = (slope_per_min(a), slope_per_min(h), received[0],
                  (sum(heap_levels) / len(heap_levels), min(heap_levels), max(heap_levels)) if heap_levels else None)
    return out


def slope_per_min(points: list[tuple[float, int]]) -> float:
    """Least-squares slope of (t [s], value) in value/min; NaN with fewer than two distinct times.

    A fit over every sample rather than the endpoints' difference: RustDDS's heap is a
    sawtooth (caches filled and trimmed every few seconds), which makes endpoint
    differences jump by hundreds of KiB/min (one 150 s case gave -139 and +175)."""
    n = len(points)
    if n < 2:
        return float("nan")
    mt = sum(t for t, _ in points) / n
    mv = sum(v for _, v in points) / n
    stt = sum((t - mt) ** 2 for t, _ in points)
    if stt == 0:
        return float("nan")
    return sum((t - mt) * (v - mv) for t, v in points) / stt * 60


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--settle", type=float, default=15.0)
    ap.add_argument("--cases", default="none,diag_best_effort,diag_reliable,commands_best_effort,commands_reliable")
    ap.add_argument("--series", action="store_true", help="print each node's samples too")
    ap.add_argument("--late", action="store_true", help="subscribe only after the settling time (a late joiner)")
    ap.add_argument("--depth", type=int, default=10, help="history depth of the case's subscription")
    ap.add_argument("--load", type=int, default=0, help="busy processes competing for the CPUs during each case")
    args = ap.parse_args()
    print(f"dds_memory: {args.seconds:.0f} s per case after {args.settle:.0f} s settling; load average {os.getloadavg()}")
    hogs = [subprocess.Popen(["python3", "-c", "while True: pass"]) for _ in range(args.load)]
    if hogs:
        print(f"  with {len(hogs)} busy processes competing for the CPUs")
    for k, name in enumerate(args.cases.split(",")):
        res = run_case(name, args.seconds, args.settle, 120 + k, args.series, args.late, args.depth)
        def level(lv):
            return f" (mean {lv[0]:.0f}, {lv[1]}–{lv[2]} KiB)" if lv else ""
        row = "; ".join(f"{n}: anonymous {a:+.0f} KiB/min, heap in use {h:+.0f} KiB/min{level(lv)}" for n, (a, h, _, lv) in res.items())
        print(f"  {name:22s} {row}; samples received by the case's subscriber {next(iter(res.values()))[2]}", flush=True)
    for h in hogs:
        h.kill()


if __name__ == "__main__":
    main()
