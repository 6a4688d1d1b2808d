"""The closed loop plant_sim <-> farc_controller, watched by rclpy as `ros2 topic echo` would.

1. The torques on ``/effort_controller/commands`` reach an rclpy subscriber with the
   default QoS (reliable) *and* with ``qos_profile_sensor_data`` (best effort), at about
   the control rate (1 kHz), two finite values each.
2. With ``trigger:=state`` the loop tracks as it does with the timer (same run, same
   window), steps most states and never one twice, off the torque limit.
"""

from __future__ import annotations

import math
import statistics
import time

import pytest
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

import nodes
from nodes import kv

pytestmark = pytest.mark.usefixtures("loopback_discovery")


@pytest.mark.timeout(60)
def test_commands_echo_with_default_and_sensor_data_qos(launch, peer):
    """Both QoS profiles receive the controller's torques at > 300 msg/s while the loop
    runs, each with ``len(data) == 2`` and only finite values, and the plant's joint
    states follow (so the commands are live, not a burst of zeros).

    Fails if the command writer were best effort (the default reader would get nothing),
    if the controller published at a fraction of its rate, or sent the wrong length."""
    reliable = peer.record(Float64MultiArray, nodes.COMMANDS, 10)
    sensor = peer.record(Float64MultiArray, nodes.COMMANDS, qos_profile_sensor_data)
    states = peer.record(JointState, nodes.JOINT_STATES, qos_profile_sensor_data)
    launch.plant()
    launch.controller(nodes.LIMITED)
    peer.spin_until(lambda: len(reliable) > 50 and len(sensor) > 50, 15, "commands on both subscriptions")
    t0 = time.monotonic()
    peer.spin_for(2.0)
    t1 = time.monotonic()
    for name, rec in (("default QoS", reliable), ("sensor_data QoS", sensor)):
        window = rec.between(t0, t1)
        rate = len(window) / (t1 - t0)
        assert rate > 300, f"{name}: {rate:.0f} msg/s"
        assert all(len(m.data) == 2 for m in window), f"{name}: lengths {set(len(m.data) for m in window)}"
        assert all(math.isfinite(v) for m in window for v in m.data), name
        assert any(abs(v) > 1e-3 for m in window for v in m.data), f"{name}: only zero torques"
    js = states.between(t0, t1)
    assert len(js) > 300 and all(math.isfinite(p) for m in js for p in m.position)
    print(f"\n[rates] default {len(reliable.between(t0, t1)) / (t1 - t0):.0f}/s, "
          f"sensor_data {len(sensor.between(t0, t1)) / (t1 - t0):.0f}/s, joint_states {len(js) / (t1 - t0):.0f}/s")


def _track(launch, peer, params: dict, settle_s: float, window_s: float) -> dict:
    """Starts the plant and a controller with ``params``, waits ``settle_s`` after the
    first tracking error, records for ``window_s``; returns what the window saw."""
    commands = peer.record(Float64MultiArray, nodes.COMMANDS, 1000)
    states = peer.record(JointState, nodes.JOINT_STATES, qos_profile_sensor_data)
    errors = peer.record(JointState, nodes.TRACKING_ERROR, 100)
    peer.watch_diagnostics()
    launch.plant()
    launch.controller(nodes.LIMITED | {"diagnostics_period": 0.5} | params)
    peer.spin_until(lambda: len(errors) > 0, 20, "the closed loop's first tracking error")
    peer.spin_for(settle_s)
    d0 = kv(peer.diagnostics("/farc_controller")[-1][1])
    t0 = time.monotonic()
    peer.spin_for(window_s)
    t1 = time.monotonic()
    peer.spin_for(0.6)  # one diagnostics period past the window
    d1 = kv(peer.diagnostics("/farc_controller")[-1][1])
    cmd, err = commands.between(t0, t1), errors.between(t0, t1)
    out = {
        "commands": len(cmd),
        "states": len(states.between(t0, t1)),
        "at_limit": sum(any(abs(v) >= 200.0 - 1e-9 for v in m.data) for m in cmd) / max(1, len(cmd)),
        "finite": all(math.isfinite(v) for m in cmd for v in m.data),
        "rms_e": math.sqrt(sum(sum(v * v for v in m.position) for m in err) / max(1, len(err))),
        "median_e": statistics.median(math.hypot(*m.position) for m in err) if err else math.inf,
        "errors": len(err),
        "d0": d0,
        "d1": d1,
    }
    for rec in (commands, states, errors):
        peer.unrecord(rec)
    launch.shutdown()
    return out


@pytest.mark.timeout(120)
def test_state_triggered_controller_steps_once_per_state_and_tracks_as_the_timer_does(launch, peer):
    """``trigger:=state`` is a working control loop, not only a mode that starts: the same
    plant and law, triggered by each joint state instead of the 1 kHz timer, tracks the
    circle as well (over the same window of the same run: the median joint error |e| at most
    1.5x the timer loop's + 20 urad, the RMS at most 3x, which a stall of a busy machine
    can raise but a wrong time base raises everywhere), publishes one command per state stepped (its
    ``periods`` grow by at most its ``states_accepted``, and every accepted state it did not
    step is counted in ``states_superseded``), and stays off the torque limit with finite
    torques.

    Fails if the state trigger stepped on the wrong time base (a phantom error of
    q_d's speed times a period), skipped states, or published twice per state."""
    timer = _track(launch, peer, {}, settle_s=4.0, window_s=4.0)
    state = _track(launch, peer, {"trigger": "state"}, settle_s=4.0, window_s=4.0)
    report = (
        f"\n[trigger] timer: RMS |e| {timer['rms_e'] * 1e6:.1f} urad, median {timer['median_e'] * 1e6:.1f} urad"
        f" over {timer['errors']} samples, "
        f"{timer['commands']} commands / {timer['states']} states, at limit {timer['at_limit']:.2%}"
        f"\n[trigger] state: RMS |e| {state['rms_e'] * 1e6:.1f} urad, median {state['median_e'] * 1e6:.1f} urad"
        f" over {state['errors']} samples, "
        f"{state['commands']} commands / {state['states']} states, at limit {state['at_limit']:.2%}"
        f"\n[trigger] state diagnostics at the end: {state['d1']}"
    )
    print(report)
    for name, r in (("timer", timer), ("state", state)):
        assert r["finite"], f"{name}: a non-finite torque{report}"
        assert r["errors"] > 0 and r["commands"] > 0, f"{name}: nothing recorded{report}"
        assert r["at_limit"] < 0.01, f"{name}: {r['at_limit']:.2%} of commands at the limit{report}"
    assert state["median_e"] <= 1.5 * timer["median_e"] + 20e-6, report
    assert state["rms_e"] <= 3.0 * timer["rms_e"] + 20e-6, report
    # At most one period per accepted state, and every accepted state either stepped or
    # counted superseded, by the controller itself over the window (the counters come from
    # the same status, so no DDS loss enters this comparison). A state that arrives while
    # the previous one is being stepped replaces it in the latest-wins buffer (measured: 3
    # of 4500 idle; 133 of 4715, 2.8 %, and 433 of 4328, 10 %, with both cores busy with
    # parallel builds, 2026-12-22). The two ends of the window may each see up to the
    # states the subscriber accepted since the loop last ran (a stall: 5-40 ms here), hence
    # the 1 % + 50 allowance; a loop that stepped a state twice, or lost states without
    # counting them, breaks it.
    d = lambda k: int(state["d1"][k]) - int(state["d0"][k])  # noqa: E731
    accounted = d("periods") + d("states_superseded")
    assert d("periods") <= d("states_accepted"), f"periods +{d('periods')}, states_accepted +{d('states_accepted')}{report}"
    assert abs(accounted - d("states_accepted")) <= 0.01 * d("states_accepted") + 50, (
        f"periods +{d('periods')} + superseded +{d('states_superseded')} against states_accepted "
        f"+{d('states_accepted')}{report}"
    )
    assert d("states_superseded") < 0.5 * d("states_accepted"), f"most states never stepped{report}"
    assert d("step_failures") == 0 and d("state_samples_repeated") == 0, report
