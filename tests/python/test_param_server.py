"""ros_node::params against rclpy's parameter client, over DDS on loopback.

Invariants, each checked against the real ``param_demo`` example (built with
cargo into ``$FARC_TARGET_DIR``, default ``<repo>/target``) by rclpy's
``AsyncParameterClient``, as ``ros2 param`` uses it:

1. list / get / get_parameter_types return the declared parameters and their
   start-up values; an unknown name gets ``NOT_SET`` in its slot.
2. describe returns the declared description, type, read-only flag, ranges
   and additional constraints (not ros2-client's "(description missing, not
   implemented)"); an unknown name gets an empty descriptor with its name.
3. A valid set succeeds, the node's logic receives it (``CHANGED name=value``
   on the demo's stdout), a later get returns it and ``/parameter_events``
   carries it with the demo's node name.
4. An invalid set (validator, range, read-only, type, unknown name) fails
   with a reason naming the problem, changes nothing, reaches neither the
   node's logic nor ``/parameter_events``.
5. ``set_parameters`` judges each parameter separately;
   ``set_parameters_atomically`` applies all or none.
6. Start-up overrides (``-p name:=value``) set read-only parameters too; a bad
   one makes the demo exit non-zero with the reason on stderr, before it
   serves anything.
7. SIGINT / SIGTERM stop the demo with status 0.
"""

from __future__ import annotations

import os
import queue
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Callable, Iterator

import pytest

# No importorskip: without rclpy this file must fail, not skip.
import rclpy
from rcl_interfaces.msg import ParameterEvent, ParameterType
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import qos_profile_parameter_events

from conftest import REPO

NODE = "param_demo"
FQN = "/" + NODE
READY_TIMEOUT = 30.0
SERVICE_TIMEOUT = 20.0
CALL_TIMEOUT = 10.0
LINE_TIMEOUT = 5.0

DECLARED = ["enabled", "gain", "gravity_mode", "joints", "rate_hz"]


@pytest.fixture(autouse=True)
def _loopback_only(monkeypatch: pytest.MonkeyPatch) -> None:
    """Keep rclpy (and the demo, which inherits it) on this host.

    Autouse, so it runs before ``rclpy_context`` initialises rclpy.
    """
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    monkeypatch.setenv("RUST_LOG", os.environ.get("RUST_LOG", "warn"))


@pytest.fixture(scope="session")
def demo_bin(target_dir: Path) -> Path:
    """The ``ros_node`` example ``param_demo``, built (or found up to date) by cargo."""
    binary = target_dir / "debug" / "examples" / "param_demo"
    cargo = shutil.which("cargo")
    if cargo is None:
        if binary.exists():
            return binary
        pytest.fail(f"cargo not on PATH and no prebuilt {binary}")
    env = dict(os.environ, CARGO_TARGET_DIR=str(target_dir))
    proc = subprocess.run(
        [cargo, "build", "--quiet", "-p", "ros_node", "--example", "param_demo"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    if proc.returncode != 0:
        pytest.fail(f"cargo build of param_demo failed:\n{proc.stderr}")
    assert binary.exists(), binary
    return binary


class Demo:
    """A running ``param_demo`` with its stdout lines collected by a thread."""

    def __init__(self, binary: Path, args: list[str]) -> None:
        self.proc = subprocess.Popen(
            [str(binary), NODE, *args],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=dict(os.environ),
        )
        self.lines: "queue.Queue[str]" = queue.Queue()
        self.stderr_lines: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()
        threading.Thread(target=self._pump_stderr, daemon=True).start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def _pump_stderr(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr_lines.append(line.rstrip("\n"))

    def next_line(self, timeout: float = LINE_TIMEOUT) -> str:
        try:
            return self.lines.get(timeout=timeout)
        except queue.Empty:
            pytest.fail(
                f"no stdout line from param_demo within {timeout} s "
                f"(exit={self.proc.poll()}, stderr={self.stderr_lines[-5:]})"
            )

    def no_line(self, wait: float = 0.3) -> str | None:
        """The next line if one arrives within ``wait``, else None."""
        try:
            return self.lines.get(timeout=wait)
        except queue.Empty:
            return None

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        return self.proc.returncode


@pytest.fixture
def start_demo(demo_bin: Path, ros_domain_id: int) -> Iterator[Callable[..., Demo]]:
    """Start ``param_demo`` with extra args; every one started is stopped at teardown."""
    started: list[Demo] = []

    def start(*args: str, wait_ready: bool = True) -> Demo:
        demo = Demo(demo_bin, list(args))
        started.append(demo)
        if wait_ready:
            line = demo.next_line(timeout=READY_TIMEOUT)
            assert line == f"READY {FQN}", line
        return demo

    try:
        yield start
    finally:
        for demo in started:
            demo.stop()


@pytest.fixture
def demo(start_demo) -> Demo:
    return start_demo()


class Client:
    """rclpy's AsyncParameterClient with its own executor and blocking calls."""

    def __init__(self, node, context) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self.params = AsyncParameterClient(node, NODE)
        self.events: list[ParameterEvent] = []
        node.create_subscription(
            ParameterEvent,
            "/parameter_events",
            lambda m: self.events.append(m) if m.node == FQN else None,
            qos_profile_parameter_events,
        )
        t0 = time.monotonic()
        assert self.params.wait_for_services(timeout_sec=SERVICE_TIMEOUT), (
            f"parameter services of {FQN} not found within {SERVICE_TIMEOUT} s"
        )
        self.wait_s = time.monotonic() - t0
        # Fast DDS's first reply to a fresh client can lag ~3 s (heartbeat period)
        # unless the client spins a little after discovery (ros2-interop-facts.md).
        self.spin(0.3)
        t1 = time.monotonic()
        self.first = self.call(self.params.list_parameters())
        self.first_call_s = time.monotonic() - t1
        print(
            f"\n[timing] wait_for_services {self.wait_s * 1e3:.0f} ms, "
            f"first call after 0.3 s spin {self.first_call_s * 1e3:.1f} ms"
        )

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def call(self, future, timeout: float = CALL_TIMEOUT):
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), f"no answer within {timeout} s"
        return future.result()

    def get(self, *names: str) -> list:
        return self.call(self.params.get_parameters(list(names))).values

    def set(self, *params: Parameter) -> list:
        return self.call(self.params.set_parameters(list(params))).results

    def set_atomically(self, *params: Parameter):
        return self.call(self.params.set_parameters_atomically(list(params))).result

    def wait_events(self, pred, timeout: float = LINE_TIMEOUT) -> ParameterEvent:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for ev in self.events:
                if pred(ev):
                    return ev
            self.executor.spin_once(timeout_sec=0.05)
        pytest.fail(f"no matching /parameter_events message; got {self.events}")

    def close(self) -> None:
        self.executor.shutdown()


@pytest.fixture
def client(demo, rclpy_node, rclpy_context) -> Iterator[Client]:
    c = Client(rclpy_node, rclpy_context)
    try:
        yield c
    finally:
        c.close()


def value_of(msg):
    """Python value of an rcl_interfaces/ParameterValue (None for NOT_SET)."""
    return parameter_value_to_python(msg)


def dbl(name: str, v: float) -> Parameter:
    return Parameter(name, Parameter.Type.DOUBLE, v)


def string(name: str, v: str) -> Parameter:
    return Parameter(name, Parameter.Type.STRING, v)


# --- 1. list, get, types ---------------------------------------------------------------


def test_list_get_and_types(client: Client):
    assert sorted(client.first.result.names) == DECLARED
    assert list(client.first.result.prefixes) == []

    values = client.get(*DECLARED)
    assert [value_of(v) for v in values] == [True, 10.0, "ground", ["joint1", "joint2"], 100]
    assert [v.type for v in values] == [
        ParameterType.PARAMETER_BOOL,
        ParameterType.PARAMETER_DOUBLE,
        ParameterType.PARAMETER_STRING,
        ParameterType.PARAMETER_STRING_ARRAY,
        ParameterType.PARAMETER_INTEGER,
    ]

    # Unknown name: NOT_SET in its own slot, the known one still answered.
    values = client.get("gain", "no_such_param")
    assert len(values) == 2
    assert value_of(values[0]) == 10.0
    assert values[1].type == ParameterType.PARAMETER_NOT_SET

    types = client.call(
        client.params.get_parameter_types(["gain", "rate_hz", "no_such_param"])
    ).types
    assert list(types) == [
        ParameterType.PARAMETER_DOUBLE,
        ParameterType.PARAMETER_INTEGER,
        ParameterType.PARAMETER_NOT_SET,
    ]


# --- 2. describe -----------------------------------------------------------------------


def test_describe_gives_descriptions_ranges_and_read_only(client: Client):
    names = ["gain", "rate_hz", "joints", "gravity_mode", "enabled", "no_such_param"]
    descs = client.call(client.params.describe_parameters(names)).descriptors
    assert [d.name for d in descs] == names
    for d in descs:
        print(
            f"[describe] {d.name}: type={d.type} read_only={d.read_only} "
            f"dynamic_typing={d.dynamic_typing} description={d.description!r} "
            f"constraints={d.additional_constraints!r} "
            f"fp_range={[(r.from_value, r.to_value, r.step) for r in d.floating_point_range]} "
            f"int_range={[(r.from_value, r.to_value, r.step) for r in d.integer_range]}"
        )
    gain, rate, joints, gravity, enabled, unknown = descs

    assert gain.type == ParameterType.PARAMETER_DOUBLE
    assert "gain" in gain.description.lower() and "N·m/rad" in gain.description
    assert "not implemented" not in gain.description
    assert not gain.read_only and not gain.dynamic_typing
    assert [(r.from_value, r.to_value, r.step) for r in gain.floating_point_range] == [
        (0.0, 1000.0, 0.0)
    ]
    assert list(gain.integer_range) == []

    assert rate.type == ParameterType.PARAMETER_INTEGER and rate.read_only
    assert "Hz" in rate.description
    assert [(r.from_value, r.to_value, r.step) for r in rate.integer_range] == [(1, 1000, 0)]

    assert joints.type == ParameterType.PARAMETER_STRING_ARRAY and joints.read_only

    assert gravity.type == ParameterType.PARAMETER_STRING and not gravity.read_only
    assert "ground" in gravity.additional_constraints
    assert "space" in gravity.additional_constraints

    assert enabled.type == ParameterType.PARAMETER_BOOL and not enabled.read_only
    assert enabled.description

    assert unknown.type == ParameterType.PARAMETER_NOT_SET
    assert unknown.description == "" and not unknown.read_only


# --- 3. valid sets ---------------------------------------------------------------------


def test_valid_set_reaches_logic_get_and_events(demo: Demo, client: Client):
    results = client.set(
        dbl("gain", 12.5),
        string("gravity_mode", "space"),
        Parameter("enabled", Parameter.Type.BOOL, False),
    )
    assert [(r.successful, r.reason) for r in results] == [(True, "")] * 3
    assert [demo.next_line() for _ in range(3)] == [
        "CHANGED gain=12.5",
        "CHANGED gravity_mode=space",
        "CHANGED enabled=false",
    ]
    assert [value_of(v) for v in client.get("gain", "gravity_mode", "enabled")] == [
        12.5,
        "space",
        False,
    ]

    ev = client.wait_events(
        lambda e: any(p.name == "gain" for p in e.changed_parameters)
    )
    (p,) = ev.changed_parameters
    assert p.value.type == ParameterType.PARAMETER_DOUBLE and p.value.double_value == 12.5
    assert ev.node == FQN and not ev.new_parameters and not ev.deleted_parameters
    assert ev.stamp.sec > 0
    client.wait_events(lambda e: any(p.name == "enabled" for p in e.changed_parameters))


# --- 4. invalid sets -------------------------------------------------------------------


INVALID = [
    (string("gravity_mode", "moon"), ["gravity_mode", "ground", "space", "moon"]),
    (dbl("gain", -1.0), ["gain", "-1.0", "range", "[0.0, 1000.0]"]),
    (dbl("gain", 1000.5), ["gain", "range"]),
    (Parameter("rate_hz", Parameter.Type.INTEGER, 50), ["rate_hz", "read-only"]),
    (
        Parameter("joints", Parameter.Type.STRING_ARRAY, ["a"]),
        ["joints", "read-only"],
    ),
    (string("gain", "high"), ["gain", "type", "double", "string"]),
    (Parameter("gain", Parameter.Type.INTEGER, 5), ["gain", "double", "integer"]),
    (Parameter("enabled", Parameter.Type.STRING, "yes"), ["enabled", "bool", "string"]),
    (dbl("no_such_param", 1.0), ["no_such_param", "not declared"]),
]


def test_invalid_sets_are_rejected_with_reason_and_change_nothing(
    demo: Demo, client: Client
):
    before = [value_of(v) for v in client.get(*DECLARED)]
    for param, words in INVALID:
        (result,) = client.set(param)
        assert not result.successful, param.name
        for w in words:
            assert w in result.reason, (param.name, param.value, result.reason)
        print(f"[reject] {param.name}={param.value!r}: {result.reason}")
    assert [value_of(v) for v in client.get(*DECLARED)] == before

    # Nothing reached the node's logic or /parameter_events: the next CHANGED line and the
    # first event are those of this valid set.
    assert demo.no_line() is None
    (ok,) = client.set(Parameter("enabled", Parameter.Type.BOOL, False))
    assert ok.successful
    assert demo.next_line() == "CHANGED enabled=false"
    ev = client.wait_events(lambda e: bool(e.changed_parameters))
    assert [p.name for p in ev.changed_parameters] == ["enabled"]
    assert all(p.name == "enabled" for e in client.events for p in e.changed_parameters)


# --- 5. per-parameter vs atomic --------------------------------------------------------


def test_set_parameters_judges_each_parameter(demo: Demo, client: Client):
    results = client.set(dbl("gain", 5.0), dbl("gain", -3.0), string("gravity_mode", "space"))
    assert [r.successful for r in results] == [True, False, True]
    assert "range" in results[1].reason
    assert demo.next_line() == "CHANGED gain=5.0"
    assert demo.next_line() == "CHANGED gravity_mode=space"
    assert [value_of(v) for v in client.get("gain", "gravity_mode")] == [5.0, "space"]


def test_set_atomically_is_all_or_nothing(demo: Demo, client: Client):
    result = client.set_atomically(dbl("gain", 20.0), string("gravity_mode", "moon"))
    assert not result.successful and "moon" in result.reason
    result = client.set_atomically(
        dbl("gain", 20.0), Parameter("rate_hz", Parameter.Type.INTEGER, 5)
    )
    assert not result.successful and "read-only" in result.reason
    assert [value_of(v) for v in client.get("gain", "gravity_mode", "rate_hz")] == [
        10.0,
        "ground",
        100,
    ]
    assert demo.no_line() is None

    result = client.set_atomically(dbl("gain", 20.0), string("gravity_mode", "space"))
    assert result.successful, result.reason
    assert [demo.next_line(), demo.next_line()] == [
        "CHANGED gain=20.0",
        "CHANGED gravity_mode=space",
    ]
    assert [value_of(v) for v in client.get("gain", "gravity_mode")] == [20.0, "space"]
    # One event for the whole transaction.
    ev = client.wait_events(lambda e: bool(e.changed_parameters))
    assert [p.name for p in ev.changed_parameters] == ["gain", "gravity_mode"]


# --- 6. start-up overrides -------------------------------------------------------------


def test_startup_overrides_apply_to_read_only_too(start_demo, rclpy_node, rclpy_context):
    start_demo("-p", "gain:=7.5", "-p", "rate_hz:=250", "-p", "joints:=[a, b, c]")
    c = Client(rclpy_node, rclpy_context)
    try:
        assert [value_of(v) for v in c.get("gain", "rate_hz", "joints")] == [
            7.5,
            250,
            ["a", "b", "c"],
        ]
        (r,) = c.set(Parameter("rate_hz", Parameter.Type.INTEGER, 100))
        assert not r.successful and "read-only" in r.reason
    finally:
        c.close()


@pytest.mark.parametrize(
    "override, words",
    [
        ("gain:=-5.0", ["gain", "-5.0", "outside the range [0.0, 1000.0]"]),
        ("gain:=-5", ["gain", "double", "integer"]),
        ("gravity_mode:=moon", ["gravity_mode", "moon"]),
        ("rate_hz:=0", ["rate_hz", "[1, 1000]"]),
        ("no_such_param:=1", ["no_such_param", "not declared"]),
    ],
)
def test_bad_override_refuses_to_start(start_demo, override: str, words: list[str]):
    demo = start_demo("-p", override, wait_ready=False)
    try:
        rc = demo.proc.wait(timeout=READY_TIMEOUT)
    except subprocess.TimeoutExpired:
        pytest.fail(f"param_demo -p {override} kept running")
    assert rc != 0
    time.sleep(0.1)  # let the pump threads drain
    err = "\n".join(demo.stderr_lines)
    assert "invalid start-up parameters" in err, err
    for w in words:
        assert w in err, err
    assert demo.no_line(0.1) is None  # never printed READY


# --- 7. shutdown -----------------------------------------------------------------------


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly(client: Client, demo: Demo, sig: int):
    t0 = time.monotonic()
    rc = demo.stop(sig)
    elapsed = time.monotonic() - t0
    assert rc == 0, (rc, demo.stderr_lines[-10:])
    assert elapsed < 5.0, elapsed
    print(f"[shutdown] {signal.Signals(sig).name}: exit 0 after {elapsed * 1e3:.0f} ms")
