"""A monitoring client of the control loop, as a process of its own (so that a test can
SIGSTOP, SIGCONT or SIGKILL it): an rclpy node with *reliable* keep-last readers of
``/joint_states`` and ``/effort_controller/commands`` -- what ``ros2 topic echo``, a
recorder, rqt or a user's script has -- that reads normally, slowly, or stops reading.

It checks what it gets as it goes and rewrites a JSON summary (``--out``) every 0.2 s and
at exit, so a summary exists even after SIGKILL:

  {"topics": {topic: {"received": n, "writers": k, "repeated": r, "skipped": s,
                      "bad": b, "first_bad": "..." | null}},
   "reading": true | false, "t": seconds since start}

``repeated``: a publication sequence number at or below the last one of its writer (a
duplicate or out-of-order sample); ``skipped``: numbers jumped over (keep-last may drop
samples for a slow reader: allowed, counted); ``bad``: a message that is not what the
nodes send (wrong joint names, wrong length, a non-finite value, a stamp that does not
increase). Usage (inside the test's domain and discovery range):

  python monitor_reader.py --out FILE [--depth 10] [--mode read|slow|stop] [--read-for S]

``slow``: each callback sleeps 0.1 s (10 messages a second in all); ``stop``: reads for
``--read-for`` seconds, then never spins again (a suspended ``ros2 topic echo``, a busy
callback) while its DDS threads live on.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time

JOINT_STATES = "/joint_states"
COMMANDS = "/effort_controller/commands"
JOINTS = ["joint1", "joint2"]


class TopicCheck:
    def __init__(self) -> None:
        self.received = 0
        self.last_seq: dict[str, int] = {}
        self.repeated = 0
        self.skipped = 0
        self.bad = 0
        self.first_bad: str | None = None
        self.last_stamp: dict[str, int] = {}

    def flag(self, what: str) -> None:
        self.bad += 1
        if self.first_bad is None:
            self.first_bad = what

    def sequence(self, info) -> tuple[str, bool]:
        """(writer, whether this sample is later than every earlier one of its writer)."""
        gid = info.get("publisher_gid") or {}
        writer = bytes(gid.get("data", b"")).hex()
        seq = info.get("publication_sequence_number")
        if seq is None:
            self.flag("no publication_sequence_number")
            return writer, False
        last = self.last_seq.get(writer)
        if last is not None:
            if seq <= last:
                self.repeated += 1
                return writer, False
            self.skipped += seq - last - 1
        self.last_seq[writer] = seq
        return writer, True

    def summary(self) -> dict:
        return {
            "received": self.received,
            "writers": len(self.last_seq),
            "repeated": self.repeated,
            "skipped": self.skipped,
            "bad": self.bad,
            "first_bad": self.first_bad,
        }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="JSON summary file (rewritten every 0.2 s)")
    ap.add_argument("--depth", type=int, default=10, help="keep-last depth of both readers")
    ap.add_argument("--mode", choices=["read", "slow", "stop"], default="read")
    ap.add_argument("--read-for", type=float, default=1.0, help="stop mode: seconds of reading")
    args = ap.parse_args()

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    rclpy.init(domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    node = rclpy.create_node(f"monitor_reader_{os.getpid()}")
    qos = QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_LAST,
        depth=args.depth,
    )
    checks = {JOINT_STATES: TopicCheck(), COMMANDS: TopicCheck()}
    slow = args.mode == "slow"

    def on_state(msg, info) -> None:
        c = checks[JOINT_STATES]
        c.received += 1
        writer, later = c.sequence(info)
        if list(msg.name) != JOINTS:
            c.flag(f"names {list(msg.name)}")
        elif len(msg.position) != 2 or len(msg.velocity) != 2:
            c.flag(f"lengths {len(msg.position)}, {len(msg.velocity)}")
        elif not all(math.isfinite(v) for v in [*msg.position, *msg.velocity, *msg.effort]):
            c.flag("non-finite value")
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if later:
            # A later sample of a writer carries a later stamp (the plant's clock).
            last = c.last_stamp.get(writer)
            if last is not None and stamp <= last:
                c.flag(f"stamp {stamp} not after {last}")
            c.last_stamp[writer] = stamp
        if slow:
            time.sleep(0.1)

    def on_command(msg, info) -> None:
        c = checks[COMMANDS]
        c.received += 1
        c.sequence(info)
        if len(msg.data) != 2:
            c.flag(f"length {len(msg.data)}")
        elif not all(math.isfinite(v) for v in msg.data):
            c.flag("non-finite torque")
        if slow:
            time.sleep(0.1)

    node.create_subscription(JointState, JOINT_STATES, on_state, qos)
    node.create_subscription(Float64MultiArray, COMMANDS, on_command, qos)
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    t0 = time.monotonic()
    reading = True

    def dump() -> None:
        tmp = args.out + ".tmp"
        with open(tmp, "w") as f:
            json.dump(
                {
                    "topics": {k: v.summary() for k, v in checks.items()},
                    "reading": reading,
                    "t": time.monotonic() - t0,
                },
                f,
            )
        os.replace(tmp, args.out)

    stop = False

    def on_signal(_sig, _frame) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    next_dump = t0
    while not stop:
        now = time.monotonic()
        if args.mode == "stop" and now - t0 >= args.read_for:
            if reading:
                reading = False
                dump()
            time.sleep(0.05)  # alive, DDS threads running, never taking a sample
            continue
        executor.spin_once(timeout_sec=0.02)
        if now >= next_dump:
            dump()
            next_dump = now + 0.2
    dump()
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
