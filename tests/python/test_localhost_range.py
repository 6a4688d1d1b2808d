"""``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` sends nothing through a real interface.

The test builds two network namespaces of its own:

* ``farc-lh-<pid>-a``: ``lo`` (up, multicast on, 224.0.0.0/4 via ``lo``, as
  ``tests/netns.sh``) and ``veth-a`` (10.213.0.1/24, up, multicast on), a real
  Ethernet-like interface with an IPv4 address, the kind RustDDS's default (``SUBNET``)
  advertises and multicasts on;
* ``farc-lh-<pid>-b``: the other end ``veth-b`` (10.213.0.2/24), so whatever goes out of
  ``veth-a`` stays inside the test's namespaces. The host's interfaces and routes, and
  those of the namespace the suite runs in (``tests/netns.sh``), are never touched.

In namespace *a* it runs a capture on ``veth-a`` (a Python ``AF_PACKET`` raw socket, no
external tools; it sees frames in both directions) while plant_sim and farc_controller run
there on the test's ``ROS_DOMAIN_ID`` for 13 s after both are up (longer than RustDDS's
10 s SPDP period); then, capture stopped and nodes still running, an rclpy probe with the
same range reads both nodes' ``/diagnostics`` and the torques. Once with ``LOCALHOST``,
once with ``SUBNET``:

* ``LOCALHOST``: the loop ran all along (cumulative counters: the plant accepted thousands
  of commands, the controller thousands of states and was almost never stale, i.e. it did
  not publish zero torque for lack of state; the probe gets live torques), and the capture
  counted **zero** UDP datagrams, hence zero RTPS ones, on ``veth-a``;
* ``SUBNET`` (the control): the same loop, and the capture **does** see the nodes' RTPS
  datagrams going out of ``veth-a`` (SPDP multicast to 239.255.0.1 on every
  multicast-capable interface). This proves the capture works and that the ``LOCALHOST``
  assertion can fail.

Why the probe is not running during the capture: rclpy's Fast DDS (rmw_fastrtps, Kilted),
even with ``LOCALHOST``, sends its writers' heartbeats (``/rosout``, ``/parameter_events``)
to the multicast locator the nodes advertise (239.255.0.1, user-traffic port; advertised
because ``lo`` has multicast here) from a socket bound to 10.213.0.1, i.e. out of
``veth-a`` (measured: ~50 RTPS datagrams in 13 s). That is Fast DDS's traffic, not the
nodes', and would hide what this test is about.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import nodes

IP = shutil.which("ip") or "/usr/sbin/ip"

#: How long the nodes run (after both are ready) while the capture listens: longer than
#: RustDDS's 10 s SPDP announcement period.
RUN_S = 13.0

VETH_A_ADDR = "10.213.0.1/24"
VETH_B_ADDR = "10.213.0.2/24"

# A packet capture on one interface (run inside the namespace): counts frames, IPv4/IPv6,
# UDP, and UDP datagrams whose payload starts with b"RTPS", until SIGTERM/SIGINT; then
# prints one JSON line. Prints "ready" once the socket is bound.
CAPTURE_PY = r'''
import json, select, signal, socket, struct, sys

iface = sys.argv[1]
sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(0x0003))
sock.bind((iface, 0))
sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
stop = False

def on_signal(*_):
    global stop
    stop = True

signal.signal(signal.SIGTERM, on_signal)
signal.signal(signal.SIGINT, on_signal)
c = dict(frames=0, outgoing=0, ipv4=0, ipv6=0, igmp=0, udp=0, rtps=0, rtps_outgoing=0)
examples = []
print("ready", flush=True)
while not stop:
    ready, _, _ = select.select([sock], [], [], 0.2)
    if not ready:
        continue
    data, addr = sock.recvfrom(65535)
    c["frames"] += 1
    outgoing = addr[2] == socket.PACKET_OUTGOING
    c["outgoing"] += outgoing
    if len(data) < 14:
        continue
    ethertype = struct.unpack("!H", data[12:14])[0]
    if ethertype == 0x0800 and len(data) >= 34:
        c["ipv4"] += 1
        ihl = (data[14] & 0x0F) * 4
        proto = data[23]
        frag_offset = struct.unpack("!H", data[20:22])[0] & 0x1FFF
        src, dst = socket.inet_ntoa(data[26:30]), socket.inet_ntoa(data[30:34])
        l4 = 14 + ihl
        if proto == 2:
            c["igmp"] += 1
        if proto != 17:
            continue
        if frag_offset:  # a later fragment of a UDP datagram: no UDP header
            c["udp"] += 1
            continue
    elif ethertype == 0x86DD and len(data) >= 54:
        c["ipv6"] += 1
        proto = data[20]
        src = socket.inet_ntop(socket.AF_INET6, data[22:38])
        dst = socket.inet_ntop(socket.AF_INET6, data[38:54])
        l4 = 54
        if proto != 17:
            continue
    else:
        continue
    c["udp"] += 1
    if len(data) < l4 + 8:
        continue
    sport, dport = struct.unpack("!HH", data[l4:l4 + 4])
    if data[l4 + 8:l4 + 12] == b"RTPS":
        c["rtps"] += 1
        c["rtps_outgoing"] += outgoing
        if len(examples) < 5:
            examples.append(f"{src}:{sport} -> {dst}:{dport} ({'out' if outgoing else 'in'})")
c["examples"] = examples
print(json.dumps(c), flush=True)
'''

# An rclpy probe (run inside the namespace *after* the capture, ROS_DOMAIN_ID and the
# discovery range from the environment): waits up to argv[1] s for a /diagnostics status of
# each node and for non-zero torques on the commands topic; prints one JSON line with the
# nodes' latest key-values and the command counts.
PROBE_PY = r"""
import json, math, sys, time
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64MultiArray

timeout = float(sys.argv[1])
rclpy.init()
node = rclpy.create_node("localhost_range_probe")
t0 = time.monotonic()
r = dict(commands=0, nonzero_commands=0, finite_commands=0, plant=None, controller=None)

def on_command(msg):
    r["commands"] += 1
    if len(msg.data) == 2 and all(math.isfinite(v) for v in msg.data):
        r["finite_commands"] += 1
    if any(abs(v) > 1e-3 for v in msg.data):
        r["nonzero_commands"] += 1

def on_diag(msg):
    for st in msg.status:
        values = {v.key: v.value for v in st.values}
        if "commands_accepted" in values:
            r["plant"] = dict(values, hardware_id=st.hardware_id)
        elif "states_accepted" in values:
            r["controller"] = dict(values, hardware_id=st.hardware_id)

node.create_subscription(Float64MultiArray, "/effort_controller/commands", on_command, qos_profile_sensor_data)
node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
while time.monotonic() < t0 + timeout:
    rclpy.spin_once(node, timeout_sec=0.05)
    if r["plant"] and r["controller"] and r["nonzero_commands"] > 100:
        break
r["probe_s"] = round(time.monotonic() - t0, 2)
print(json.dumps(r), flush=True)
node.destroy_node()
rclpy.shutdown()
"""


def _ip(*args: str) -> None:
    proc = subprocess.run([IP, *args], capture_output=True, text=True, timeout=10)
    if proc.returncode != 0:
        raise AssertionError(f"ip {' '.join(args)} failed ({proc.returncode}): {proc.stderr.strip()}")


def _netns_exists(name: str) -> bool:
    out = subprocess.run([IP, "netns", "list"], capture_output=True, text=True, timeout=10).stdout
    return any(line.split()[0] == name for line in out.splitlines() if line.strip())


@pytest.fixture
def veth_netns():
    """Namespace *a* (lo + veth-a) and *b* (veth-b), both deleted at teardown. Yields the
    name of *a*."""
    if os.geteuid() != 0:
        pytest.skip("needs root (ip netns, AF_PACKET)")
    if not Path(IP).exists():
        pytest.skip("no `ip` command")
    base = f"farc-lh-{os.getpid()}"
    ns_a, ns_b = f"{base}-a", f"{base}-b"
    for ns in (ns_a, ns_b):  # left over from a killed run with the same pid
        if _netns_exists(ns):
            _ip("netns", "del", ns)
    try:
        _ip("netns", "add", ns_a)
        _ip("netns", "add", ns_b)
        _ip("-n", ns_a, "link", "set", "lo", "up")
        _ip("-n", ns_a, "link", "set", "lo", "multicast", "on")
        _ip("-n", ns_a, "route", "add", "224.0.0.0/4", "dev", "lo")
        _ip("-n", ns_a, "link", "add", "veth-a", "type", "veth", "peer", "name", "veth-b", "netns", ns_b)
        _ip("-n", ns_a, "addr", "add", VETH_A_ADDR, "dev", "veth-a")
        _ip("-n", ns_a, "link", "set", "veth-a", "multicast", "on")
        _ip("-n", ns_a, "link", "set", "veth-a", "up")
        _ip("-n", ns_b, "addr", "add", VETH_B_ADDR, "dev", "veth-b")
        _ip("-n", ns_b, "link", "set", "veth-b", "up")
        yield ns_a
    finally:
        for ns in (ns_a, ns_b):
            if _netns_exists(ns):
                subprocess.run([IP, "netns", "del", ns], timeout=10)


def _stop(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 5.0) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)


def _run_loop(ns: str, discovery_range: str, node_bins: dict, tmp_path: Path) -> tuple[dict, dict, float]:
    """plant_sim and farc_controller in ``ns`` with ``discovery_range``, RUN_S s after both
    are up, while ``veth-a`` is captured; then (capture stopped, nodes still running) the
    rclpy probe with the same range. Returns (capture counts, probe result, capture s)."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.setdefault("RUST_LOG", nodes.DEFAULT_RUST_LOG)
    capture_py, probe_py = tmp_path / "capture.py", tmp_path / "probe.py"
    capture_py.write_text(CAPTURE_PY)
    probe_py.write_text(PROBE_PY)
    python = str(Path(os.environ.get("FARC_VENV", nodes.REPO / ".venv")) / "bin" / "python")
    if not Path(python).exists():
        python = sys.executable

    capture = subprocess.Popen(
        [IP, "netns", "exec", ns, python, str(capture_py), "veth-a"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    started: list[nodes.NodeProcess] = []
    try:
        line = capture.stdout.readline().strip()
        if line != "ready":
            _stop(capture)
            raise AssertionError(f"capture did not start: {line!r} {capture.stderr.read()[-2000:]}")
        t_capture = time.monotonic()
        for kind, params in ((nodes.PLANT, None), (nodes.CONTROLLER, nodes.LIMITED)):
            argv = ["netns", "exec", ns, str(node_bins[kind]), *nodes.ros_args(params)]
            log = tmp_path / f"{discovery_range}_{kind}.log"
            node = nodes.NodeProcess(kind, Path(IP), argv, env, log)
            started.append(node)
            node.wait_ready(20.0)
        time.sleep(RUN_S)
        for node in started:
            assert node.running(), f"{node.kind} exited ({node.returncode}):\n{node.log_tail()}"
        _stop(capture)
        captured_s = time.monotonic() - t_capture
        out, err = capture.communicate(timeout=5.0)
        assert capture.returncode == 0, f"capture failed ({capture.returncode}): {err[-2000:]}"
        counts = json.loads(out.strip().splitlines()[-1])
        # The probe only after the capture: rclpy's Fast DDS, even with LOCALHOST, sends its
        # writers' heartbeats to the nodes' multicast locator (239.255.0.1) out of veth-a.
        probe = subprocess.run(
            [IP, "netns", "exec", ns, python, str(probe_py), "15"],
            capture_output=True,
            text=True,
            env=env,
            timeout=45,
        )
        assert probe.returncode == 0, f"rclpy probe failed ({probe.returncode}):\n{probe.stderr[-3000:]}"
        result = json.loads(probe.stdout.strip().splitlines()[-1])
    finally:
        for node in reversed(started):
            node.stop(signal.SIGINT, 5.0)
        _stop(capture)
    print(f"\n[{discovery_range}] veth-a capture over {captured_s:.1f} s: {counts}\n[{discovery_range}] probe: {result}")
    for node in started:
        print(f"--- {node.kind} ({discovery_range}) exit {node.returncode}\n{node.log_tail(3)}")
    return counts, result, captured_s


def _assert_loop_ran(discovery_range: str, probe: dict) -> None:
    """The nodes talked to each other all along (cumulative counters in their diagnostics:
    thousands of states and commands accepted, the controller almost never stale; a
    controller without state publishes zero torque and counts stale periods) and to the
    rclpy probe."""
    plant, ctrl = probe["plant"], probe["controller"]
    assert plant and ctrl, f"{discovery_range}: no /diagnostics of both nodes: {probe}"
    assert int(plant["commands_accepted"]) > 5000, f"{discovery_range}: plant got few commands: {plant}"
    assert int(ctrl["states_accepted"]) > 5000, f"{discovery_range}: controller got few states: {ctrl}"
    assert int(ctrl["stale_periods"]) < 0.1 * int(ctrl["periods"]), f"{discovery_range}: controller often stale: {ctrl}"
    assert probe["nonzero_commands"] > 100, f"{discovery_range}: probe got no live torques: {probe}"
    assert probe["finite_commands"] == probe["commands"], f"{discovery_range}: {probe}"


@pytest.mark.timeout(120)
def test_localhost_range_sends_nothing_through_a_real_interface(veth_netns, node_bins, ros_domain_id, tmp_path):
    """LOCALHOST: the loop runs and veth-a carries 0 UDP (0 RTPS) datagrams in 13+ s;
    SUBNET (control, same namespace and nodes): the nodes send RTPS out of veth-a."""
    ns = veth_netns
    lh_counts, lh_probe, lh_s = _run_loop(ns, "LOCALHOST", node_bins, tmp_path)
    _assert_loop_ran("LOCALHOST", lh_probe)
    assert lh_s >= 12.0, f"LOCALHOST capture lasted only {lh_s:.1f} s"
    assert lh_counts["rtps"] == 0, f"LOCALHOST: RTPS on veth-a: {lh_counts}"
    assert lh_counts["udp"] == 0, f"LOCALHOST: UDP on veth-a: {lh_counts}"

    sn_counts, sn_probe, _ = _run_loop(ns, "SUBNET", node_bins, tmp_path)
    _assert_loop_ran("SUBNET", sn_probe)
    assert sn_counts["rtps_outgoing"] > 0, f"SUBNET (control): no RTPS sent on veth-a, the capture is blind: {sn_counts}"
