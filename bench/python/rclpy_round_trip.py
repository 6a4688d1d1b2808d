"""State-to-command round trip between two rclpy nodes (the stock ROS 2 Python client with
Fast DDS), the reference figure for `tests/src/bin/loop_bench.rs` (BENCHMARKS.md).

Same conversation as the Rust benchmark with `trigger:=state`:

* `pong` plays the controller: for each `/joint_states` (sensor_msgs/JointState) it
  publishes `/effort_controller/commands` (std_msgs/Float64MultiArray) with the PD law of a
  zero reference, `tau = -kp q` (kp = 250), from its subscription callback.
* `ping` plays the plant: publishes a JointState at `--rate` Hz whose `q = k * 1e-7 rad`
  tags it with its index k, decodes k back from each command, and reports the latency from
  its publish call to the command's arrival in its callback, after a warm-up.

QoS as the nodes use them: writers reliable, volatile, keep-last 10; readers best effort,
depth 1. Not a pytest test (no `test_` prefix); run inside the loopback-only namespace:

    source launch_scripts/python_env.sh
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=77 tests/netns.sh \\
        python bench/python/rclpy_round_trip.py both --seconds 60

`both` starts `pong` as a second process and runs `ping`; the result is one JSON line.
"""

import argparse
import json
import os
import subprocess
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

STEP = 1e-7
KP = 250.0
WRITER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
READER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)


def pong():
    rclpy.init()
    node = rclpy.create_node("rclpy_pong")
    pub = node.create_publisher(Float64MultiArray, "/effort_controller/commands", WRITER)

    def on_state(msg):
        out = Float64MultiArray()
        out.data = [-KP * q for q in msg.position]
        pub.publish(out)

    node.create_subscription(JointState, "/joint_states", on_state, READER)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass


def percentile(sorted_values, p):
    if not sorted_values:
        return float("nan")
    return sorted_values[round((len(sorted_values) - 1) * p)]


def ping(seconds, rate, warmup_s):
    rclpy.init()
    node = rclpy.create_node("rclpy_ping")
    pub = node.create_publisher(JointState, "/joint_states", WRITER)
    warmup = int(warmup_s * rate)
    total = int(seconds * rate) + warmup
    sent = [0] * total
    arrived = [0] * total

    def on_command(msg):
        t = time.perf_counter_ns()
        if len(msg.data) != 2:
            return
        k = round(-msg.data[0] / (KP * STEP))
        if 1 <= k < total and sent[k] and not arrived[k]:
            arrived[k] = t

    node.create_subscription(Float64MultiArray, "/effort_controller/commands", on_command, READER)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    period_ns = int(1e9 / rate)
    msg = JointState()
    msg.name = ["joint1", "joint2"]
    msg.velocity = [0.0, 0.0]
    start = time.perf_counter_ns()
    nxt = start
    k = 0
    cpu0 = os.times()
    while k < total:
        now = time.perf_counter_ns()
        if now >= nxt:
            msg.header.stamp.sec = (now - start) // 1_000_000_000
            msg.header.stamp.nanosec = (now - start) % 1_000_000_000
            msg.position = [k * STEP, k * STEP]
            sent[k] = time.perf_counter_ns()
            pub.publish(msg)
            k += 1
            nxt += period_ns
        else:
            executor.spin_once(timeout_sec=max(0.0, (nxt - now) * 1e-9))
    end = time.perf_counter_ns() + 50_000_000
    while time.perf_counter_ns() < end:
        executor.spin_once(timeout_sec=0.005)
    cpu1 = os.times()
    lat = sorted((arrived[j] - sent[j]) * 1e-9 for j in range(warmup, total) if arrived[j])
    n = len(lat)
    p = 1.0 / rate
    result = {
        "pair": "rclpy<->rclpy",
        "rate_hz": rate,
        "seconds": seconds,
        "states_sent": total - warmup,
        "commands_decoded": n,
        "median_us": percentile(lat, 0.5) * 1e6,
        "p90_us": percentile(lat, 0.9) * 1e6,
        "p99_us": percentile(lat, 0.99) * 1e6,
        "max_us": (lat[-1] if lat else float("nan")) * 1e6,
        "late_pct": 100.0 * sum(1 for v in lat if v > 0.2 * p) / max(n, 1),
        "too_late_pct": 100.0 * sum(1 for v in lat if v > p) / max(n, 1),
        "ping_cpu_pct": 100.0
        * ((cpu1.user - cpu0.user) + (cpu1.system - cpu0.system))
        / ((time.perf_counter_ns() - start) * 1e-9),
    }
    print(json.dumps(result), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("role", choices=["ping", "pong", "both"])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--warmup", type=float, default=2.0)
    a = ap.parse_args()
    if a.role == "pong":
        pong()
    elif a.role == "ping":
        ping(a.seconds, a.rate, a.warmup)
    else:
        child = subprocess.Popen([sys.executable, __file__, "pong"])
        try:
            time.sleep(1.0)  # let the pong node come up and be discovered
            ping(a.seconds, a.rate, a.warmup)
        finally:
            child.send_signal(2)
            try:
                child.wait(timeout=5)
            except subprocess.TimeoutExpired:
                child.kill()


if __name__ == "__main__":
    main()
