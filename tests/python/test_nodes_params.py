"""The parameters of both nodes through rclpy's ``AsyncParameterClient`` (what
``ros2 param`` uses): list, get, describe, valid sets that take effect in the running
node, and invalid sets that are refused with a reason and change nothing.

Declarations: ``farc_controller/src/node_params.rs`` and ``plant_sim/src/node_params.rs``.
"""

from __future__ import annotations

import math
import time

import pytest
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

import nodes
from nodes import ParamClient

pytestmark = pytest.mark.usefixtures("loopback_discovery")

CONTROLLER_PARAMS = {
    "controller", "gravity_mode", "rate_hz", "joints", "state_timeout", "use_sim_time",
    "trigger", "monitor_every", "diagnostics_period", "spin_margin_us", "torque_limit",
    "farc.alpha", "farc.beta", "farc.lambda", "farc.lambda_u", "farc.lambda_w", "farc.epsilon",
    "farc.eta0", "farc.lambda0", "farc.delta0", "farc.delta_min", "farc.eps_hat_max",
    "farc.theta_max", "farc.theta_leakage", "farc.freeze_when_saturated",
    "learning.alpha", "learning.beta", "learning.lambda", "learning.lambda_tracking",
    "learning.composite_gain", "learning.torque_scale", "learning.outlier_threshold",
    "learning.filter_bandwidth", "prediction.filter_bandwidth", "prediction.window",
    "pd.gravity", "pd.link_masses", "pd.link_com", "pd.link_lengths",
    "fuzzy.centres", "fuzzy.width", "fuzzy.inputs", "pd.kp", "pd.kd",
    "trajectory.kind", "trajectory.centre", "trajectory.radius", "trajectory.omega",
    "trajectory.link_lengths", "trajectory.elbow", "trajectory.hold_q",
}  # fmt: skip
PLANT_PARAMS = {
    "gravity_mode", "rate_hz", "max_substep", "joints", "arm_file", "gravity",
    "initial_positions", "initial_velocities", "command_timeout", "lockstep",
    "wait_for_first_command", "publish_odometry", "publish_end_effector", "aux_every",
    "diagnostics_period", "max_joint_velocity", "use_sim_time",
}  # fmt: skip


def _check_listing_and_descriptors(pc: ParamClient, declared: set[str], read_only: set[str], writable: set[str], ranges: dict):
    names = pc.list()
    missing = declared - set(names)
    assert not missing, f"{pc.remote}: not listed: {sorted(missing)}"
    descs = dict(zip(names, pc.describe(*names)))
    for name, d in descs.items():
        assert d.name == name
        assert d.description and "not implemented" not in d.description, f"{name}: description {d.description!r}"
        assert d.type != ParameterType.PARAMETER_NOT_SET, name
    for name in read_only:
        assert descs[name].read_only, f"{pc.remote}: {name} should be read-only"
    for name in writable:
        assert not descs[name].read_only, f"{pc.remote}: {name} should be writable"
    for name, (kind, lo, hi) in ranges.items():
        d = descs[name]
        r = d.floating_point_range if kind == "float" else d.integer_range
        assert len(r) == 1, f"{name}: {kind} range missing: {d}"
        assert (r[0].from_value, r[0].to_value) == (lo, hi), f"{name}: range {r[0]}"
    return descs


@pytest.mark.timeout(60)
def test_controller_list_get_describe(launch, peer):
    """Every declared controller parameter is listed, has a non-empty description and a
    type; rate_hz, joints, use_sim_time are read-only, gains writable; ranges of
    farc.beta, state_timeout, rate_hz are the declared ones; get returns the defaults
    (and a start-up override), NOT_SET for an unknown name."""
    launch.controller({"farc.lambda_u": 4.5})
    pc = ParamClient(peer, "farc_controller")
    descs = _check_listing_and_descriptors(
        pc,
        CONTROLLER_PARAMS,
        read_only={"rate_hz", "joints", "use_sim_time", "trigger", "spin_margin_us", "farc.delta0", "trajectory.kind", "learning.filter_bandwidth"},
        writable={"controller", "gravity_mode", "farc.beta", "farc.alpha", "state_timeout", "pd.kp", "learning.beta", "learning.composite_gain"},
        ranges={
            "farc.beta": ("float", 1e-9, 1e9),
            "state_timeout": ("float", 1e-4, 10.0),
            "farc.alpha": ("float", 1e-9, 1e9),
            "rate_hz": ("int", 1, 20_000),
        },
    )
    assert descs["farc.alpha"].type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert descs["controller"].additional_constraints, "controller: the allowed values are not described"
    assert pc.get("controller", "rate_hz", "joints", "farc.beta", "farc.alpha", "farc.lambda_u", "no_such_parameter") == [
        "farc-learning", 1000, ["joint1", "joint2"], 500.0, [500.0, 500.0], 4.5, None,
    ]


@pytest.mark.timeout(60)
def test_plant_list_get_describe(launch, peer):
    """Every declared plant parameter is listed and described; rate_hz, joints, lockstep
    read-only, gravity_mode and command_timeout writable; ranges of command_timeout,
    max_substep, rate_hz present; get returns the defaults."""
    launch.plant()
    pc = ParamClient(peer, "plant_sim")
    _check_listing_and_descriptors(
        pc,
        PLANT_PARAMS,
        read_only={"rate_hz", "joints", "lockstep", "wait_for_first_command", "initial_positions"},
        writable={"gravity_mode", "command_timeout", "publish_odometry", "max_substep"},
        ranges={
            "command_timeout": ("float", 1e-4, 3600.0),
            "max_substep": ("float", 1e-6, 0.01),
            "rate_hz": ("int", 1, 20_000),
        },
    )
    assert pc.get("gravity_mode", "rate_hz", "command_timeout", "joints") == ["ground", 1000, 0.1, ["joint1", "joint2"]]


@pytest.mark.timeout(60)
def test_controller_set_pd_takes_effect(launch, peer):
    """Setting ``controller:=pd`` and ``gravity_mode:=space`` at run time switches the
    running law: with a constant reference (hold) and a constant state the torques become
    exactly the PD's ``kp (q_ref - q) - kd qd``, which the FARC torques before were not;
    ``get`` returns the new values."""
    hold = [0.1, 0.2]
    q, qd = [0.4, -0.1], [0.3, 0.2]
    expected = [250.0 * (h - x) - 25.0 * v for h, x, v in zip(hold, q, qd)]
    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 100)
    pub = peer.publisher(JointState, nodes.JOINT_STATES, 10)

    def state():
        m = JointState()
        m.name, m.position, m.velocity = ["joint1", "joint2"], q, qd
        return m

    launch.controller({"trajectory.kind": "hold", "trajectory.hold_q": hold} | nodes.STEADY)
    peer.publish_periodically(pub, state, 500.0)
    pc = ParamClient(peer, "farc_controller")
    peer.spin_until(lambda: cmds.msgs and any(abs(v) > 1e-3 for v in cmds.last.data), 10, "FARC torques")

    def is_pd(m):
        return all(abs(a - b) < 1e-9 for a, b in zip(m.data, expected))

    farc = cmds.msgs[-100:]
    assert not any(is_pd(m) for m in farc), "FARC torques already equal the PD's"
    for name, value in (("controller", "pd"), ("gravity_mode", "space")):
        r = pc.set(name, value)
        assert r.successful, f"{name}:={value} refused: {r.reason}"
    t_set = time.monotonic()
    peer.spin_until(lambda: cmds.times[-1] > t_set and is_pd(cmds.last), 5, f"PD torques {expected}")
    t_pd = time.monotonic()
    peer.spin_for(0.2)
    assert all(is_pd(m) for m in cmds.since(t_pd)), "torques left the PD law"
    assert pc.get("controller", "gravity_mode") == ["pd", "space"]


@pytest.mark.timeout(60)
def test_plant_set_space_releases_the_base(launch, peer):
    """With the loop running, ``gravity_mode:=space`` on the plant makes
    ``/plant_sim/base_odometry`` appear (none on the ground) and the base pose change over
    1-2 s as the arm's motion pushes it (free-floating model)."""
    odom = peer.record(Odometry, nodes.BASE_ODOMETRY, 50)
    states = peer.record(JointState, nodes.JOINT_STATES, 10)
    launch.plant()
    launch.controller(nodes.LIMITED)
    pc = ParamClient(peer, "plant_sim")
    peer.spin_until(lambda: len(states) > 200, 10, "joint states")
    peer.spin_for(0.5)
    assert len(odom) == 0, "base odometry on the ground model"
    r = pc.set("gravity_mode", "space")
    assert r.successful, r.reason
    peer.spin_until(lambda: len(odom) > 5, 5, "base odometry after the switch")
    first = odom.msgs[0].pose.pose
    peer.spin_for(1.5)
    last = odom.last.pose.pose
    moved = math.hypot(last.position.x - first.position.x, last.position.y - first.position.y)
    turned = abs(2 * math.atan2(last.orientation.z, last.orientation.w) - 2 * math.atan2(first.orientation.z, first.orientation.w))
    assert moved > 1e-4 or turned > 1e-4, f"the base did not move: {first} -> {last}"
    assert odom.last.header.frame_id == "orbit" and odom.last.child_frame_id == "base"
    assert pc.get1("gravity_mode") == "space"


def _refused(pc: ParamClient, name: str, value, type_=None, mentions: tuple[str, ...] = (), names_param: bool = True):
    before = pc.get1(name)
    r = pc.set(name, value, type_)
    assert not r.successful, f"{pc.remote}: {name} := {value!r} accepted"
    for word in ((name,) if names_param else ()) + tuple(mentions):
        assert word in r.reason, f"{pc.remote}: {name} := {value!r}: reason {r.reason!r} does not mention {word!r}"
    assert pc.get1(name) == before, f"{pc.remote}: {name} changed by a refused set"
    return r.reason


@pytest.mark.timeout(60)
def test_invalid_sets_are_refused_with_a_reason_and_change_nothing(launch, peer):
    """``gravity_mode: moon`` on both nodes, a negative gain ``farc.beta: -1``, the
    read-only ``rate_hz`` (both), a wrong type (string for ``farc.beta``, double for
    ``controller``), a wrong array length ``farc.alpha: [1.0]``, an unknown name: each is
    answered ``successful=False`` with a reason naming the parameter and the problem, and
    a later get shows the old value. The nodes keep running and keep a valid set working
    afterwards."""
    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 10)
    plant = launch.plant()
    ctl = launch.controller(nodes.LIMITED)
    pcs = {"farc_controller": ParamClient(peer, "farc_controller"), "plant_sim": ParamClient(peer, "plant_sim")}
    c, p = pcs["farc_controller"], pcs["plant_sim"]
    _refused(c, "gravity_mode", "moon", mentions=("moon",))
    _refused(p, "gravity_mode", "moon", mentions=("moon", "ground", "space"))
    for pc in (c, p):
        _refused(pc, "rate_hz", 500, mentions=("read-only",))
    _refused(c, "farc.beta", -1.0, mentions=("-1", "range"))
    _refused(c, "farc.beta", "big", Parameter.Type.STRING, mentions=("type",))
    _refused(c, "controller", 1.0, mentions=("type",))
    _refused(c, "farc.alpha", [1.0], mentions=("one value per joint",))
    _refused(c, "state_timeout", 0.0, mentions=("range",))
    _refused(p, "command_timeout", -0.5, mentions=("range",))
    r = c.set("no_such_parameter", 1.0)
    assert not r.successful and "no_such_parameter" in r.reason and "not declared" in r.reason, r.reason
    assert plant.running() and ctl.running()
    assert c.set("farc.beta", 400.0).successful and c.get1("farc.beta") == 400.0
    n = len(cmds)
    peer.spin_for(0.3)
    assert len(cmds) - n > 30, "the controller stopped publishing after refused sets"


@pytest.mark.timeout(60)
def test_plant_gravity_mode_refusal_names_the_parameter(launch, peer):
    """A refused ``gravity_mode`` set on the plant names the parameter ``gravity_mode`` in
    its reason, as every other rejection (and the controller's for the same value) does."""
    launch.plant()
    p = ParamClient(peer, "plant_sim")
    _refused(p, "gravity_mode", "moon", mentions=("moon",))
