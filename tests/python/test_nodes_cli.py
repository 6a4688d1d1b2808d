"""ROS 2 command-line conventions of both binaries, checked from the ROS graph with rclpy:
node renaming (``-r __node:=``), namespacing (``-r __ns:=``), topic remapping, parameter
files (node-name keys and ``/**``), and bad parameter files (exit non-zero, naming the
parameter).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

import nodes
from nodes import CONTROLLER, PLANT, ParamClient, kv

pytestmark = pytest.mark.usefixtures("loopback_discovery")


def services_of(peer: nodes.Peer) -> set[str]:
    return {name for name, _ in peer.node.get_service_names_and_types()}


def nonzero(m) -> bool:
    return any(abs(v) > 1e-6 for v in m.data)


def state_msg() -> JointState:
    m = JointState()
    m.name, m.position, m.velocity = ["joint1", "joint2"], [0.3, 0.8], [0.0, 0.0]
    return m


@pytest.mark.timeout(60)
def test_node_rename(launch, peer):
    """``-r __node:=other_name``: the node is /other_name in the graph, its parameter
    services are under /other_name (and none under /farc_controller), its diagnostics
    carry that name, and it still controls on the absolute topics."""
    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 10)
    peer.watch_diagnostics()
    launch.controller({"diagnostics_period": 0.1}, remaps={"__node": "other_name"})
    pc = ParamClient(peer, "other_name")
    assert pc.get1("controller") == "farc-learning"
    assert ("other_name", "/") in peer.node.get_node_names_and_namespaces()
    svcs = services_of(peer)
    assert "/other_name/get_parameters" in svcs and "/other_name/set_parameters" in svcs
    assert not any(s.startswith("/farc_controller/") for s in svcs), sorted(svcs)
    peer.wait_diagnostic("/other_name", lambda d: True, 5)
    peer.spin_until(lambda: len(cmds) > 20, 5, "commands on /effort_controller/commands")


@pytest.mark.timeout(60)
def test_namespace(launch, peer):
    """``-r __ns:=/robot``: parameter services under /robot/farc_controller (the plant's
    under /robot/plant_sim); the project's absolute topic names stay absolute, so the
    namespaced pair still closes the loop on /joint_states and /effort_controller/commands."""
    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 10)
    states = peer.record(JointState, nodes.JOINT_STATES, 10)
    launch.plant(remaps={"__ns": "/robot"})
    launch.controller(nodes.LIMITED, remaps={"__ns": "/robot"})
    c = ParamClient(peer, "/robot/farc_controller")
    p = ParamClient(peer, "/robot/plant_sim")
    assert c.get1("controller") == "farc-learning" and p.get1("gravity_mode") == "ground"
    names = peer.node.get_node_names_and_namespaces()
    assert ("farc_controller", "/robot") in names and ("plant_sim", "/robot") in names, names
    svcs = services_of(peer)
    assert "/robot/farc_controller/describe_parameters" in svcs
    assert "/farc_controller/describe_parameters" not in svcs
    peer.spin_until(lambda: len(cmds) > 100 and nonzero(cmds.last) and len(states) > 100, 10, "the loop on the absolute topics")


@pytest.mark.timeout(60)
def test_topic_remap(launch, peer):
    """``-r /joint_states:=/robot/joint_states``: states published on /joint_states are
    ignored (zero torque for 1 s) and the same states on /robot/joint_states drive the
    controller (nonzero torque); the graph shows its subscription on the new name."""
    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 100)
    plain = peer.publisher(JointState, nodes.JOINT_STATES, 10)
    robot = peer.publisher(JointState, "/robot/joint_states", 10)
    launch.controller(remaps={"/joint_states": "/robot/joint_states"})
    peer.spin_until(lambda: peer.node.count_subscribers("/robot/joint_states") >= 1, 5, "a subscriber on /robot/joint_states")
    assert peer.node.count_subscribers(nodes.JOINT_STATES) == 0
    peer.publish_periodically(plain, state_msg, 200.0)
    peer.spin_until(lambda: len(cmds) > 50, 5, "commands")
    t0 = time.monotonic()
    peer.spin_for(1.0)
    ignored = cmds.since(t0)
    assert len(ignored) > 200 and not any(nonzero(m) for m in ignored), "states on the old name reached the controller"
    peer.publish_periodically(robot, state_msg, 200.0)
    peer.spin_until(lambda: nonzero(cmds.last), 5, "torques from /robot/joint_states")


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.timeout(60)
def test_params_file_with_node_keys(launch, peer, tmp_path):
    """One file with a section per node name (``farc_controller:``, ``plant_sim:``, plus a
    section for a node that is not running) given to both nodes: each gets its own
    values, nested keys flatten to dotted names, read-only parameters are settable at
    start-up (``rate_hz: 500`` makes the controller publish at ~500/s), and the other
    sections do not leak across nodes."""
    f = _write(
        tmp_path,
        "params.yaml",
        """\
farc_controller:
  ros__parameters:
    controller: pd
    rate_hz: 500
    farc:
      beta: 123.0
    pd:
      kp: [100.0, 90.0]
plant_sim:
  ros__parameters:
    command_timeout: 0.25
    gravity_mode: space
someone_else:
  ros__parameters:
    no_such_parameter: 1
""",
    )
    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 100)
    launch.plant(params_files=[f])
    launch.controller(nodes.LIMITED, params_files=[f])
    c = ParamClient(peer, "farc_controller")
    p = ParamClient(peer, "plant_sim")
    assert c.get("controller", "rate_hz", "farc.beta", "pd.kp", "gravity_mode") == ["pd", 500, 123.0, [100.0, 90.0], "ground"]
    assert p.get("command_timeout", "gravity_mode", "rate_hz") == [0.25, "space", 1000]
    peer.spin_until(lambda: len(cmds) > 50, 5, "commands")
    t0 = time.monotonic()
    peer.spin_for(1.0)
    rate = cmds.count_since(t0) / (time.monotonic() - t0)
    assert 250 < rate < 650, f"{rate:.0f} commands/s with rate_hz 500 (nominal 500; 1000 is the default)"


@pytest.mark.timeout(60)
def test_params_file_with_wildcard_key(launch, peer, tmp_path):
    """A ``/**`` section applies to every node: both get ``gravity_mode: space`` and
    ``diagnostics_period: 0.2``; a later node-name section in the same file wins over
    ``/**`` for that node."""
    f = _write(
        tmp_path,
        "all.yaml",
        """\
/**:
  ros__parameters:
    gravity_mode: space
    diagnostics_period: 0.2
/farc_controller:
  ros__parameters:
    diagnostics_period: 0.3
""",
    )
    launch.plant(params_files=[f])
    launch.controller(nodes.LIMITED, params_files=[f])
    c = ParamClient(peer, "farc_controller")
    p = ParamClient(peer, "plant_sim")
    assert c.get("gravity_mode", "diagnostics_period") == ["space", 0.3]
    assert p.get("gravity_mode", "diagnostics_period") == ["space", 0.2]
    st = peer.wait_diagnostic("/plant_sim", lambda d: True, 5)
    assert kv(st)["gravity_mode"] == "space"


BAD_FILES = [
    pytest.param(CONTROLLER, "farc_controller:\n  ros__parameters:\n    no_such_gain: 1.0\n", ("no_such_gain", "not declared"), id="controller-unknown"),
    pytest.param(CONTROLLER, "farc_controller:\n  ros__parameters:\n    farc:\n      beta: -1.0\n", ("farc.beta", "range"), id="controller-negative-beta"),
    pytest.param(CONTROLLER, "farc_controller:\n  ros__parameters:\n    rate_hz: fast\n", ("rate_hz", "type"), id="controller-wrong-type"),
    pytest.param(CONTROLLER, "/**:\n  ros__parameters:\n    farc:\n      alpha: [1.0]\n", ("farc.alpha",), id="controller-alpha-length"),
    pytest.param(CONTROLLER, "farc_controller:\n  ros__parameters:\n    gravity_mode: moon\n", ("gravity_mode", "moon"), id="controller-moon"),
    pytest.param(PLANT, "plant_sim:\n  ros__parameters:\n    no_such_option: true\n", ("no_such_option", "not declared"), id="plant-unknown"),
    pytest.param(PLANT, "plant_sim:\n  ros__parameters:\n    command_timeout: -1.0\n", ("command_timeout", "range"), id="plant-negative-timeout"),
    pytest.param(
        PLANT,
        "plant_sim:\n  ros__parameters:\n    gravity_mode: moon\n",
        ("gravity_mode", "moon"),
        id="plant-moon",
    ),
]


@pytest.mark.timeout(30)
@pytest.mark.parametrize("kind,text,mentions", BAD_FILES)
def test_bad_params_file_exits_nonzero_naming_the_parameter(launch, tmp_path, kind, text, mentions):
    """A parameter file with an unknown parameter, an out-of-range or wrongly typed value,
    a wrong array length or an invalid choice: the node exits by itself with a non-zero
    code (before serving anything) and its output names the parameter and the problem."""
    f = _write(tmp_path, "bad.yaml", text)
    rc, log = launch.run_to_exit(kind, timeout=15, params_files=[f])
    assert rc not in (0, None) and rc > 0, f"exit {rc}"
    for word in mentions:
        assert word in log, f"the output does not mention {word!r}:\n{log[-2000:]}"
    assert not nodes.READY_PATTERNS[kind].search(log), "the node started anyway"


@pytest.mark.timeout(30)
@pytest.mark.parametrize("kind", [CONTROLLER, PLANT])
def test_missing_or_malformed_params_file_exits_nonzero(launch, tmp_path, kind):
    """A ``--params-file`` that does not exist, or is not valid YAML, stops the node with a
    non-zero exit and a message naming the file / the problem."""
    rc, log = launch.run_to_exit(kind, timeout=15, params_files=[tmp_path / "nope.yaml"])
    assert rc > 0 and "nope.yaml" in log, (rc, log[-1500:])
    bad = _write(tmp_path, "broken.yaml", "farc_controller:\n  ros__parameters:\n    controller: [pd\n")
    rc, log = launch.run_to_exit(kind, timeout=15, params_files=[bad])
    assert rc > 0 and "broken.yaml" in log, (rc, log[-1500:])
