"""launch_scripts/record.py: the nodes' topics into rosbag2 bags that rosbags' own reader opens.

1. A live closed loop (plant_sim + farc_controller) with a ground -> space switch, recorded by
   two recorders at once (MCAP stopped by SIGINT, sqlite3 stopped by SIGTERM) while an rclpy
   subscriber watches the same topics. Each bag opens with ``rosbags.highlevel.AnyReader``:
   every topic with its type, message definition and the RIHS01 hash ROS 2 Kilted computes
   (rclpy's own hashes), the publishers' offered QoS; counts at the nodes' rates; log times =
   receive times (system clock); decoded messages equal what rclpy received (by header stamp);
   the plant's applied effort is the controller's command; the end effector is FK(q); the
   ``gravity_mode`` parameter event is in the bag, odometry only after it.
2. Publishers that appear after the recorder started are recorded (a best-effort ``/clock``,
   a topic typed from the graph), ``--duration`` stops the recorder by itself.
3. Damaged bags (a truncated .mcap, an overwritten or truncated .db3) make ``AnyReader`` raise
   ``AnyReaderError`` with a message that says what is wrong; a bag whose recorder was killed
   with SIGKILL (no metadata.yaml) raises FileNotFoundError naming the missing metadata file.
4. ``demo_driver.py --record DIR`` (the demo's one flag) records its run, switch included, and
   refuses an existing DIR.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import MessageDefinitionFormat, QosDurability, QosReliability
from rosbags.typesys import Stores, get_typestore

import nodes

pytestmark = pytest.mark.usefixtures("loopback_discovery")

RECORD = nodes.REPO / "launch_scripts" / "record.py"
sys.path.insert(0, str(RECORD.parent))
import record  # noqa: E402  (the table of topics and types)

KILTED = get_typestore(Stores.ROS2_KILTED)
PARAMETER_EVENTS = "/parameter_events"
#: What the nodes publish in real time (no /clock: only a lockstep plant publishes it).
LIVE_TOPICS = [t for t in record.TOPICS if t != nodes.CLOCK]
RELIABLE_1000 = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class RecorderProcess:
    """launch_scripts/record.py as a subprocess; its stdout collected line by line."""

    def __init__(self, out: Path, storage: str, *extra: str):
        self.out = out
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            [sys.executable, str(RECORD), "-o", str(out), "--storage", storage, *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def text(self) -> str:
        return "\n".join(self.lines)

    def subscribed(self) -> set[str]:
        return {ln.split()[2] for ln in self.lines if ln.startswith("record: + ")}

    def stop(self, sig=signal.SIGINT, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return self.wait(timeout)

    def wait(self, timeout: float) -> int:
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
            raise AssertionError(f"recorder still running after {timeout} s:\n{self.text()}")
        self._reader.join(5)
        return rc

    def summary_counts(self) -> dict[str, int]:
        """topic -> messages, from the summary table printed at the end."""
        out = {}
        for ln in self.lines:
            parts = ln.split()
            if len(parts) >= 6 and parts[0].startswith("/") and parts[2].isdigit():
                out[parts[0]] = int(parts[2])
        return out

    def summary_missed(self) -> dict[str, int]:
        """topic -> samples missed (publisher sequence gaps), from the summary table."""
        out = {}
        for ln in self.lines:
            parts = ln.split()
            if len(parts) >= 6 and parts[0].startswith("/") and parts[2].isdigit():
                out[parts[0]] = int(parts[4])
        return out

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)


@pytest.fixture
def recorders():
    started: list[RecorderProcess] = []

    def start(out: Path, storage: str, *extra: str) -> RecorderProcess:
        r = RecorderProcess(out, storage, *extra)
        started.append(r)
        return r

    yield start
    for r in started:
        r.kill()
        print(f"--- recorder {r.out}:\n" + "\n".join(r.lines[-15:]))


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def read_bag(path: Path):
    """{topic: [(log time ns, decoded message)]}, {topic: connection}, metadata counts."""
    with AnyReader([path]) as reader:
        conns = {}
        for c in reader.connections:
            assert c.topic not in conns, f"two connections for {c.topic}"
            conns[c.topic] = c
        msgs: dict[str, list] = {t: [] for t in conns}
        for c, t, raw in reader.messages():
            msgs[c.topic].append((t, reader.deserialize(raw, c.msgtype)))
        counts = {c.topic: c.msgcount for c in reader.connections}
    return msgs, conns, counts


def rclpy_type_hashes(peer) -> dict[str, str]:
    """The RIHS01 hash rclpy (ROS 2 Kilted) gives each recorded type, read back from the graph."""
    pubs = {}
    for i, type_name in enumerate(sorted(set(record.TOPICS.values()))):
        pubs[type_name] = peer.node.create_publisher(record.message_class(type_name), f"/farc_hash_probe_{i}", 1)
    out = {}
    for type_name, pub in pubs.items():
        (info,) = peer.node.get_publishers_info_by_topic(pub.topic_name)
        out[type_name] = str(info.topic_type_hash)
        peer.node.destroy_publisher(pub)
    return out


def check_bag(bag: Path, peer_seen: dict, hashes: dict, window_ns: tuple[int, int], storage: str, summary: dict, missed: dict):
    """Every check of one bag of the live run. ``missed`` = the recorder's per-topic count of
    publisher sequence gaps: whatever rclpy received and the bag lacks must be among them
    (nothing lost silently); on a loaded machine a reliable writer's keep-last-10 history can
    drop samples before a slow Python reader got them."""
    msgs, conns, counts = read_bag(bag)
    custom = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
    assert custom.get("farc.missed") == ",".join(f"{t}={missed[t]}" for t in missed), custom
    suffix = {"mcap": ".mcap", "sqlite3": ".db3"}[storage]
    assert (bag / f"{bag.name}{suffix}").exists(), sorted(os.listdir(bag))
    meta = (bag / "metadata.yaml").read_text()
    assert "version: 9" in meta and f"storage_identifier: {storage}" in meta, meta[:400]

    # Topics, types, definitions, hashes, offered QoS.
    assert sorted(conns) == sorted(LIVE_TOPICS), f"{storage}: topics {sorted(conns)}"
    for topic, c in conns.items():
        assert c.msgtype == record.TOPICS[topic], (topic, c.msgtype)
        assert c.msgdef.format == MessageDefinitionFormat.MSG and c.msgdef.data.strip(), topic
        assert c.digest == KILTED.hash_rihs01(c.msgtype) == hashes[c.msgtype], (topic, c.digest, hashes[c.msgtype])
        assert c.ext.serialization_format == "cdr"
        offered = c.ext.offered_qos_profiles
        assert offered, f"{topic}: no offered QoS recorded"
        if topic != PARAMETER_EVENTS:  # our writers (msgs/src/topics.rs): reliable, volatile
            assert all(q.reliability == QosReliability.RELIABLE for q in offered), (topic, offered)
            assert all(q.durability == QosDurability.VOLATILE for q in offered), (topic, offered)

    # Counts: metadata = messages read = the recorder's summary; receive times in the window.
    for topic in conns:
        assert counts[topic] == len(msgs[topic]) == summary[topic], (topic, counts[topic], len(msgs[topic]), summary.get(topic))
        times = [t for t, _ in msgs[topic]]
        assert all(window_ns[0] <= t <= window_ns[1] for t in times), f"{topic}: log time outside the wall-clock window"
    js = msgs[nodes.JOINT_STATES]
    span = (js[-1][0] - js[0][0]) / 1e9
    # The plant's rate over the bag's span: the samples the bag holds plus those the
    # recorder counted missed in its writer's numbering between them. The plant publishes at
    # 1 kHz and a loaded machine makes it skip periods; the recorder, a Python process, may
    # lag and miss many more (under parallel builds it kept 1156 and counted 1723 missed:
    # 332/s kept of the plant's 827/s, 2026-12-22), which is checked as counted, not as a
    # rate: every missed sample is in the bag's metadata (above) and what an rclpy peer saw
    # is compared sample by sample below.
    rate = (len(js) + missed[nodes.JOINT_STATES] - 1) / span
    assert 500 < rate < 1100, (
        f"{storage}: the plant's joint states at {rate:.0f} Hz (nominal 1000 Hz; "
        f"{len(js)} in the bag, {missed[nodes.JOINT_STATES]} missed, over {span:.2f} s)"
    )
    # Both at 1 kHz, each on its own clock: an overloaded machine makes either skip periods
    # (seen: 2425 commands for 3856 states with 4 busy loops on 2 cores). Compared as
    # published (the bag's samples plus the recorder's counted misses, as above); what the
    # recorder received is checked exactly below (rclpy's samples, missed counts).
    n_js = len(js) + missed[nodes.JOINT_STATES]
    n_cmd = len(msgs[nodes.COMMANDS]) + missed[nodes.COMMANDS]
    assert 0.5 * n_js < n_cmd < 2.0 * n_js, (n_cmd, n_js, missed)
    # Every 10 periods: the reference and error of the controller's, the end effector of the
    # plant's. Counted as their publishers sent them while the recorder received both topics:
    # in the window between the later of the two first receptions and the earlier of the two
    # last ones, what the bag holds plus the recorder's sequence gaps. A lagging recorder
    # drops the 1 kHz topics' samples from their keep-last-10 writers, the 100 Hz ones
    # rarely, and it is stopped mid-lag. Recorded counts alone failed in a CI run with
    # nothing else on the machine (mcap: 89 of 3652 commands missed, none of 435
    # references), and counts over the whole recording plus the gaps failed in a local run
    # (403 references, 3169 commands): the gaps do not count the commands the recorder had
    # not yet received when it stopped. The gaps (`missed`) are the whole recording's, so
    # they can slightly overcount the window.
    for topic, base in ((nodes.REFERENCE, nodes.COMMANDS), (nodes.TRACKING_ERROR, nodes.COMMANDS), (nodes.END_EFFECTOR, nodes.JOINT_STATES)):
        lo = max(msgs[topic][0][0], msgs[base][0][0])
        hi = min(msgs[topic][-1][0], msgs[base][-1][0])
        n_topic = sum(lo <= t <= hi for t, _ in msgs[topic]) + missed.get(topic, 0)
        n_base = sum(lo <= t <= hi for t, _ in msgs[base]) + missed.get(base, 0)
        # 0.05-0.2: a decimation fault is 10x off (every period, every 100). The window is
        # in receive times, and a recorder lagging behind the 1 kHz topic shifts the two
        # topics' windows apart: beside a parallel cargo build (2026-12-20) 309 references
        # for 4010 + 52 missed commands, 0.076.
        assert 0.05 * n_base < n_topic < 0.2 * n_base, (topic, n_topic, base, n_base, missed, (hi - lo) / 1e9)
    # One publisher, one decimation: each reference has a tracking error with its stamp.
    # Compared over the stamps both readers were recording (the recorder's readers start and
    # stop tens of ms apart: comparing whole counts failed 2 of 13 runs, 2026-12-18).
    ref_st = {stamp_ns(m) for _, m in msgs[nodes.REFERENCE]}
    te_st = {stamp_ns(m) for _, m in msgs[nodes.TRACKING_ERROR]}
    lo, hi = max(min(ref_st), min(te_st)), min(max(ref_st), max(te_st))
    unpaired = {t for t in ref_st ^ te_st if lo <= t <= hi}
    lost = missed.get(nodes.REFERENCE, 0) + missed.get(nodes.TRACKING_ERROR, 0)
    assert len(unpaired) <= lost, ("one publisher, one decimation", storage, len(ref_st), len(te_st), len(unpaired), missed)
    assert hi - lo > 0.5 * (max(ref_st) - min(ref_st)), (storage, lo, hi)
    # 1 Hz from each node, over the diagnostics' own span: the recorder's readers match
    # their writers at different times (beside parallel builds its joint-state reader
    # matched 5 s after its diagnostics reader, 2026-12-22), so the joint states' span is not
    # the diagnostics'.
    diag_t = [t for t, _ in msgs[nodes.DIAGNOSTICS]]
    n_diag, diag_span = len(diag_t), (diag_t[-1] - diag_t[0]) / 1e9
    assert 2 * diag_span - 3 <= n_diag <= 2 * diag_span + 3, (n_diag, diag_span, span)

    # Decoded values = what rclpy received.
    def by_stamp(items):
        return {stamp_ns(m): m for m in items}

    for topic in (nodes.JOINT_STATES, nodes.REFERENCE, nodes.TRACKING_ERROR):
        bag_msgs = by_stamp(m for _, m in msgs[topic])
        lo, hi = min(bag_msgs), max(bag_msgs)
        seen = {s: m for s, m in by_stamp(peer_seen[topic]).items() if lo <= s <= hi}
        common = seen.keys() & bag_msgs.keys()
        assert len(seen) - len(common) <= missed[topic], f"{storage} {topic}: {len(seen) - len(common)} rclpy samples not in the bag, {missed[topic]} missed"
        # Enough in common for the value comparison below to mean something: every sample
        # not in the bag is counted missed (checked just above), and a recorder under load
        # misses many (beside a parallel cargo build, 2026-12-20: 72 of 149 kept).
        assert len(common) >= max(20, 0.25 * len(seen)), f"{storage} {topic}: {len(common)} of {len(seen)} rclpy samples in the bag"
        for s in common:
            a, b = bag_msgs[s], seen[s]
            assert list(a.name) == list(b.name) and a.header.frame_id == b.header.frame_id, (topic, s)
            for f in ("position", "velocity", "effort"):
                assert list(getattr(a, f)) == list(getattr(b, f)), (topic, s, f)
    commands = [tuple(m.data) for _, m in msgs[nodes.COMMANDS]]
    assert all(len(c) == 2 and all(math.isfinite(v) for v in c) for c in commands)
    cmd_set = set(commands)
    # Commands have no stamp: compare by order. rclpy's reliable subscription received them in
    # the publisher's order. Anchor the two sequences on the first and last commands that occur
    # once in each (a saturated torque repeats); every command rclpy received between the
    # anchors must be among the bag's between them (less the recorder's gaps). Not by reception
    # time: two readers of one sample can receive it tens of ms apart on a loaded machine (CI:
    # 6 of 3166 commands the peer received 20 ms before the recorder's last were after it, with
    # no gap in the recorder's sequence numbers).
    seen_all = [tuple(m.data) for m in peer_seen[nodes.COMMANDS]]
    n_bag, n_seen = Counter(commands), Counter(seen_all)
    anchors = [c for c in commands if n_bag[c] == 1 and n_seen[c] == 1]
    assert anchors, (storage, "no command occurs once in both the bag and rclpy's samples")
    b_lo, b_hi = commands.index(anchors[0]), commands.index(anchors[-1])
    s_lo, s_hi = seen_all.index(anchors[0]), seen_all.index(anchors[-1])
    # Torques saturate (LIMITED: +-200 N m) while the loop settles, longer on a loaded machine
    # (seen: the first 1299 of 3140 with two busy loops on 2 cores): only what lies between
    # the anchors is compared, so ask for a quarter of the recording there.
    assert b_hi - b_lo >= 0.25 * len(commands), (storage, f"anchors span {b_hi - b_lo} of {len(commands)} commands")
    between = set(commands[b_lo : b_hi + 1])
    not_in_bag = sum(1 for c in seen_all[s_lo : s_hi + 1] if c not in between)
    assert not_in_bag <= missed[nodes.COMMANDS], (storage, not_in_bag, s_hi - s_lo + 1, missed)
    # The plant's applied effort is the controller's torque (a recorded command). Up to 100 ms
    # before the last command the recorder received: the recorder's command reader can lag its
    # state reader by tens of ms, so the last states can carry torques whose commands were
    # still on their way when it stopped (two local runs: 3 and 6 such efforts, with no gap
    # in the recorder's command sequence numbers).
    cmd_end = msgs[nodes.COMMANDS][-1][0] - 100_000_000
    efforts = [tuple(m.effort) for t, m in js[len(js) // 10 :] if t <= cmd_end]
    applied = sum(1 for e in efforts if e in cmd_set)
    unknown = {e for e in efforts if e not in cmd_set}
    # An effort whose command is not in the bag is one the recorder missed (counted, exact).
    # How many have theirs in the bag follows from how much of the command stream the
    # recorder kept: at least half of that share (beside parallel builds it kept 40 % of
    # the commands and 110 of 287 efforts had theirs, 2026-12-22).
    kept_cmd = len(msgs[nodes.COMMANDS]) / (len(msgs[nodes.COMMANDS]) + missed[nodes.COMMANDS])
    assert len(unknown) <= missed[nodes.COMMANDS] + 1, (storage, len(unknown), missed)
    assert applied >= 0.5 * kept_cmd * len(efforts), (storage, applied, len(efforts), kept_cmd, missed)
    # The end effector is FK(q) (Table 1 links: 1 m each), in frame arm_base.
    js_by_stamp = by_stamp(m for _, m in js)
    n_fk = 0
    no_js = 0
    for _, p in msgs[nodes.END_EFFECTOR]:
        q = js_by_stamp.get(stamp_ns(p))
        if q is None:  # the plant publishes a joint state with each end-effector stamp
            no_js += min(js_by_stamp) < stamp_ns(p) < max(js_by_stamp)
            continue
        x = math.cos(q.position[0]) + math.cos(q.position[0] + q.position[1])
        y = math.sin(q.position[0]) + math.sin(q.position[0] + q.position[1])
        assert p.header.frame_id == "arm_base" and abs(p.point.x - x) < 1e-9 and abs(p.point.y - y) < 1e-9
        n_fk += 1
    assert no_js <= missed[nodes.JOINT_STATES], (storage, no_js, missed)
    # Over the stamps the joint-state reader was recording (its match can come hundreds of
    # ms after the end-effector reader's: 271 of 346 in a CI run, 2026-12-18; 5 s after,
    # beside parallel builds, 2026-12-22): enough points there to compare.
    in_window = sum(min(js_by_stamp) <= stamp_ns(p) <= max(js_by_stamp) for _, p in msgs[nodes.END_EFFECTOR])
    assert in_window >= 20, (storage, in_window, len(msgs[nodes.END_EFFECTOR]))
    # Every end-effector point without its joint state is counted missed (exact, above);
    # those with theirs follow from the share of the joint states the recorder kept: at
    # least half of it (a recorder beside a parallel cargo build kept 272 of 343, 2026-12-20).
    kept_js = len(js) / (len(js) + missed[nodes.JOINT_STATES])
    assert n_fk >= 0.5 * kept_js * in_window, (storage, n_fk, in_window, kept_js, missed)
    # Diagnostics of both nodes, equal to rclpy's.
    seen_diag = {(stamp_ns(m), tuple(s.hardware_id for s in m.status)): m for m in peer_seen[nodes.DIAGNOSTICS]}
    ids = set()
    for _, m in msgs[nodes.DIAGNOSTICS]:
        ids.update(s.hardware_id for s in m.status)
        other = seen_diag.get((stamp_ns(m), tuple(s.hardware_id for s in m.status)))
        if other is not None:
            assert [(s.message, [(v.key, v.value) for v in s.values]) for s in m.status] == [
                (s.message, [(v.key, v.value) for v in s.values]) for s in other.status
            ]
    assert {"/plant_sim", "/farc_controller"} <= ids, ids

    # The switch: one gravity_mode event of the plant, odometry only after it.
    events = [
        (t, ev)
        for t, ev in msgs[PARAMETER_EVENTS]
        if ev.node == "/plant_sim" and any(p.name == "gravity_mode" for p in ev.changed_parameters)
    ]
    assert len(events) == 1, f"{storage}: plant gravity_mode events {events}"
    t_switch, ev = events[0]
    (p,) = [p for p in ev.changed_parameters if p.name == "gravity_mode"]
    assert p.value.string_value == "space"
    assert js[0][0] < t_switch < js[-1][0]
    odom = msgs[nodes.BASE_ODOMETRY]
    # The plant switches its model in the set action and publishes the event after it, on
    # another writer, and the bag's times are when the recorder's separate readers received
    # them: in a full suite on 2 cores odometry was received up to 254 ms before the event
    # (CI, 2026-12-18). The plant's order is what is checked: no odometry in the 2 s of
    # ground recorded before the switch, so none received more than 1 s before its event.
    assert odom, f"{storage}: no odometry after the switch"
    early_ms = (t_switch - odom[0][0]) / 1e6
    assert early_ms < 1000, f"{storage}: odometry received {early_ms:.0f} ms before the switch event"
    assert odom[0][0] < t_switch + 500_000_000, "no odometry soon after the switch"
    assert all(m.header.frame_id == "orbit" for _, m in odom)
    seen_ev = [e for e in peer_seen[PARAMETER_EVENTS] if e.node == "/plant_sim"]
    assert any((e.stamp.sec, e.stamp.nanosec) == (ev.stamp.sec, ev.stamp.nanosec) for e in seen_ev), "the bag's event is not the one rclpy saw"
    return {t: len(v) for t, v in msgs.items()}, rate


@pytest.mark.timeout(60)
def test_live_run_recorded_in_mcap_and_sqlite3(launch, peer, recorders, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import ParameterEvent
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    seen = {
        nodes.JOINT_STATES: peer.record(JointState, nodes.JOINT_STATES, RELIABLE_1000),
        nodes.COMMANDS: peer.record(Float64MultiArray, nodes.COMMANDS, RELIABLE_1000),
        nodes.REFERENCE: peer.record(JointState, nodes.REFERENCE, RELIABLE_1000),
        nodes.TRACKING_ERROR: peer.record(JointState, nodes.TRACKING_ERROR, RELIABLE_1000),
        nodes.DIAGNOSTICS: peer.record(DiagnosticArray, nodes.DIAGNOSTICS, RELIABLE_1000),
        PARAMETER_EVENTS: peer.record(ParameterEvent, PARAMETER_EVENTS, RELIABLE_1000),
    }
    hashes = rclpy_type_hashes(peer)
    launch.plant()
    launch.controller(nodes.LIMITED)
    t_start = time.time_ns()
    bags = {"mcap": tmp_path / "live_mcap", "sqlite3": tmp_path / "live_sqlite3"}
    recs = {s: recorders(p, s) for s, p in bags.items()}
    peer.spin_until(
        lambda: all(r.subscribed() >= set(LIVE_TOPICS) for r in recs.values()),
        20,
        "both recorders subscribed to every topic",
    )
    plant = nodes.ParamClient(peer, "/plant_sim")
    peer.spin_for(2.0)
    assert plant.set("gravity_mode", "space").successful
    peer.spin_for(2.0)
    assert recs["mcap"].stop(signal.SIGINT) == 0, recs["mcap"].text()
    assert recs["sqlite3"].stop(signal.SIGTERM) == 0, recs["sqlite3"].text()
    t_end = time.time_ns()
    peer.spin_for(0.5)  # the peer's callbacks did not run while the recorders stopped
    assert "stopped on SIGINT; bag closed" in recs["mcap"].text()
    assert "stopped on SIGTERM; bag closed" in recs["sqlite3"].text()
    peer_msgs = {t: list(r.msgs) for t, r in seen.items()}
    report = []
    for storage, bag in bags.items():
        r = recs[storage]
        counts, rate = check_bag(bag, peer_msgs, hashes, (t_start, t_end), storage, r.summary_counts(), r.summary_missed())
        report.append(f"{storage}: {rate:.0f} Hz joint states, {counts}, missed {r.summary_missed()}")
    print("\n[bags] " + "\n[bags] ".join(report))


@pytest.mark.timeout(40)
# The best-effort publisher first meets the recorder's reliable subscription: rclpy's default
# incompatible-QoS handler warns through its deprecated ``logger.warn``.
@pytest.mark.filterwarnings("ignore:Deprecated in favor of:DeprecationWarning")
def test_late_publishers_are_recorded_and_duration_stops(peer, recorders, tmp_path):
    """``--topics`` with /clock (in the table) and topics typed from their publishers; every
    publisher starts after the recorder; /clock is best effort (sensor data): the recorder
    subscribes best effort, records its offered QoS, gets the values published; a best-effort
    publisher joining a topic subscribed reliable makes it resubscribe best effort (the
    connection keeps the offers it was created with); it stops by itself after ``--duration``."""
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    extra = "/farc_test/extra"
    mixed = "/farc_test/mixed"
    bag = tmp_path / "late"
    rec = recorders(bag, "mcap", "--duration", "5", "--topics", nodes.CLOCK, extra.lstrip("/"), mixed)
    peer.spin_until(lambda: "recording 3 topic(s)" in rec.text(), 15, "the recorder started")
    peer.spin_for(1.0)
    assert not rec.subscribed()
    clock_pub = peer.publisher(Clock, nodes.CLOCK, qos_profile_sensor_data)
    str_pub = peer.publisher(String, extra, 10)
    sent = {"clock": [], "str": []}

    def make_clock():
        m = Clock()
        n = len(sent["clock"])
        m.clock.sec, m.clock.nanosec = 100 + n // 1000, (n % 1000) * 1_000_000
        sent["clock"].append((m.clock.sec, m.clock.nanosec))
        return m

    def make_str():
        m = String()
        m.data = f"hello {len(sent['str'])}"
        sent["str"].append(m.data)
        return m

    peer.publish_periodically(clock_pub, make_clock, 200.0)
    peer.publish_periodically(str_pub, make_str, 20.0)
    # A reliable publisher first, then a best-effort one joins: resubscribed best effort.
    mixed_reliable = peer.publisher(String, mixed, 10)
    peer.publish_periodically(mixed_reliable, lambda: String(data="reliable"), 20.0)
    peer.spin_until(lambda: mixed in rec.subscribed(), 5, f"the recorder subscribed {mixed}")
    mixed_best_effort = peer.publisher(String, mixed, qos_profile_sensor_data)
    peer.publish_periodically(mixed_best_effort, lambda: String(data="best effort"), 20.0)
    peer.spin_until(lambda: rec.proc.poll() is not None, 15, "the recorder to stop after --duration")
    assert rec.wait(5) == 0, rec.text()
    assert "stopped after --duration; bag closed" in rec.text()
    assert rec.subscribed() == {nodes.CLOCK, extra, mixed}
    assert f"{mixed}: a best-effort publisher joined; resubscribing best effort" in rec.text()
    assert f"+ {nodes.CLOCK} [rosgraph_msgs/msg/Clock] from 1 publisher(s); subscribed best effort" in rec.text()
    msgs, conns, counts = read_bag(bag)
    assert conns[extra].msgtype == "std_msgs/msg/String"
    assert conns[extra].ext.offered_qos_profiles[0].reliability == QosReliability.RELIABLE
    (q,) = conns[nodes.CLOCK].ext.offered_qos_profiles
    assert q.reliability == QosReliability.BEST_EFFORT
    clocks = [(m.clock.sec, m.clock.nanosec) for _, m in msgs[nodes.CLOCK]]
    assert len(clocks) > 200, len(clocks)  # >= 1 s of 200 Hz after discovery
    i0 = sent["clock"].index(clocks[0])
    assert clocks == sent["clock"][i0 : i0 + len(clocks)], "clock values differ from those published (or lost)"
    strings = [m.data for _, m in msgs[extra]]
    j0 = sent["str"].index(strings[0])
    assert len(strings) > 20 and strings == sent["str"][j0 : j0 + len(strings)]
    assert rec.summary_counts() == counts
    mixed_data = [m.data for _, m in msgs[mixed]]
    assert "reliable" in mixed_data and "best effort" in mixed_data, mixed_data
    assert [q.reliability for q in conns[mixed].ext.offered_qos_profiles] == [QosReliability.RELIABLE]


@pytest.mark.timeout(40)
def test_damaged_bags_raise_a_clear_rosbags_error(peer, recorders, tmp_path):
    from sensor_msgs.msg import JointState

    pub = peer.publisher(JointState, nodes.JOINT_STATES, 10)

    def make():
        m = JointState()
        m.name = ["joint1", "joint2"]
        m.position = [0.1, 0.2]
        return m

    bags = {"mcap": tmp_path / "ok_mcap", "sqlite3": tmp_path / "ok_sqlite3", "killed": tmp_path / "killed_mcap"}
    recs = {k: recorders(p, "sqlite3" if k == "sqlite3" else "mcap", "--topics", nodes.JOINT_STATES) for k, p in bags.items()}
    peer.publish_periodically(pub, make, 500.0)
    peer.spin_until(lambda: all(r.subscribed() for r in recs.values()), 15, "recorders subscribed")
    peer.spin_for(1.5)
    for k in ("mcap", "sqlite3"):
        assert recs[k].stop() == 0, recs[k].text()
        msgs, _, _ = read_bag(bags[k])
        assert len(msgs[nodes.JOINT_STATES]) > 300
    recs["killed"].proc.kill()
    recs["killed"].wait(5)

    def damaged(src: Path, name: str) -> Path:
        dst = tmp_path / name
        shutil.copytree(src, dst)
        return dst

    def error_of(bag: Path) -> str:
        with pytest.raises(AnyReaderError) as e:
            read_bag(bag)
        return str(e.value)

    b = damaged(bags["mcap"], "trunc_mcap")
    f = b / "ok_mcap.mcap"
    os.truncate(f, f.stat().st_size // 2)
    assert "magic is invalid" in error_of(b)

    b = damaged(bags["sqlite3"], "garbled_sqlite3")
    f = b / "ok_sqlite3.db3"
    data = bytearray(f.read_bytes())
    data[100 : len(data) // 2] = b"\xff" * (len(data) // 2 - 100)
    f.write_bytes(bytes(data))
    assert "malformed" in error_of(b)

    b = damaged(bags["sqlite3"], "trunc_sqlite3")
    f = b / "ok_sqlite3.db3"
    os.truncate(f, f.stat().st_size // 3)
    msg = error_of(b)
    assert "ok_sqlite3.db3" in msg and ("malformed" in msg or "not a database" in msg), msg

    # A recorder killed with SIGKILL closes nothing: no metadata.yaml, no MCAP summary. rosbags
    # says so with a FileNotFoundError (not wrapped into AnyReaderError by rosbags 0.11.9).
    assert not (bags["killed"] / "metadata.yaml").exists()
    assert any(bags["killed"].iterdir()), "the killed recorder created no storage file"
    with pytest.raises(FileNotFoundError, match="metadata file"):
        read_bag(bags["killed"])


@pytest.mark.timeout(60)
def test_demo_driver_records_its_run(launch, tmp_path):
    """``demo_driver.py --record DIR`` (what ``demo.sh --record DIR`` runs): the recorder is up
    before the phases, stopped after them; the bag holds the whole run and the switch."""
    launch.plant()
    launch.controller(nodes.LIMITED)
    bag = tmp_path / "demo" / "bag"
    proc = subprocess.run(
        [sys.executable, str(RECORD.parent / "demo_driver.py"), "--ground", "1.5", "--space", "1.5", "--record", str(bag)],
        capture_output=True,
        text=True,
        timeout=50,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"bag: {bag} (mcap" in proc.stdout, proc.stdout
    assert "stopped on SIGINT; bag closed" in proc.stdout
    msgs, conns, counts = read_bag(bag)
    assert sorted(conns) == sorted(LIVE_TOPICS)
    # 3 s at 1 kHz, as the plant published them: what the bag holds plus what the recorder
    # counted missed (in the bag's metadata); beside parallel builds the recorder kept 911.
    custom = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
    missed = dict(kv.split("=") for kv in custom["farc.missed"].split(","))
    published = counts[nodes.JOINT_STATES] + int(missed[nodes.JOINT_STATES])
    assert published > 1000 and counts[nodes.JOINT_STATES] > 100, (counts, missed)
    (ev,) = [m for _, m in msgs[PARAMETER_EVENTS] if m.node == "/plant_sim"]
    assert [(p.name, p.value.string_value) for p in ev.changed_parameters] == [("gravity_mode", "space")]
    assert counts[nodes.BASE_ODOMETRY] > 50, counts
    # A second run refuses to overwrite the bag.
    again = subprocess.run(
        [sys.executable, str(RECORD.parent / "demo_driver.py"), "--record", str(bag)], capture_output=True, text=True, timeout=20
    )
    assert again.returncode == 2 and "exists already" in again.stderr
