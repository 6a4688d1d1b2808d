"""Restarting and stopping the nodes.

* Restart: with both nodes running, the controller is stopped (SIGINT) and started
  again: commands stop, the plant falls back to zero torque (``applying_zero_torque``
  true), then commands flow again and the plant applies them (false). Likewise the
  plant is restarted under a running controller: the controller sees stale state
  (zero torque, ``state`` = ``stale state``) and resumes when the new plant publishes.
* Stop and continue: SIGSTOP then SIGCONT (Ctrl-Z and ``fg``, a debugger attaching) to
  either node, then the other: both keep running and exchanging data afterwards.
* Shutdown: SIGINT or SIGTERM to the controller makes the last command an rclpy
  subscriber receives all zeros (after nonzero ones) and the process exit 0 within a
  few seconds; the plant exits 0 on SIGINT and SIGTERM; both remove every endpoint
  before their DDS participant stops (no "Cannot remove ..." in their logs).
"""

from __future__ import annotations

import math
import signal
import time

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

import nodes
from nodes import kv

pytestmark = pytest.mark.usefixtures("loopback_discovery")

PLANT, CONTROLLER = "/plant_sim", "/farc_controller"
FAST_DIAG = {"diagnostics_period": 0.1}
# A controller restarted under an arm that drifted under zero torque starts far from its
# reference: without a torque limit the law can drive the simulation to divergence.
LIMITED = nodes.LIMITED


def nonzero(m) -> bool:
    return any(abs(v) > 1e-6 for v in m.data)


def norm(v) -> float:
    return math.sqrt(sum(x * x for x in v))


@pytest.mark.timeout(90)
def test_restart_controller_under_running_plant(launch, peer):
    """Controller SIGINT -> exit 0, no commands, plant ``applying_zero_torque`` true;
    controller restarted -> commands flow at the control rate again, the plant applies
    them (false), and the tracking error published by the new controller settles (median
    norm of 50 consecutive samples below 0.05 rad within 5 s; ~1 s on an idle machine; the
    arm drifted ~0.3 rad under zero torque in between). Torque limited to 200 N m, see
    ``LIMITED``."""
    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 100)
    err = peer.record(JointState, nodes.TRACKING_ERROR, 100)
    peer.watch_diagnostics()
    launch.plant(FAST_DIAG)
    ctl = launch.controller(FAST_DIAG | LIMITED)
    peer.wait_diagnostic(PLANT, lambda d: d["applying_zero_torque"] == "false", 10, what="the plant applying commands")
    # rclpy may match the controller's writer later than the plant does (seen on a loaded
    # machine: no command received before the stop).
    peer.spin_until(lambda: len(cmds) > 10, 10, "commands reaching rclpy")
    rc, took = ctl.stop(signal.SIGINT)
    assert rc == 0 and took < 3.0, (rc, took)
    t_stop = time.monotonic()
    peer.wait_diagnostic(PLANT, lambda d: d["applying_zero_torque"] == "true", 5, since=t_stop, what="zero torque without a controller")
    n = len(cmds)
    assert not nonzero(cmds.last), "the stopped controller's last command was not zero"
    peer.spin_for(0.3)
    assert len(cmds) == n, f"{len(cmds) - n} commands with the controller stopped"
    t_restart = time.monotonic()
    launch.controller(FAST_DIAG | LIMITED)
    peer.wait_diagnostic(PLANT, lambda d: d["applying_zero_torque"] == "false", 10, since=t_restart, what="the plant applying the new controller's commands")
    t_on = time.monotonic()
    peer.spin_for(1.0)
    # rclpy's receive counts: > 10 % of nominal. This peer received 9-46 %
    # of the nominal 1 kHz beside a parallel cargo build (2026-12-20); a stopped loop gives 0.
    window = cmds.between(t_on, time.monotonic())
    assert len(window) > 100, f"{len(window)} commands in 1 s after the restart (nominal 1000)"
    assert all(nonzero(m) for m in window[-100:])

    def settled():
        recent = [norm(m.position) for m in err.since(t_on)[-50:]]
        return len(recent) == 50 and sorted(recent)[25] < 0.05

    peer.spin_until(settled, 4.0, "the new controller's tracking error to settle (median of 50 < 0.05 rad)")
    print(f"\n[restart] settled {time.monotonic() - t_on:.2f} s after the plant applied the new commands")


@pytest.mark.timeout(90)
def test_restart_plant_under_running_controller(launch, peer):
    """Plant SIGINT -> exit 0; the controller's state goes stale: zero torques and
    ``state`` = ``stale state``. A new plant -> the controller's ``state`` is ``ok`` again,
    torques are nonzero, the new plant applies them and publishes at its rate, and the
    controller reports no failed control steps. (The new plant starts at the circle's
    start while the controller's reference has moved on: a large initial error, hence
    ``LIMITED``.)"""
    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 100)
    states = peer.record(JointState, nodes.JOINT_STATES, 100)
    peer.watch_diagnostics()
    plant = launch.plant(FAST_DIAG)
    launch.controller(FAST_DIAG | LIMITED)
    peer.wait_diagnostic(CONTROLLER, lambda d: d["state"] == "ok", 10)
    peer.spin_until(lambda: cmds.msgs and nonzero(cmds.last), 5, "nonzero torques")
    rc, took = plant.stop(signal.SIGINT)
    assert rc == 0 and took < 3.0, (rc, took)
    t_stop = time.monotonic()
    peer.wait_diagnostic(CONTROLLER, lambda d: d["state"] == "stale state", 5, since=t_stop)
    peer.spin_for(0.3)
    # Commands arrive in order; rclpy may still be working through ones sent before the
    # state went stale, so look from the first zero command after the stop.
    after_stop = cmds.since(t_stop)
    first_zero = next((i for i, m in enumerate(after_stop) if not nonzero(m)), None)
    assert first_zero is not None, "no zero torque after the plant stopped"
    gap = after_stop[first_zero:]
    # > 10 % of the nominal 300 as rclpy receives them (9-46 % under a parallel cargo build).
    assert len(gap) > 30 and not any(nonzero(m) for m in gap), "the controller must publish zeros without a plant"
    t_restart = time.monotonic()
    launch.plant(FAST_DIAG)
    peer.wait_diagnostic(CONTROLLER, lambda d: d["state"] == "ok", 10, since=t_restart)
    peer.wait_diagnostic(PLANT, lambda d: d["applying_zero_torque"] == "false", 10, since=t_restart)
    t_on = time.monotonic()
    peer.spin_for(1.0)
    t_end = time.monotonic()
    window = cmds.between(t_on, t_end)
    # Rates as rclpy receives them (nominal 1 kHz each): > 10 %, as above.
    assert len(window) > 100 and sum(map(nonzero, window)) > 0.95 * len(window)
    assert len(states.between(t_on, t_end)) > 100
    d = kv(peer.wait_diagnostic(CONTROLLER, lambda d: True, 5, since=t_end))
    assert d["step_failures"] == "0" and d["state"] == "ok", d


@pytest.mark.timeout(60)
def test_nodes_survive_sigstop_and_sigcont(launch, peer):
    """SIGSTOP, 0.3 s, SIGCONT to the controller, then to the plant: afterwards both run,
    commands and joint states arrive at their rates again, the plant applies the commands,
    and neither node's DDS event loop ended. (Linux makes a wait in ``epoll_wait`` fail with
    EINTR after a stop and continue; RustDDS 0.15.1 ended its event loop and discovery
    thread on it, so a node went silent while its process lived on: ``vendor/README.md``.)"""
    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 1000)
    states = peer.record(JointState, nodes.JOINT_STATES, 1000)
    peer.watch_diagnostics()
    plant = launch.plant(FAST_DIAG)
    ctl = launch.controller(FAST_DIAG | LIMITED)
    peer.wait_diagnostic(PLANT, lambda d: d["applying_zero_torque"] == "false", 10, what="the plant applying commands")
    for proc in (ctl, plant):
        proc.send_signal(signal.SIGSTOP)
        peer.spin_for(0.3)
        proc.send_signal(signal.SIGCONT)
        peer.spin_for(0.5)
    t_on = time.monotonic()
    c0 = kv(peer.wait_diagnostic(CONTROLLER, lambda d: True, 5, since=t_on))
    p0 = kv(peer.wait_diagnostic(PLANT, lambda d: True, 5, since=t_on))
    t_on = time.monotonic()
    peer.spin_for(1.0)
    t_end = time.monotonic()
    c1 = kv(peer.wait_diagnostic(CONTROLLER, lambda d: True, 5, since=t_end))
    p1 = kv(peer.wait_diagnostic(PLANT, lambda d: True, 5, since=t_end))
    assert ctl.running() and plant.running(), (ctl.log_tail(), plant.log_tail())
    # Both loops run at their rate again, by their own counts (nominal 1 kHz each, over at
    # least the 1 s window); rclpy receives both streams (this peer receives fewer when the
    # host is busy: 458 commands and 387 states in 1 s beside a parallel cargo build).
    periods = int(c1["periods"]) - int(c0["periods"])
    published = int(p1["states_published"]) - int(p0["states_published"])
    n_cmds, n_states = len(cmds.between(t_on, t_end)), len(states.between(t_on, t_end))
    assert periods > 500 and published > 500, f"after stop/continue: {periods} controller periods, {published} plant states"
    assert n_cmds > 50 and n_states > 50, f"after stop/continue: {n_cmds} commands, {n_states} states received in 1 s"
    peer.wait_diagnostic(PLANT, lambda d: d["applying_zero_torque"] == "false", 5, since=t_end, what="the plant applying commands after stop/continue")
    for proc in (ctl, plant):
        assert "poll failed" not in proc.log() and "Failed in waiting of poll" not in proc.log(), proc.log_tail()


def _controller_with_torques(launch, peer):
    """A controller driven by rclpy joint states (kept publishing) with nonzero torques."""
    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 1000)
    pub = peer.publisher(JointState, nodes.JOINT_STATES, 10)

    def state():
        m = JointState()
        m.name, m.position, m.velocity = ["joint1", "joint2"], [0.3, 0.8], [0.0, 0.0]
        return m

    # A long state_timeout: a publisher thread starved on a loaded machine must not make
    # the torque zero before the signal.
    ctl = launch.controller({"controller": "pd", "state_timeout": 2.0})
    peer.publish_periodically(pub, state, 500.0)
    peer.spin_until(lambda: len(cmds) > 100 and all(nonzero(m) for m in cmds.msgs[-50:]), 10, "nonzero torques")
    return ctl, cmds


@pytest.mark.timeout(60)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_controller_stops_with_a_final_zero_command(launch, peer, sig):
    """While fresh states keep arriving (so only the shutdown can zero the torque), the
    signal makes the controller publish one final all-zero command and exit 0 within 3 s;
    the last command received is that zero and the ones before it are not."""
    ctl, cmds = _controller_with_torques(launch, peer)
    t_sig = time.monotonic()
    ctl.send_signal(sig)
    rc = ctl.wait_exit(5.0)
    took = time.monotonic() - t_sig
    assert rc == 0 and took < 3.0, f"exit {rc} after {took:.2f} s:\n{ctl.log_tail()}"
    peer.spin_for(0.5)  # deliver what is still in flight
    assert len(cmds) > 100
    last = cmds.last
    assert len(last.data) == 2 and all(v == 0.0 for v in last.data), f"last command {list(last.data)}"
    before = cmds.msgs[-6:-1]
    assert all(nonzero(m) for m in before), "zero torques before the shutdown: the final zero proves nothing"
    assert "final zero command" in ctl.log()


@pytest.mark.timeout(60)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_controller_exits_promptly(launch, peer, sig):
    """Exit 0 within 3 s of the signal, with the loop running against a live plant."""
    launch.plant()
    ctl = launch.controller(LIMITED)
    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 100)
    peer.spin_until(lambda: len(cmds) > 100, 10, "commands")
    rc, took = ctl.stop(sig, timeout=5.0)
    assert rc == 0 and took < 3.0, f"exit {rc} after {took:.2f} s:\n{ctl.log_tail()}"
    assert_left_cleanly(ctl)


def assert_left_cleanly(proc) -> None:
    """Every endpoint was removed while the DDS participant still ran: RustDDS logs "Cannot
    remove Writer/Reader" for one dropped after it (15 at every exit, before
    ``Started::shutdown``), ros2-client "Cannot notify spin task" if the node outlived the
    spinner."""
    log = proc.log()
    for bad in ("Cannot remove", "Cannot notify spin task"):
        assert bad not in log, f"shutdown: {bad!r} in the log:\n{proc.log_tail()}"


@pytest.mark.timeout(60)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_plant_exits_zero_on_signal(launch, peer, sig):
    """The plant, simulating under a controller, exits 0 within 3 s of SIGINT / SIGTERM
    and leaves the ROS graph (clean exit: its node disappears from rclpy's node list)."""
    plant = launch.plant()
    launch.controller(LIMITED)
    states = peer.record(JointState, nodes.JOINT_STATES, 10)
    peer.spin_until(lambda: len(states) > 100, 10, "joint states")
    peer.spin_until(lambda: "plant_sim" in peer.node.get_node_names(), 5, "plant_sim in the graph")
    rc, took = plant.stop(sig, timeout=5.0)
    assert rc == 0 and took < 3.0, f"exit {rc} after {took:.2f} s:\n{plant.log_tail()}"
    assert_left_cleanly(plant)
    peer.spin_until(lambda: "plant_sim" not in peer.node.get_node_names(), 5, "plant_sim gone from the graph")
