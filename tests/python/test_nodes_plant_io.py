"""plant_sim alone, with rclpy in the role of the controller: rclpy publishes
``/effort_controller/commands`` and reads ``/joint_states`` and ``/diagnostics``.

What the test proves (one test, phases in order, since ``wait_for_first_command`` makes
the order matter):

1. before any valid command the arm is held: time frozen (stamp constant), positions at
   their initial values, effort zero, ``applying_zero_torque`` true;
2. commands of the wrong length and with NaN / Inf are dropped and counted
   (``dropped_bad_length``, ``dropped_non_finite``), none is applied (the arm stays held),
   joint states stay finite;
3. a valid command is applied: the ``effort`` field of ``/joint_states`` equals it,
   time runs, ``applying_zero_torque`` false; NaN commands interleaved with it change
   nothing;
4. when commands stop, after about ``command_timeout`` the applied effort is zero and
   ``applying_zero_torque`` true again (``command_timeouts`` counted), while the
   simulation keeps publishing.
"""

from __future__ import annotations

import math
import time

import pytest
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

import nodes
from nodes import kv

pytestmark = pytest.mark.usefixtures("loopback_discovery")

FQN = "/plant_sim"


def cmd(*values: float) -> Float64MultiArray:
    m = Float64MultiArray()
    m.data = [float(v) for v in values]
    return m


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def counters(st) -> dict[str, int]:
    d = kv(st)
    return {k: int(d[k]) for k in ("dropped_bad_length", "dropped_non_finite", "commands_accepted", "command_timeouts")}


@pytest.mark.timeout(90)
def test_plant_drops_bad_commands_applies_valid_ones_and_times_out(launch, peer):
    timeout_s = 0.2
    states = peer.record(JointState, nodes.JOINT_STATES, qos_profile_sensor_data)
    peer.watch_diagnostics()
    pub = peer.publisher(Float64MultiArray, nodes.COMMANDS, 10)
    current: dict = {"make": lambda: None}
    periodic = peer.publish_periodically(pub, lambda: current["make"](), 200.0)
    launch.plant({"command_timeout": timeout_s, "diagnostics_period": 0.1})
    peer.spin_until(lambda: len(states) > 100, 10, "joint states")
    peer.wait_for_subscriber(pub)
    peer.spin_for(0.7)  # rclpy -> Rust discovery of the data path

    # 1. Held before the first valid command.
    held = states.msgs[-50:]
    q0 = list(held[0].position)
    assert all(list(m.position) == q0 and stamp_ns(m) == stamp_ns(held[0]) for m in held), "the arm moved before any command"
    assert all(list(m.effort) == [0.0, 0.0] for m in held)
    d = kv(peer.wait_diagnostic(FQN, lambda d: True, 5))
    assert d["applying_zero_torque"] == "true", d

    # 2. Bad commands: dropped, counted, not applied.
    before = counters(peer.diagnostics(FQN)[-1][1])
    phases = [
        ("dropped_bad_length", [cmd(1.0), cmd(1.0, 2.0, 3.0), cmd()]),
        ("dropped_non_finite", [cmd(math.nan, 1.0), cmd(1.0, math.inf), cmd(-math.inf, math.nan)]),
    ]
    for counter, bad in phases:
        i = {"n": 0}

        def make(bad=bad, i=i):
            i["n"] += 1
            return bad[i["n"] % len(bad)]

        sent0 = periodic.count
        t0 = time.monotonic()
        current["make"] = make
        peer.spin_for(0.4)
        current["make"] = lambda: None
        sent = periodic.count - sent0
        after = counters(peer.wait_diagnostic(FQN, lambda d: True, 5, since=time.monotonic() + 0.15))
        grown = after[counter] - before[counter]
        assert 0.5 * sent <= grown <= sent, f"{counter} grew by {grown} for {sent} sent"
        assert after["commands_accepted"] == 0, after
        window = states.since(t0)
        assert len(window) > 150, "the plant stopped publishing"
        assert all(list(m.position) == q0 for m in window), "a dropped command moved the arm"
        assert all(list(m.effort) == [0.0, 0.0] for m in window), "a dropped command was applied"
        assert all(math.isfinite(v) for m in window for v in (*m.position, *m.velocity, *m.effort))
        before = after
    assert kv(peer.diagnostics(FQN)[-1][1])["applying_zero_torque"] == "true"

    # 3. A valid command is applied; NaN commands interleaved with it change nothing.
    tau = (3.0, -2.0)
    k = {"n": 0}

    def valid_and_nan():
        k["n"] += 1
        return cmd(*tau) if k["n"] % 2 else cmd(math.nan, 0.0)

    current["make"] = valid_and_nan
    peer.spin_until(lambda: states.last and tuple(states.last.effort) == tau, 5, "the command in /joint_states effort")
    t_on = time.monotonic()
    peer.spin_for(0.5)
    window = states.since(t_on)
    # The plant's rate is checked by its own stamps below; this peer receives fewer states
    # when the host is busy (173 of ~500 beside a parallel cargo build, 2026-12-20).
    assert len(window) > 50
    assert all(tuple(m.effort) == tau for m in window), {tuple(m.effort) for m in window}
    assert stamp_ns(window[-1]) > stamp_ns(window[0]) + 300_000_000, "simulated time does not run"
    assert list(window[-1].position) != q0, "the arm does not move under torque"
    assert all(math.isfinite(v) for m in window for v in (*m.position, *m.velocity))
    d = kv(peer.wait_diagnostic(FQN, lambda d: True, 5, since=time.monotonic()))
    assert d["applying_zero_torque"] == "false", d
    assert int(d["commands_accepted"]) > 30 and int(d["dropped_non_finite"]) > before["dropped_non_finite"] + 30, d

    # 4. Commands stop: zero effort after about command_timeout.
    periodic.stop()
    t_stop = periodic.last_time
    peer.spin_until(
        lambda: states.times[-1] > t_stop and list(states.last.effort) == [0.0, 0.0], 5, "zero effort after the commands stopped"
    )
    t_zero = next(t for t, m in zip(states.times, states.msgs) if t > t_stop and list(m.effort) == [0.0, 0.0])
    assert 0.5 * timeout_s < t_zero - t_stop < timeout_s + 0.5, f"zero effort {t_zero - t_stop:.3f} s after the last command"
    print(f"\n[timeout] zero effort {t_zero - t_stop:.3f} s after the last command (command_timeout {timeout_s} s)")
    d = peer.wait_diagnostic(FQN, lambda d: d["applying_zero_torque"] == "true", 5, since=t_zero)
    assert int(kv(d)["command_timeouts"]) >= 1, kv(d)
    peer.spin_for(0.3)
    after = states.since(t_zero)
    assert len(after) > 120 and all(list(m.effort) == [0.0, 0.0] for m in after)
    assert stamp_ns(after[-1]) > stamp_ns(after[0]), "simulated time stopped after the timeout"
