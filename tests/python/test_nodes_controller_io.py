"""farc_controller alone, with rclpy in the role of the hardware driver (no plant_sim):
rclpy publishes ``/joint_states`` and reads ``/effort_controller/commands``,
``/farc_controller/reference`` and ``/diagnostics``.

What the tests prove:

* joint states are matched **by name** (shuffled order, an extra joint), and ``data[i]``
  of each command is the torque of the controller's ``joints[i]``;
* with ``controller:=pd`` and ``gravity_mode:=space`` the published torques are exactly
  ``kp (q_ref - q) + kd (qd_ref - qd)`` (kp = 250, kd = 25) with the published reference;
* malformed states (NaN, Inf, a missing joint, short arrays) are dropped and counted in
  ``/diagnostics``, never produce a non-finite torque, and the loop keeps publishing;
  states without velocities are accepted, the velocity estimated over the stamps;
* no state / stale state give zero torque and the ``state`` key says which;
* with ``use_sim_time:=true`` the controller follows an rclpy ``/clock``
  (``rosgraph_msgs/Clock``), not the wall clock.
"""

from __future__ import annotations

import bisect
import math
import time

import pytest
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

import nodes
from nodes import kv

pytestmark = pytest.mark.usefixtures("loopback_discovery")

FQN = "/farc_controller"
KP, KD = 250.0, 25.0


def joint_state(names, position, velocity=(), effort=(), stamp_ns: int | None = None) -> JointState:
    msg = JointState()
    ns = time.time_ns() if stamp_ns is None else stamp_ns
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def finite(cmds) -> bool:
    return all(math.isfinite(v) for m in cmds for v in m.data)


class Driver:
    """rclpy as the hardware driver: publishes a JointState made by ``make()`` at
    ``rate_hz`` and records the controller's commands."""

    def __init__(self, peer: nodes.Peer, make, rate_hz: float = 500.0, qos=qos_profile_sensor_data):
        self.peer = peer
        self.commands = peer.record(Float64MultiArray, nodes.COMMANDS, 100)
        self.pub = peer.publisher(JointState, nodes.JOINT_STATES, qos)
        self.make = make
        self.rate_hz = rate_hz
        self.periodic: nodes.PeriodicPublisher | None = None

    def start(self) -> None:
        self.periodic = self.peer.publish_periodically(self.pub, lambda: self.make(), self.rate_hz)

    def stop(self) -> float:
        """Stop publishing; the monotonic time of the last message published."""
        assert self.periodic is not None
        self.periodic.stop()
        assert self.periodic.last_time is not None, "nothing was published"
        return self.periodic.last_time

    def wait_commands(self, pred, timeout: float, what: str):
        return self.peer.spin_until(lambda: any(pred(m) for m in self.commands.msgs[-20:]), timeout, what)


# --- 2. Hardware-driver role: matching by name, data[i] for joints[i] ---------------------

HOLD = (0.2, -0.3)  # trajectory.hold_q: a constant reference, so zero error is exact
NAMES = ["joint2", "gripper", "joint1"]  # shuffled, with an extra joint


def _farc_torques(launch, peer, offset_joint: str) -> list[list[float]]:
    """Run the FARC controller (hold reference) against a constant state in which only
    ``offset_joint`` is 0.4 rad off its reference; the gripper sits at a large value that
    would show up if joints were matched by index. Returns ~0.5 s of commands."""
    q = {"joint1": HOLD[0], "joint2": HOLD[1], "gripper": 2.5}
    q[offset_joint] += 0.4
    drv = Driver(peer, lambda: joint_state(NAMES, [q[n] for n in NAMES], [0.0, 7.0, 0.0]))
    ctl = launch.controller({"trajectory.kind": "hold", "trajectory.hold_q": list(HOLD)} | nodes.STEADY)
    drv.start()
    k = 0 if offset_joint == "joint1" else 1
    drv.wait_commands(lambda m: abs(m.data[k]) > 1e-3, 15, f"a torque on {offset_joint}")
    t0 = time.monotonic()
    peer.spin_for(0.5)
    drv.stop()
    ctl.stop()
    peer.unrecord(drv.commands)
    peer.node.destroy_publisher(drv.pub)
    return [list(m.data) for m in drv.commands.since(t0)]


@pytest.mark.timeout(60)
def test_farc_torque_follows_the_offset_joint_by_name(launch, peer):
    """Two runs that differ only in which joint is off its (constant) reference: the
    torque of the offset joint is clearly nonzero and the other joint's torque stays
    exactly 0 (zero error, and the FARC terms of a joint with r_i = 0 stay zero).

    The JointState lists [joint2, gripper, joint1] with the gripper far off and a nonzero
    gripper velocity: matching by index, or putting data[i] in the message's order, would
    give a torque on the wrong joint."""
    a = _farc_torques(launch, peer, "joint1")
    b = _farc_torques(launch, peer, "joint2")
    for run, (hot, cold) in (("joint1 offset", (a, 0)), ("joint2 offset", (b, 1))):
        # > 10 % of the nominal 500 as rclpy receives them (this peer got 9-46 % of the
        # nominal beside a parallel cargo build, 2026-12-20; a stopped loop gives 0).
        assert len(hot) > 50, f"{run}: only {len(hot)} commands in 0.5 s"
        assert all(len(t) == 2 for t in hot)
        other = 1 - cold
        assert max(abs(t[other]) for t in hot) < 1e-9, f"{run}: torque on the joint without error {hot[-1]}"
        assert min(abs(t[cold]) for t in hot[-50:]) > 0.1, f"{run}: no torque on the offset joint {hot[-1]}"
        # q above its reference: the torque pushes the joint back (negative).
        assert hot[-1][cold] < 0, f"{run}: torque {hot[-1]} pushes away from the reference"
        print(f"\n[{run}] first {hot[0]}, last {hot[-1]}")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("joints", [["joint1", "joint2"], ["joint2", "joint1"]], ids=["joints12", "joints21"])
def test_pd_space_torque_is_kp_e_plus_kd_ed_by_name(launch, peer, joints):
    """PD without gravity: the commands equal, per joint, ``kp (q_ref - q) + kd (qd_ref -
    qd)`` (to 1e-9) with (q_ref, qd_ref) from a ``/farc_controller/reference`` message of
    the same period (published every period with ``monitor_every:=1``) and (q, qd) the
    constant state we send, looked up by joint name. (At least 90 % match exactly; the
    rest are commands whose reference rclpy lost, see the comment at the check.)

    With ``joints:=[joint2, joint1]`` data[0] must be joint2's torque: this proves that
    commands are in the order of the ``joints`` parameter, not of the JointState."""
    q = {"joint1": 0.35, "joint2": 1.1, "gripper": -3.0}
    qd = {"joint1": 0.2, "joint2": -0.4, "gripper": 9.0}
    drv = Driver(peer, lambda: joint_state(NAMES, [q[n] for n in NAMES], [qd[n] for n in NAMES]))
    refs = peer.record(JointState, nodes.REFERENCE, 1000)
    # rate_hz 250 (read-only, set at start-up): a quarter of the traffic for rclpy, so that
    # few references are lost on a loaded machine; the PD law does not depend on the rate.
    launch.controller(
        {"controller": "pd", "gravity_mode": "space", "monitor_every": 1, "joints": joints, "rate_hz": 250} | nodes.STEADY
    )
    drv.start()
    drv.wait_commands(lambda m: any(abs(v) > 1e-3 for v in m.data), 15, "nonzero PD torques")
    peer.spin_until(lambda: len(refs) > 10, 5, "references")
    t0 = time.monotonic()
    peer.spin_for(1.0)
    t1 = time.monotonic()
    cmds = [(t, list(m.data)) for t, m in zip(drv.commands.times, drv.commands.msgs) if t0 <= t < t1]
    predicted = []  # (receive time, torque predicted from this reference, in `joints` order)
    for t, r in zip(refs.times, refs.msgs):
        assert list(r.name) == joints, r.name
        pos = dict(zip(r.name, r.position))
        vel = dict(zip(r.name, r.velocity))
        predicted.append((t, [KP * (pos[j] - q[j]) + KD * (vel[j] - qd[j]) for j in joints]))
    assert len(cmds) > 100, len(cmds)
    unmatched = []
    for t, tau in cmds:
        near = [p for tp, p in predicted if abs(tp - t) < 0.2]
        best = min((max(abs(a - b) for a, b in zip(tau, p)) for p in near), default=math.inf)
        if best > 1e-9:
            unmatched.append((tau, best))
    # A command matches no reference only if that period's reference was lost on the way
    # (rclpy falling behind); its torque is then within a few periods' motion of a
    # neighbour's prediction (the reference moves < 0.5 N m per ms), never off by a term
    # of the law (gravity alone is tens of N m, a wrong gain or joint order more).
    assert len(unmatched) <= 0.1 * len(cmds), f"{len(unmatched)}/{len(cmds)} commands match no reference exactly: {unmatched[:3]}"
    assert all(best < 5.0 for _, best in unmatched), f"commands far from every prediction: {unmatched[:3]}"
    drv.stop()


@pytest.mark.timeout(60)
@pytest.mark.parametrize("g", [9.81, 1.62], ids=["earth", "moon"])
def test_pd_gravity_term_is_that_of_the_configured_gravity(launch, peer, g):
    """PD on the ground, holding its (constant) reference exactly: the torque is the gravity
    term alone, ``G(q)`` of Table 1's arm with the gravity the ``pd.gravity`` parameter
    gives (the plant's gravity is not the controller's to read): Earth by default, the
    Moon's 1.62 m/s^2 when told. ``G_2 = g m_2 a_2 cos(q1 + q2)``, ``G_1 = g (m_1 a_1 cos q1
    + m_2 (l_1 cos q1 + a_2 cos(q1 + q2)))`` with m = (4, 3) kg, a = 0.5 m, l_1 = 1 m."""
    q = (0.3, 0.4)
    drv = Driver(peer, lambda: joint_state(["joint1", "joint2"], q, [0.0, 0.0]))
    params = {"controller": "pd", "gravity_mode": "ground", "trajectory.kind": "hold", "trajectory.hold_q": list(q)}
    if g != 9.81:
        params["pd.gravity"] = [0.0, -g]
    launch.controller(params | nodes.STEADY)
    drv.start()
    drv.wait_commands(lambda m: abs(m.data[1]) > 1e-3, 15, "a gravity torque")
    peer.spin_for(0.3)
    drv.stop()
    g2 = g * 3.0 * 0.5 * math.cos(q[0] + q[1])
    g1 = g * (4.0 * 0.5 * math.cos(q[0]) + 3.0 * (math.cos(q[0]) + 0.5 * math.cos(q[0] + q[1])))
    last = list(drv.commands.msgs[-1].data)
    assert last == pytest.approx([g1, g2], abs=1e-9), (last, [g1, g2])
    print(f"\n[pd gravity {g}] tau = {last}")


# --- 4. Bad input to the controller -------------------------------------------------------

GOOD_Q = [0.5, 0.9]


def _counters(st) -> dict[str, int]:
    d = kv(st)
    return {k: int(d[k]) for k in ("dropped_non_finite", "dropped_missing_joint", "dropped_bad_length", "states_accepted", "periods")}


@pytest.mark.timeout(90)
def test_bad_joint_states_are_dropped_counted_and_never_reach_the_torque(launch, peer):
    """Each kind of malformed JointState, sent alone for 0.4 s: NaN position, +Inf
    velocity, a missing joint, a position array shorter than the names. During each
    phase the controller keeps publishing at its rate, only zero torques (no valid state
    within state_timeout), and its diagnostics counter of exactly that kind grows by
    about the number sent while the others stay put. Then valid states interleaved with
    NaN ones: torques become nonzero and stay finite (a NaN never reaches the law's
    state). No command in the whole test has a non-finite value."""
    mode = {"kind": "none"}
    names = ["joint1", "joint2"]
    # Bad states built, by kind: counted where the kind is read, so a state built just
    # before a phase ends and published just after is counted in its phase (the
    # publisher's own count lags its build by the publish: 80 dropped for 79 "sent" was
    # seen in CI, 2026-12-20).
    built: dict[str, int] = {}

    def make():
        k = mode["kind"]
        if k != "none":
            built[k] = built.get(k, 0) + 1
        if k == "nan_position":
            return joint_state(names, [math.nan, 0.1], [0.0, 0.0])
        if k == "inf_velocity":
            return joint_state(names, GOOD_Q, [0.0, math.inf])
        if k == "missing_joint":
            return joint_state(["joint1", "gripper"], GOOD_Q, [0.0, 0.0])
        if k == "short_position":
            return joint_state(names, [0.5], [0.0, 0.0])
        if k == "mixed":
            mode["i"] = mode.get("i", 0) + 1
            if mode["i"] % 2:
                return joint_state(names, [math.nan, math.nan], [math.nan, 0.0])
            return joint_state(names, GOOD_Q, [0.0, 0.0])
        return None

    drv = Driver(peer, make, rate_hz=500.0, qos=10)
    peer.watch_diagnostics()
    launch.controller({"diagnostics_period": 0.1} | nodes.STEADY)
    drv.start()
    peer.wait_for_subscriber(drv.pub)
    peer.spin_for(0.7)  # rclpy -> Rust discovery of the data path (~0.5 s)
    kinds = {
        "nan_position": "dropped_non_finite",
        "inf_velocity": "dropped_non_finite",
        "missing_joint": "dropped_missing_joint",
        "short_position": "dropped_bad_length",
    }
    for kind, counter in kinds.items():
        before = _counters(peer.diagnostics(FQN)[-1][1]) if peer.diagnostics(FQN) else None
        if before is None:
            before = _counters(peer.wait_diagnostic(FQN, lambda d: True, 5))
        sent0 = built.get(kind, 0)
        mode["kind"] = kind
        t0 = time.monotonic()
        peer.spin_for(0.4)
        mode["kind"] = "none"
        t1 = time.monotonic()
        peer.spin_for(0.05)  # a state built before the switch is published by now
        sent = built.get(kind, 0) - sent0
        after = _counters(peer.wait_diagnostic(FQN, lambda d: True, 5, since=t1 + 0.15))
        window = drv.commands.between(t0 + 0.05, t1)
        # The loop kept its rate: the controller's own count of periods (this peer, which
        # also drives the 500 Hz states, receives fewer commands when the host is busy:
        # 47 of 350 beside a parallel cargo build, 2026-12-20, while the loop ran on).
        periods = after["periods"] - before["periods"]
        assert periods > 0.5 * 1000 * (t1 - t0), f"{kind}: the loop stalled ({periods} periods in {t1 - t0:.2f} s at 1 kHz)"
        # At least one to check (this peer received 1 in 0.35 s beside a cargo build).
        assert len(window) >= 1, f"{kind}: {len(window)} commands received in 0.35 s (nominal 350)"
        assert all(v == 0.0 for m in window for v in m.data), f"{kind}: nonzero torque from a dropped state"
        grown = after[counter] - before[counter]
        print(f"[{kind}] sent {sent}, {counter} +{grown}")
        # The controller's reader is best effort with depth 1 (only the newest state
        # matters): on a loaded machine it may miss some, never count more than were sent.
        assert 0.25 * sent <= grown <= sent, f"{kind}: {counter} grew by {grown} for {sent} sent"
        for other in set(kinds.values()) - {counter}:
            assert after[other] == before[other], f"{kind}: {other} changed {before} -> {after}"
        assert after["states_accepted"] == before["states_accepted"] == 0, f"{kind}: {after}"
    before = _counters(peer.diagnostics(FQN)[-1][1])
    mixed0 = built.get("mixed", 0)
    mode["kind"] = "mixed"
    drv.wait_commands(lambda m: any(abs(v) > 1e-3 for v in m.data), 5, "torques from the valid states")
    t0 = time.monotonic()
    peer.spin_for(0.5)
    # At least 0.5 s and 60 NaN states built: under parallel builds this 500 Hz driver
    # built only 98 states in 0.5 s (2026-12-22), too few for the checks below.
    peer.spin_until(lambda: (built.get("mixed", 0) - mixed0) // 2 > 60, 10.0, "60 NaN states built")
    t1 = drv.stop()
    after = _counters(peer.wait_diagnostic(FQN, lambda d: True, 5, since=time.monotonic() + 0.15))
    mixed = drv.commands.between(t0, t1)
    assert len(mixed) > 50 and finite(mixed)  # > 10 % of the nominal 500 as rclpy receives them
    assert sum(1 for m in mixed if any(v != 0.0 for v in m.data)) > 0.9 * len(mixed), "valid states interleaved with NaN ones must keep the torque on"
    # Every other state built in this phase is NaN: the controller dropped at least a
    # quarter of those (a busy host starves this 500 Hz driver and the depth-1 reader) and
    # never more than were sent.
    nan_sent = (built.get("mixed", 0) - mixed0) // 2
    nan_dropped = after["dropped_non_finite"] - before["dropped_non_finite"]
    assert nan_sent > 50 and 0.25 * nan_sent <= nan_dropped <= nan_sent + 1, (nan_sent, nan_dropped)
    assert after["states_accepted"] > 50
    assert finite(drv.commands.msgs), "a non-finite torque was published"


@pytest.mark.timeout(60)
def test_states_without_velocity_are_accepted_and_estimated(launch, peer):
    """JointStates with an empty velocity array and increasing stamps are accepted and
    the velocity is estimated from positions over the *stamps*: with the PD law (no
    gravity) and a constant reference q_ref = 0, positions ramping at v = (0.5, -0.25)
    rad/s of stamp time (2 ms of stamp per message) give torques equal to
    ``-kp q_k - kd v`` for one of the states q_k we sent (to 1e-6; an unestimated
    velocity would be off by kd |v| >= 6 N m). ``states_accepted`` grows and nothing but the
    first sample (no earlier one to difference) is dropped."""
    start = time.time_ns()
    v = (0.5, -0.25)
    dt_stamp = 0.002
    sent: list[tuple[float, float]] = []

    def make():
        k = len(sent)
        q = (GOOD_Q[0] + v[0] * k * dt_stamp, GOOD_Q[1] + v[1] * k * dt_stamp)
        sent.append(q)
        return joint_state(["joint1", "joint2"], q, (), stamp_ns=start + k * 2_000_000)

    drv = Driver(peer, make, rate_hz=500.0)
    peer.watch_diagnostics()
    launch.controller(
        {"controller": "pd", "gravity_mode": "space", "trajectory.kind": "hold", "trajectory.hold_q": [0.0, 0.0],
         "diagnostics_period": 0.1} | nodes.STEADY
    )  # fmt: skip
    drv.start()
    drv.wait_commands(lambda m: any(abs(x) > 1e-3 for x in m.data), 15, "nonzero torques from position-only states")
    t0 = time.monotonic()
    peer.spin_for(0.5)
    st = peer.wait_diagnostic(FQN, lambda d: int(d["states_accepted"]) > 50, 5, what="accepted position-only states")
    drv.stop()
    d = kv(st)
    assert int(d["dropped_no_velocity"]) <= 1, d
    assert int(d["dropped_non_finite"]) == int(d["dropped_bad_length"]) == int(d["dropped_missing_joint"]) == 0, d
    assert d["state"] == "ok", d
    assert finite(drv.commands.msgs)
    predicted = [(-KP * q1 - KD * v[0], -KP * q2 - KD * v[1]) for q1, q2 in list(sent)]
    keys = [-p[0] for p in predicted]  # increasing in k (q1 ramps up)
    cmds = [list(m.data) for m in drv.commands.since(t0)]
    assert len(cmds) > 100, len(cmds)
    worst = 0.0
    for tau in cmds:
        i = bisect.bisect_left(keys, -tau[0])
        best = min(
            (max(abs(tau[0] - predicted[j][0]), abs(tau[1] - predicted[j][1])) for j in (i - 1, i, i + 1) if 0 <= j < len(predicted)),
            default=math.inf,
        )
        worst = max(worst, best)
    assert worst < 1e-6, f"a torque is {worst:.3g} N m from every -kp q_k - kd v (velocity not estimated from stamps?)"


# --- 6. No state / stale state --------------------------------------------------------------


@pytest.mark.timeout(60)
def test_no_state_then_fresh_then_stale(launch, peer):
    """Controller alone: zero torques and ``state`` = ``no state yet``; valid states ->
    nonzero torques and ``state`` = ``ok``; states stop -> zero torques again after about
    ``state_timeout`` (0.2 s here: not at once, not much later) and ``state`` =
    ``stale state``. The loop publishes at its rate throughout."""
    timeout_s = 0.2
    drv = Driver(peer, lambda: joint_state(["joint1", "joint2"], GOOD_Q, [0.0, 0.0]), qos=10)
    peer.watch_diagnostics()
    launch.controller({"diagnostics_period": 0.1, "state_timeout": timeout_s})
    peer.spin_until(lambda: len(drv.commands) > 200, 10, "commands without any state")
    first = drv.commands.msgs[-200:]
    assert all(v == 0.0 for m in first for v in m.data), "nonzero torque without a state"
    peer.wait_diagnostic(FQN, lambda d: d["state"] == "no state yet", 5)
    drv.start()
    drv.wait_commands(lambda m: all(abs(v) > 1e-3 for v in m.data), 10, "nonzero torques from fresh states")
    t_on = time.monotonic()
    peer.wait_diagnostic(FQN, lambda d: d["state"] == "ok", 5, since=t_on)
    t_stop = drv.stop()
    peer.spin_until(
        lambda: drv.commands.times[-1] > t_stop and all(v == 0.0 for v in drv.commands.msgs[-1].data), 5, "zero torques after the states stopped"
    )
    peer.wait_diagnostic(FQN, lambda d: d["state"] == "stale state", 5, since=t_stop + timeout_s)
    # When did the torque drop to zero?
    t_zero = next(t for t, m in zip(drv.commands.times, drv.commands.msgs) if t > t_stop and all(v == 0.0 for v in m.data))
    assert 0.5 * timeout_s < t_zero - t_stop < timeout_s + 0.5, f"zero torque {t_zero - t_stop:.3f} s after the last state"
    print(f"\n[stale] zero torque {t_zero - t_stop:.3f} s after the last state (state_timeout {timeout_s} s)")
    n = drv.commands.count_since(t_zero)
    d0 = kv(peer.wait_diagnostic(FQN, lambda d: True, 5, since=time.monotonic()))
    peer.spin_for(0.3)
    d1 = kv(peer.wait_diagnostic(FQN, lambda d: d["state"] == "stale state", 5, since=time.monotonic()))
    after = drv.commands.since(t_zero)
    # The loop's rate by its own period count; this peer receives fewer commands when the
    # host is busy (27 in 0.3 s beside a parallel cargo build, 2026-12-20).
    periods = int(d1["periods"]) - int(d0["periods"])
    assert periods > 150, f"the loop stopped publishing with stale state ({periods} periods in >= 0.3 s)"
    assert len(after) - n >= 10, "no command received with stale state"
    assert all(v == 0.0 for m in after for v in m.data)
    assert finite(drv.commands.msgs)


# --- 9. Sim time from an rclpy /clock --------------------------------------------------------


@pytest.mark.timeout(60)
def test_sim_time_follows_rclpy_clock(launch, peer):
    """``use_sim_time:=true`` and an rclpy ``rosgraph_msgs/Clock`` publisher advancing
    1 ms (one control period) per message from t = 1000 s, 200 messages a second (sim
    time at 0.2x real time), no joint states: the controller publishes zero commands,
    one per clock period, and ``/farc_controller/reference`` whose stamps are clock values
    we published (within one period), advancing by ``monitor_every`` (10) periods per
    reference, nowhere near wall time."""
    base_ns = 1000 * 1_000_000_000
    sent: list[int] = []

    def make():
        ns = base_ns + len(sent) * 1_000_000
        sent.append(ns)
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(ns, 1_000_000_000)
        return msg

    cmds = peer.record(Float64MultiArray, nodes.COMMANDS, 100)
    refs = peer.record(JointState, nodes.REFERENCE, 100)
    clock_pub = peer.publisher(Clock, nodes.CLOCK, 10)
    ctl = launch.controller({"use_sim_time": True})
    peer.publish_periodically(clock_pub, make, 200.0)
    peer.spin_until(lambda: len(refs) >= 10, 15, "references on sim time")
    t0 = time.monotonic()
    peer.spin_for(1.0)
    t1 = time.monotonic()
    window = refs.between(t0, t1)
    assert len(window) >= 10, len(window)
    stamps = [stamp_ns(m) for m in window]
    wall = time.time_ns()
    sent_set = sorted(sent)
    for s in stamps:
        assert abs(s - wall) > 10**15, f"reference stamp {s} is wall time"
        assert sent_set[0] <= s <= sent_set[-1] + 1_000_000, f"stamp {s} outside the published clock range"
        nearest = min(abs(s - c) for c in sent_set)
        assert nearest <= 1_000_000, f"stamp {s} is {nearest} ns from any published clock value"
    steps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert all(s >= 10_000_000 and s % 1_000_000 == 0 for s in steps), f"stamps do not advance by whole periods, >= 10: {steps}"
    # 10 periods each, unless the loop woke too late for a clock tick (loaded machine):
    # then it skips that deadline and the next reference comes a period later.
    median = sorted(steps)[len(steps) // 2]
    assert median <= 12_000_000, f"median step {median} ns, expected 10 periods of 1 ms"
    c = cmds.between(t0, t1)
    periods = (max(stamps) - min(stamps)) / 1_000_000  # clock periods the references span
    assert 0.5 * periods < len(c) < 1.5 * periods + 20, f"{len(c)} commands for ~{periods:.0f} clock periods"
    assert all(v == 0.0 for m in c for v in m.data), "nonzero torque without any joint state"
    assert ctl.running()
