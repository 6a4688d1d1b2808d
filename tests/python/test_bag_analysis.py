"""Bags written by Rust, read by rosbags; one analysis (``farc_bag``) for live and offline bags.

1. ``farc_offline run --bag`` writes a bag that rosbags' ``AnyReader`` opens: every type with
   the message definition and RIHS01 hash that rosbags computes for Kilted and that the ROS
   packages' own type descriptions give; the offered QoS of our writers; every message decodes
   with rosbags' typestore and equals the run's CSV.
2. The same bag copied into sqlite3 storage by rosbags' own ``Writer``: ``farc_bag`` gives
   exactly the same metrics from both storages.
3. A live run (plant_sim + farc_controller, the demo driver with ``--record``: ground, switch,
   orbit) and the offline run of the same scenario (same switch time on the plant's clock,
   same torque limit), both analysed by ``farc_bag analyze --json``: the switch is found, the
   rates are the nodes', and live and offline agree within the tolerance real time allows.
4. A live bag's controller ``/diagnostics``: ``farc_bag analyze`` gives the adaptive norms, the
   saturated fraction and the live prediction error over time, and plots them.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.typesys import Stores, get_typestore

import nodes

sys.path.insert(0, str(nodes.REPO / "launch_scripts"))
import record  # noqa: E402  (the recorder's table of topics and types)

KILTED = get_typestore(Stores.ROS2_KILTED)
TOOLS = ("farc_offline", "farc_bag")
_tools: dict[str, Path] | None = None


@pytest.fixture(scope="session")
def tools() -> dict[str, Path]:
    """The offline runner and the bag analysis, built (or found up to date) by cargo."""
    global _tools
    if _tools is None:
        target = Path(os.environ.get("FARC_TARGET_DIR", nodes.REPO / "target"))
        cargo = shutil.which("cargo")
        if cargo is not None:
            cmd = [cargo, "build", "--quiet", "--release", "-p", "farc_tools"] + [a for t in TOOLS for a in ("--bin", t)]
            proc = subprocess.run(
                cmd, cwd=nodes.REPO, env=dict(os.environ, CARGO_TARGET_DIR=str(target)), capture_output=True, text=True, timeout=900
            )
            if proc.returncode != 0:
                pytest.fail(f"cargo build of {TOOLS} failed:\n{proc.stderr}")
        _tools = {t: target / "release" / t for t in TOOLS}
    return _tools


def run(cmd: list, timeout: float = 120) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{cmd}\n{proc.stdout}\n{proc.stderr}"
    return proc


def ros_type_hash(msgtype: str) -> str:
    """The RIHS01 hash the installed ROS package's type description gives."""
    from ament_index_python.packages import get_package_share_directory

    pkg, _, name = msgtype.split("/")
    desc = json.loads((Path(get_package_share_directory(pkg)) / "msg" / f"{name}.json").read_text())
    (h,) = [x["hash_string"] for x in desc["type_hashes"] if x["type_name"] == msgtype]
    return h


def analyse(tools, bag: Path, tmp: Path, *extra: str) -> dict:
    out = tmp / f"{bag.name}.json"
    run([tools["farc_bag"], "analyze", bag, "--json", out, *extra])
    (report,) = json.loads(out.read_text())
    return report


def test_offline_bag_is_what_rosbags_and_ros_expect(tools, tmp_path):
    bag, csv = tmp_path / "offline", tmp_path / "offline.csv"
    run([tools["farc_offline"], "--quiet", "run", "--model", "switch", "--switch-at", "1", "--duration", "2",
         "--torque-limit", "200", "--csv", csv, "--bag", bag])
    rows = [line.split(",") for line in csv.read_text().splitlines()]
    header, rows = rows[0], [[float(v) if v not in ("ground", "space") else v for v in r] for r in rows[1:]]
    col = {h: i for i, h in enumerate(header)}
    with AnyReader([bag], default_typestore=KILTED) as reader:
        conns = {c.topic: c for c in reader.connections}
        # The offline bag (topic names and types from msgs/src/topics.rs) and the live
        # recorder's table hold the same topics with the same types.
        assert {t: c.msgtype for t, c in conns.items()} == record.TOPICS
        for c in conns.values():
            assert c.digest == KILTED.hash_rihs01(c.msgtype) == ros_type_hash(c.msgtype), c.msgtype
            assert c.msgdef.format == MessageDefinitionFormat.MSG
            assert c.msgdef.data == KILTED.generate_msgdef(c.msgtype, ros_version=2)[0], c.msgtype
            (qos,) = c.ext.offered_qos_profiles
            assert qos.reliability.name == "RELIABLE" and qos.durability.name == "VOLATILE", c.topic
        assert conns["/joint_states"].msgcount == 2000
        assert conns["/farc_controller/tracking_error"].msgcount == 200
        assert conns["/parameter_events"].msgcount == 1
        states = []
        for con, t, raw in reader.messages():
            msg = reader.deserialize(raw, con.msgtype)  # every message decodes
            if con.topic == "/joint_states":
                states.append((t, msg))
            if con.topic == "/parameter_events":
                assert t == 1_000_000_000 and msg.node == "/plant_sim"
                assert [(p.name, p.value.string_value) for p in msg.changed_parameters] == [("gravity_mode", "space")]
    assert len(states) == len(rows)
    for (t, js), row in zip(states, rows):
        assert t == round(row[col["t"]] * 1e9)
        assert js.header.stamp.sec * 10**9 + js.header.stamp.nanosec == t
        assert list(js.name) == ["joint1", "joint2"]
        for i in (1, 2):
            assert js.position[i - 1] == pytest.approx(row[col[f"q_{i}"]], abs=1e-12)
            assert js.effort[i - 1] == pytest.approx(row[col[f"tau_{i}"]], abs=1e-12)


def test_sqlite3_copy_by_rosbags_gives_the_same_metrics(tools, tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    bag = tmp_path / "offline"
    run([tools["farc_offline"], "--quiet", "run", "--model", "switch", "--switch-at", "1", "--duration", "2",
         "--torque-limit", "200", "--csv", tmp_path / "o.csv", "--bag", bag])
    copy = tmp_path / "copy_db3"
    with AnyReader([bag], default_typestore=KILTED) as reader, Writer(copy, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = {
            c.id: w.add_connection(c.topic, c.msgtype, typestore=KILTED, offered_qos_profiles=c.ext.offered_qos_profiles)
            for c in reader.connections
        }
        for con, t, raw in reader.messages():
            w.write(conns[con.id], t, raw)
    a, b = analyse(tools, bag, tmp_path), analyse(tools, copy, tmp_path)
    assert (a["storage"], b["storage"]) == ("mcap", "sqlite3")
    assert a["phases"] == b["phases"] and a["switches"] == b["switches"] == [[1.0, "space"]]
    assert a["topics"] == b["topics"]  # counts, rates and gaps too
    assert a["phases"][0]["settled"]["samples"] == 0  # 1 s phase, 2 s skip
    assert a["phases"][1]["all"]["samples"] == 100


def phase(report: dict, mode: str) -> dict:
    (p,) = [p for p in report["phases"] if p["mode"] == mode]
    return p


@pytest.mark.timeout(120)
def test_live_and_offline_bags_give_the_same_metrics(launch, peer, tmp_path, tools):
    # The recorder starts first and the switch comes from this (already running) rclpy
    # process: no Python start-up competes with the nodes for the 2 cores during the run.
    live_mcap = tmp_path / "live_mcap"
    rec = subprocess.Popen(
        [sys.executable, str(nodes.REPO / "launch_scripts" / "record.py"), "-o", str(live_mcap)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(ln.rstrip() for ln in rec.stdout), daemon=True).start()
    try:
        peer.spin_for(2.0)  # the recorder imports rclpy and creates its node
        launch.plant()
        launch.controller(nodes.LIMITED)
        wanted = {nodes.JOINT_STATES, nodes.COMMANDS, nodes.REFERENCE, nodes.TRACKING_ERROR}
        peer.spin_until(
            lambda: wanted <= {ln.split()[2] for ln in list(lines) if ln.startswith("record: + ")}, 20, "recorder subscribed"
        )
        peer.spin_for(4.0)
        assert nodes.ParamClient(peer, "/plant_sim").set("gravity_mode", "space").successful
        peer.spin_for(4.0)
    finally:
        rec.send_signal(signal.SIGINT)
        rec.wait(20)
    assert rec.returncode == 0, "\n".join(lines)
    live = analyse(tools, live_mcap, tmp_path)
    assert live["storage"] == "mcap"
    ((t_switch, to),) = live["switches"]
    assert to == "space" and 3.5 < t_switch < 12, live["switches"]
    # Message rates of the live bag: the nodes' rates.
    rates = {t["topic"]: t for t in live["topics"]}
    # Between half and 1.1x the nominal rate: a recorder or QoS fault shows as 10x off
    # (keep-last at 100 Hz, a 10 Hz echo). A busy host slows the nodes themselves: in CI on
    # 2026-12-20 the bag had /joint_states at 890/s and, in another run, 784/s, with the
    # plant logging its own states written up to 8.9 ms apart (its loop was descheduled).
    for topic, hz in (("/joint_states", 1000), ("/effort_controller/commands", 1000), ("/farc_controller/tracking_error", 100)):
        assert 0.5 * hz <= rates[topic]["rate_hz"] <= 1.1 * hz, (topic, rates[topic])

    # The offline run of the same scenario: the same switch time and length, limit 200 N m.
    end = live["span_s"][1]
    offline = tmp_path / "offline"
    run([tools["farc_offline"], "--quiet", "run", "--model", "switch", "--switch-at", f"{t_switch:.3f}",
         "--duration", f"{end:.3f}", "--torque-limit", "200", "--csv", tmp_path / "off.csv", "--bag", offline])
    off = analyse(tools, offline, tmp_path)
    assert off["switches"][0][0] == pytest.approx(t_switch, abs=1e-3)
    # The same with the live loop's transport delay: the fixed-rate timer answers a state
    # 0.2-1.1 ms after it arrives (README, "Over DDS"), so up to 2 periods of delay.
    delayed = tmp_path / "offline_delayed"
    run([tools["farc_offline"], "--quiet", "run", "--model", "switch", "--switch-at", f"{t_switch:.3f}",
         "--duration", f"{end:.3f}", "--torque-limit", "200", "--delay", "2", "--csv", tmp_path / "off_d.csv",
         "--bag", delayed])
    off_d = analyse(tools, delayed, tmp_path)
    report = []
    for mode in ("ground", "space"):
        a, b = phase(live, mode), phase(off, mode)
        report.append(f"{mode}: median live {a['settled']['task_median'] * 1e3:.3f} mm / offline {b['settled']['task_median'] * 1e3:.3f} mm,"
                      f" (2 ms delay {phase(off_d, mode)['settled']['task_median'] * 1e3:.3f} mm),"
                      f" RMS live {a['settled']['task_rms'] * 1e3:.3f} mm / offline {b['settled']['task_rms'] * 1e3:.3f} mm,"
                      f" peak tau live {a['tau_peak']} offline {b['tau_peak']}; live joint-state gaps: max"
                      f" {rates['/joint_states']['max_gap_s'] * 1e3:.1f} ms at {rates['/joint_states']['max_gap_at_s']:.2f} s")
    # Tolerances. The default law (farc-learning) is still learning in these 4 s phases
    # (before L14: ~2.6 mm on the ground, ~2.5 mm in orbit; since: ~0.3 mm); live
    # and offline agreed within 4 % in RMS in 2 idle runs on 2026-12-20 (ground 2.70 / 2.61
    # mm and 2.73 / 2.73 mm, orbit 2.46 / 2.56 and 2.49 / 2.49). Under load the live loop
    # stalls: beside a parallel cargo build (2026-12-20) a 65 ms joint-state gap left the
    # arm open loop and the torque at its limit, and the live ground RMS was 8.9 mm against
    # 2.6 mm offline. So the comparison is of the typical error, the median over the settled
    # window (a stall of tens of ms moves it little), within 50 %; a wrong law, gains, joint
    # order or time axis moves it by far more. The RMS is bounded too, generously, with the
    # stalls in mind: 5x the offline one (a loop that chatters or diverges is 10-100x off).
    # The peaks are only bounded below: the live run needs at least half the offline run's
    # torque; stalls only add to it.
    # Since L14 (2026-12-22) the law tracks at ~0.3 mm in these phases, and the live loop's
    # own delay is no longer small beside that (0.48 mm per ms of delay, docs/results.md §5;
    # live median 0.62 mm against 0.31 mm offline beside a parallel build): the live median
    # must lie between half the undelayed offline one and 1.5x the one with 2 ms of delay.
    g_live, g_off = phase(live, "ground"), phase(off, "ground")
    s_live, s_off = phase(live, "space"), phase(off, "space")
    for mode, live_p, off_p in (("ground", g_live, g_off), ("space", s_live, s_off)):
        off_dp = phase(off_d, mode)
        lo = 0.5 * off_p["settled"]["task_median"]
        hi = 1.5 * max(off_p["settled"]["task_median"], off_dp["settled"]["task_median"])
        assert lo <= live_p["settled"]["task_median"] <= hi, report
        assert live_p["settled"]["task_rms"] <= 5.0 * max(off_p["settled"]["task_rms"], off_dp["settled"]["task_rms"]), report
    for j in range(2):
        assert g_live["tau_peak"][j] >= 0.5 * g_off["tau_peak"][j], report
    print("\n[live vs offline] " + "\n[live vs offline] ".join(report))


@pytest.mark.timeout(120)
def test_live_bag_gives_the_adaptive_state_and_prediction_error_over_time(launch, peer, tmp_path, tools):
    """4. A live run recorded by ``record.py`` (the controller's ``/diagnostics`` every 0.2 s):
    ``farc_bag analyze`` finds one adaptive sample per controller status, with every
    adaptive norm, the saturated fraction and the prediction error as finite numbers (the
    arm moves on the circle, so the error is defined after the first window), ``delta``
    within its bounds, and draws ``*_adaptive.png``."""
    bag = tmp_path / "live"
    topics = [nodes.REFERENCE, nodes.TRACKING_ERROR, nodes.COMMANDS, nodes.DIAGNOSTICS]
    rec = subprocess.Popen(
        [sys.executable, str(nodes.REPO / "launch_scripts" / "record.py"), "-o", str(bag), "--topics", *topics],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(ln.rstrip() for ln in rec.stdout), daemon=True).start()
    try:
        peer.spin_for(2.0)
        launch.plant()
        launch.controller(nodes.LIMITED | {"diagnostics_period": 0.2})
        peer.spin_until(
            lambda: set(topics) <= {ln.split()[2] for ln in list(lines) if ln.startswith("record: + ")}, 20, "recorder subscribed"
        )
        peer.spin_for(6.0)
    finally:
        rec.send_signal(signal.SIGINT)
        rec.wait(20)
    assert rec.returncode == 0, "\n".join(lines)
    out = tmp_path / "figs"
    report = analyse(tools, bag, tmp_path, "--out", out, "--label", "live")
    samples = report["adaptive"]
    diag = {t["topic"]: t for t in report["topics"]}[nodes.DIAGNOSTICS]
    # Both nodes publish /diagnostics; only the controller's statuses are samples.
    assert 20 <= len(samples) <= diag["count"], (len(samples), diag["count"])
    assert all(b["t"] > a["t"] for a, b in zip(samples, samples[1:]))
    for s in samples:
        for key in ("delta", "theta_u_max", "theta_w_max", "theta_u_norm", "theta_w_norm", "eps_hat_max", "saturated_fraction"):
            assert s[key] is not None and math.isfinite(s[key]) and s[key] >= 0, (key, s)
        assert 1e-3 <= s["delta"] <= 1.0, s
        assert s["saturated_fraction"] <= 1.0, s
    # The prediction error: a number once the arm has moved for a window (2 s).
    late = [s["prediction_error"] for s in samples if s["t"] > samples[0]["t"] + 3.0]
    assert late and all(p is not None and math.isfinite(p) and p >= 0 for p in late), late
    png = out / "live_adaptive.png"
    assert png.exists() and png.stat().st_size > 10_000
    print(f"\n[adaptive] {len(samples)} samples; prediction error {late[0]:.3g} .. {late[-1]:.3g};"
          f" theta_w_norm {samples[0]['theta_w_norm']:.3g} -> {samples[-1]['theta_w_norm']:.3g}")
