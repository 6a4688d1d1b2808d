"""Does a new reader of a long-running writer stall the control loop?

Starts the loop (plant_sim + farc_controller, release parameter files), lets it run
``--warmup`` seconds (the plant's /joint_states writer numbers one sample a period, so it
has written ~1000 per second), then ``--readers`` times: waits ``--quiet`` seconds, starts
a fresh rclpy process with a reliable reader of /joint_states (as ``ros2 topic echo``),
waits until it receives, and stops it. For each window (quiet, and reader joining) it
prints how many gaps longer than 5 periods the controller saw in its state stream, how many
were delivery gaps (written on time, received late: ``state_delivery_gaps``), and the
longest gap so far.

Run inside the test namespace (``tests/netns.sh``), with ``source
launch_scripts/python_env.sh``; ``FARC_PLANT_BIN``/``FARC_CONTROLLER_BIN`` select the
binaries (default ``target/release``):

    tests/netns.sh python bench/new_reader_stall.py --warmup 300 --readers 5
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "python"))

import nodes  # noqa: E402

READER = r"""
import os, rclpy, sys, time
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState
rclpy.init(domain_id=int(os.environ["ROS_DOMAIN_ID"]))
n = rclpy.create_node("joining_reader")
got = []
q = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
               history=HistoryPolicy.KEEP_LAST, depth=10)
n.create_subscription(JointState, "/joint_states", lambda m: got.append(m), q)
end = time.monotonic() + 15
while len(got) < 200 and time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.05)
n.destroy_node(); rclpy.shutdown()
sys.exit(0 if len(got) >= 200 else 1)
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--warmup", type=float, default=60.0, help="seconds of loop before the first reader")
    ap.add_argument("--readers", type=int, default=5, help="readers to start, one after the other")
    ap.add_argument("--quiet", type=float, default=4.0, help="seconds without a new reader before each")
    ap.add_argument("--domain", type=int, default=88)
    args = ap.parse_args()

    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from rclpy.context import Context

    bins = nodes.node_binaries(REPO / "target")
    log_dir = Path(os.environ.get("TMPDIR", "/tmp")) / f"new_reader_stall_{os.getpid()}"
    log_dir.mkdir(parents=True, exist_ok=True)
    launcher = nodes.NodeLauncher(bins, log_dir)
    params = REPO / "launch_scripts" / "params"
    launcher.plant(params_files=[params / "plant_sim.yaml"])
    launcher.controller(params_files=[params / "farc_controller.yaml"])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=args.domain)
    node = rclpy.create_node("new_reader_stall", context=ctx)
    peer = nodes.Peer(node, ctx)
    try:
        peer.watch_diagnostics()
        peer.wait_diagnostic("/farc_controller", lambda k: k.get("state") == "ok", 20.0)
        peer.spin_for(args.warmup)

        def gaps() -> tuple[int, int, float]:
            k = nodes.kv(peer.diagnostics("/farc_controller")[-1][1])
            longest = k["state_gap_max_ms"]
            return int(k["state_gaps"]), int(k["state_delivery_gaps"]), 0.0 if longest == "none" else float(longest)

        print(f"binaries: {bins}")
        print("window        gaps  delivery_gaps  max_gap_so_far_ms  states_published")
        totals = {"quiet": [0, 0], "reader": [0, 0]}
        for i in range(args.readers):
            g0 = gaps()
            peer.spin_for(args.quiet)
            g1 = gaps()
            p = subprocess.Popen([sys.executable, "-c", READER])
            while p.poll() is None:
                peer.spin_for(0.05)
            peer.spin_for(1.5)  # the next diagnostics status covers the join
            g2 = gaps()
            published = nodes.kv(peer.diagnostics("/plant_sim")[-1][1])["states_published"]
            for name, a, b in (("quiet", g0, g1), ("reader", g1, g2)):
                totals[name][0] += b[0] - a[0]
                totals[name][1] += b[1] - a[1]
                print(f"{i} {name:<10} {b[0] - a[0]:5d}  {b[1] - a[1]:13d}  {b[2]:17.1f}  {published}")
            if p.returncode != 0:
                print(f"  (reader {i} got fewer than 200 samples)")
        print(f"total quiet: {totals['quiet'][0]} gaps, {totals['quiet'][1]} delivery gaps")
        print(f"total with a reader joining: {totals['reader'][0]} gaps, {totals['reader'][1]} delivery gaps")
    finally:
        peer.close()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        launcher.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
