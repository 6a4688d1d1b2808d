"""The closed loop plant_sim <-> farc_controller, watched by rclpy as `ros2 topic echo` would.

1. The torques on ``/effort_controller/commands`` reach an rclpy subscriber with the
   default QoS (reliable) *and* with ``qos_profile_sensor_data`` (best effort), at about
   the control rate (1 kHz), two finite values each.
"""

from __future__ import annotations

import math
import time

import pytest
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

import nodes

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
