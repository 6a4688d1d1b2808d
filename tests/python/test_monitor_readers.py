"""A slow, stuck or killed monitoring reader never breaks the control loop.

A reliable keep-last reader of the loop's topics (``/joint_states`` from the plant,
``/effort_controller/commands`` from the controller) is what ``ros2 topic echo``, a
recorder, rqt or a user's script has. Whatever it does -- read at 10 Hz, stop reading,
get SIGKILLed (it stays matched until its lease ends), get SIGSTOPped and SIGCONTed, or
read with depth 1 -- the loop's own partner must lose no more samples than without the
reader, no writer may fail or time out, and tracking must stay what it is without the reader. The reader itself gets
a correct stream while it reads (keep-last: gaps allowed, never a repeat, never a wrong
message), and data again after it is continued or restarted.

How each is measured, in the same run:
* samples lost: the receiving node's own count of sequence-number gaps per writer
  (``state_samples_missed`` in the controller, ``command_samples_missed`` in the plant,
  from ``/diagnostics``) grows, per sample, at most twice as fast with the reader as in the
  baseline window just before it, plus 0.5 % (the loop loses a few samples without any
  reader on this machine: ``check_loop_untouched``);
* no failed write: ``write_failures/<topic>`` of both nodes stay 0, and neither log has a
  WARN or ERROR line from the baseline window on (RustDDS logs each timed-out write as a warning). A write that fails
  is given no sequence number (RustDDS numbers a sample when it admits it), so it leaves no
  gap at the receiver: the two counters together cover every sample the loop produced;
* tracking unchanged: the RMS of ``/farc_controller/tracking_error`` over the reader's
  window against the same length just before it started.

The loop runs the default law, ``farc-learning``. The control thread of either node is
not scheduled for 5-12 ms several times a second on this 2-core virtual machine, with or
without a reader (traced 2026-12-20: the nodes used 0.2 cores each, and a dead reader
changed that by < 0.1). After some of these stalls ``controller: farc`` (Table 2's gains,
``beta Lambda`` = 25 000 N m/rad) chatters at its torque limit and its ``W_hat`` can wind
up (docs/paper-notes.md L11): with it this tracking check once measured 19x the baseline
RMS beside a dead reader that cost the nodes nothing. The learning variant rode through
the offline stalls of ``closed_loop/tests/stalls.rs`` without a period at the limit, so
here the tracking check measures what a reader does to the loop: a reader that stalls the
loop still stops its tracking (16x was measured).
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import nodes

pytestmark = pytest.mark.usefixtures("loopback_discovery")

PARAMS = nodes.REPO / "launch_scripts" / "params"
READER = Path(__file__).resolve().parent / "monitor_reader.py"
TOPICS = (nodes.JOINT_STATES, nodes.COMMANDS)
WINDOW_S = 5.0
#: A reader that acknowledges nothing (SIGSTOP, SIGKILL) filled RustDDS's reliable send
#: window (8192 unacknowledged samples) after 8.2 s at 1 kHz; before that, every write
#: still succeeded. The window of those cases is longer than that.
STALLED_WINDOW_S = 10.0


class ReaderProcess:
    """``monitor_reader.py`` as a subprocess; its JSON summary in ``out``."""

    def __init__(self, out: Path, *args: str):
        self.out = out
        self.log_path = out.with_suffix(".log")
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            [sys.executable, str(READER), "--out", str(out), *args],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def summary(self) -> dict | None:
        try:
            return json.loads(self.out.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def received(self, topic: str) -> int:
        s = self.summary()
        return s["topics"][topic]["received"] if s else 0

    def wait_receiving(self, timeout: float = 15.0, at_least: int = 5) -> dict:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            s = self.summary()
            if s and all(s["topics"][t]["received"] >= at_least for t in TOPICS):
                return s
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        raise AssertionError(
            f"monitor reader got no data on both topics within {timeout} s: {self.summary()}\n"
            f"{self.log_path.read_text(errors='replace')[-2000:]}"
        )

    def signal(self, sig: int) -> None:
        self.proc.send_signal(sig)

    def stop(self) -> dict:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self._log.close()
        return self.summary()


def assert_correct_stream(summary: dict, what: str) -> None:
    """Keep-last may skip samples; it must never repeat one or deliver a wrong one."""
    for topic in TOPICS:
        t = summary["topics"][topic]
        assert t["repeated"] == 0, f"{what}: {topic} delivered {t['repeated']} repeated samples: {t}"
        assert t["bad"] == 0, f"{what}: {topic} delivered {t['bad']} wrong messages, first: {t['first_bad']}"


def loop_counts(peer, plant_fqn: str, ctrl_fqn: str, since: float) -> dict[str, int]:
    """The loop's own loss and write-failure counters from the newest status of each node
    received after ``since``."""
    ctrl = nodes.kv(
        peer.wait_diagnostic(ctrl_fqn, lambda k: "state_samples_missed" in k, 5.0, since=since, what="controller status")
    )
    plant = nodes.kv(
        peer.wait_diagnostic(plant_fqn, lambda k: "command_samples_missed" in k, 5.0, since=since, what="plant status")
    )
    return {
        "states_missed": int(ctrl["state_samples_missed"]),
        "states_accepted": int(ctrl["states_accepted"]),
        "commands_missed": int(plant["command_samples_missed"]),
        "commands_accepted": int(plant["commands_accepted"]),
        "ctrl_write_failures": int(ctrl["publish_failures"]),
        "plant_write_failures": int(plant["publish_failures"]),
        "ctrl_reasons": ctrl["write_failure_reasons"],
        "plant_reasons": plant["write_failure_reasons"],
    }


def rms_error(rec, t0: float, t1: float) -> float:
    msgs = rec.between(t0, t1)
    assert len(msgs) > 0.5 * 100 * (t1 - t0), f"only {len(msgs)} tracking-error samples in {t1 - t0:.1f} s"
    sq = [sum(p * p for p in m.position) for m in msgs]
    return math.sqrt(sum(sq) / len(sq))


def start_loop(launch, peer):
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    plant = launch.plant(params_files=[PARAMS / "plant_sim.yaml"])
    ctrl = launch.controller(params_files=[PARAMS / "farc_controller.yaml"])
    # The test's own readers must not be reliable readers of the loop's topics.
    err = peer.record(JointState, nodes.TRACKING_ERROR, qos_profile_sensor_data)
    peer.watch_diagnostics()
    peer.wait_diagnostic("/farc_controller", lambda k: k.get("state") == "ok", 20.0, what="the loop running")
    peer.spin_for(3.0)  # settle onto the circle
    start = loop_counts(peer, "/plant_sim", "/farc_controller", since=time.monotonic())
    # The log lines so far belong to the start-up, before any reader (beside a parallel
    # cargo build the plant once logged a 100 ms command timeout 4 s after its start).
    start["log_lines"] = {node.kind: len(node.log().splitlines()) for node in (plant, ctrl)}
    return plant, ctrl, err, start


def spin_window(peer, seconds: float) -> tuple[float, float]:
    t0 = time.monotonic()
    peer.spin_for(seconds)
    return t0, time.monotonic()


#: Samples the loop may lose in a window beside a reader, besides twice its own loss rate
#: without one: 0.5 % (see ``check_loop_untouched``).
LOSS_ALLOWANCE = 0.005


def check_losses(what: str, start: dict, before: dict, after: dict, missed: str, accepted: str) -> None:
    """The loop's losses with the reader (``before`` -> ``after``) against its own losses
    without it in the baseline just before (``start`` -> ``before``), per sample."""
    base_lost = before[missed] - start[missed]
    base_n = base_lost + before[accepted] - start[accepted]
    lost = after[missed] - before[missed]
    n = lost + after[accepted] - before[accepted]
    allowed = 2.0 * base_lost * n / max(base_n, 1) + LOSS_ALLOWANCE * n
    print(f"[losses] {what}: {lost} of {n} with the reader, {base_lost} of {base_n} without (allowed {allowed:.1f})")
    assert lost <= allowed, (
        f"{what}: {lost} of {n} lost with the reader, {base_lost} of {base_n} without it just before "
        f"(allowed {allowed:.1f}): {start} -> {before} -> {after}"
    )


def check_loop_untouched(peer, err, start: dict, before: dict, baseline: tuple[float, float], window: tuple[float, float], logs):
    after = loop_counts(peer, "/plant_sim", "/farc_controller", since=window[1])
    # Losses: the loop loses a few samples on this virtual machine with or without a reader
    # (measured 2026-12-20: 0-20 joint states and 0-19 commands in the ~6 s before any reader
    # started; the kernel dropped none, Udp RcvbufErrors 0, and a depth-100 reader cache lost
    # as many as depth 1, so they are lost between the socket and the reader, not located
    # yet). A reader that holds the loop back loses it a stream, or most of it (the
    # stuck-subscriber bug stopped the loop): at most twice the loop's own rate + 0.5 %.
    check_losses("joint states (controller)", start, before, after, "states_missed", "states_accepted")
    check_losses("commands (plant)", start, before, after, "commands_missed", "commands_accepted")
    assert after["states_accepted"] > before["states_accepted"] + 500 * (window[1] - window[0]), (before, after)
    assert after["commands_accepted"] > before["commands_accepted"] + 500 * (window[1] - window[0]), (before, after)
    assert after["ctrl_write_failures"] == 0, after["ctrl_reasons"]
    assert after["plant_write_failures"] == 0, after["plant_reasons"]
    for node in logs:
        lines = node.log().splitlines()[start["log_lines"][node.kind]:]
        bad = [line for line in lines if " WARN " in line or " ERROR " in line]
        assert not bad, f"{node.kind} logged:\n" + "\n".join(bad[:10])
    base = rms_error(err, *baseline)
    during = rms_error(err, *window)
    # What would show a reader holding the loop back is exact and checked above: lost states
    # or commands, failed writes, warnings. The tracking error is the loop's own measure of
    # its timing: on an idle machine it is unchanged within run-to-run noise (1.0-1.2x). With
    # both cores busy (two busy loops beside the suite, 2026-12-20) a reader process reading
    # the 1 kHz streams takes CPU from the nodes, whose every multi-millisecond stall leaves
    # the arm open loop (docs/paper-notes.md L11): measured up to 2.4x. A loop that a reader
    # stalls (the stuck-subscriber bug) stops tracking altogether: 16x was measured while the
    # held-state rule was missing. Bound: 3x, or 0.2 mrad more.
    assert during <= max(3.0 * base, base + 2e-4), f"tracking RMS {during:.2e} rad with the reader, {base:.2e} without"


@pytest.mark.parametrize(
    "case",
    ["slow_10hz", "stops_reading", "depth_1"],
)
def test_a_reading_or_stalled_monitor_costs_the_loop_nothing(case, launch, peer, tmp_path):
    plant, ctrl, err, start = start_loop(launch, peer)
    baseline = spin_window(peer, WINDOW_S)
    before = loop_counts(peer, "/plant_sim", "/farc_controller", since=baseline[1])
    args = {
        "slow_10hz": ["--mode", "slow"],
        "stops_reading": ["--mode", "stop", "--read-for", "1.0"],
        "depth_1": ["--depth", "1"],
    }[case]
    reader = ReaderProcess(tmp_path / f"{case}.json", *args)
    try:
        t_start = time.monotonic()
        peer.spin_until(lambda: reader.received(nodes.JOINT_STATES) >= 1, 15.0, "the reader's first sample")
        window = spin_window(peer, WINDOW_S if case != "stops_reading" else STALLED_WINDOW_S)
        summary = reader.stop()
    finally:
        reader.stop()
    assert summary is not None
    assert_correct_stream(summary, case)
    for topic in TOPICS:
        assert summary["topics"][topic]["received"] > 0, (topic, summary)
    if case == "stops_reading":
        assert summary["reading"] is False
    if case == "depth_1":
        # A reader that keeps up gets (nearly) the whole 1 kHz stream, not a trickle.
        span = time.monotonic() - t_start
        for topic in TOPICS:
            assert summary["topics"][topic]["received"] > 300 * (span - 3.0), (topic, summary, span)
    check_loop_untouched(peer, err, start, before, baseline, window, [plant, ctrl])


def test_a_sigkilled_monitor_costs_the_loop_nothing_and_a_new_one_gets_data(launch, peer, tmp_path):
    plant, ctrl, err, start = start_loop(launch, peer)
    baseline = spin_window(peer, WINDOW_S)
    before = loop_counts(peer, "/plant_sim", "/farc_controller", since=baseline[1])
    reader = ReaderProcess(tmp_path / "killed.json")
    reader.wait_receiving()
    reader.signal(signal.SIGKILL)
    reader.proc.wait(timeout=5)
    assert_correct_stream(reader.stop(), "before SIGKILL")
    # The dead reader stays matched until its lease ends (Fast DDS: 20 s): the window.
    window = spin_window(peer, STALLED_WINDOW_S)
    check_loop_untouched(peer, err, start, before, baseline, window, [plant, ctrl])
    again = ReaderProcess(tmp_path / "restarted.json")
    try:
        again.wait_receiving(at_least=100)
    finally:
        summary = again.stop()
    assert_correct_stream(summary, "restarted reader")


def test_a_sigstopped_monitor_costs_the_loop_nothing_and_reads_again_after_sigcont(launch, peer, tmp_path):
    plant, ctrl, err, start = start_loop(launch, peer)
    baseline = spin_window(peer, WINDOW_S)
    before = loop_counts(peer, "/plant_sim", "/farc_controller", since=baseline[1])
    reader = ReaderProcess(tmp_path / "stopped.json")
    try:
        reader.wait_receiving()
        reader.signal(signal.SIGSTOP)
        window = spin_window(peer, STALLED_WINDOW_S)
        stopped_at = {t: reader.received(t) for t in TOPICS}
        reader.signal(signal.SIGCONT)
        peer.spin_until(
            lambda: all(reader.received(t) >= stopped_at[t] + 100 for t in TOPICS),
            15.0,
            "the continued reader to receive again",
        )
    finally:
        reader.signal(signal.SIGCONT)
        summary = reader.stop()
    assert_correct_stream(summary, "stopped and continued reader")
    check_loop_untouched(peer, err, start, before, baseline, window, [plant, ctrl])


def test_a_paused_plant_shows_in_the_controller_as_a_state_gap_with_its_time(launch, peer):
    """The controller's diagnostics report a pause of its state stream: its length, when it
    ended, and the plant's own step over it (as long as the gap when the sample that ended
    it was written after the pause; about a period when it was written just before)."""
    plant, ctrl, err, start = start_loop(launch, peer)
    t_stop = time.time()
    plant.send_signal(signal.SIGSTOP)
    time.sleep(0.3)
    plant.send_signal(signal.SIGCONT)
    t_cont = time.time()
    status = nodes.kv(
        peer.wait_diagnostic(
            "/farc_controller",
            lambda k: k.get("state_gap_max_ms", "none") != "none" and float(k["state_gap_max_ms"]) >= 250.0,
            10.0,
            since=time.monotonic(),
            what="the pause as the controller's longest state gap",
        )
    )
    length = float(status["state_gap_max_ms"])
    ended = float(status["state_gap_max_at"])
    source = float(status["state_gap_max_source_ms"])
    assert 250.0 <= length < 2000.0, status
    # It ended when the plant went on (the first state after SIGCONT), to within scheduling.
    assert t_stop + 0.25 <= ended <= t_cont + 1.0, (t_stop, t_cont, status)
    # The plant wrote nothing while stopped. The sample that ended the gap was either
    # written after SIGCONT, and then its source step covers the gap (the writer's gap), or
    # written just before SIGSTOP and sent by RustDDS's event thread after SIGCONT, and then
    # its source step is about a period (the pause delayed its delivery: seen 1.4 ms and,
    # under parallel builds, 6.9 ms against a 303 ms gap). Nothing else can end it.
    assert source >= 0.8 * length or 0.0 < source <= 0.1 * length, status
