"""Start and stop the project's node binaries (``plant_sim``, ``farc_controller``) from
tests, and the rclpy side that talks to them.

Process side
------------
* :func:`node_binaries` builds both binaries once (``cargo build --release``) into
  ``$FARC_TARGET_DIR`` (default ``<repo>/target``), or takes ``$FARC_PLANT_BIN`` /
  ``$FARC_CONTROLLER_BIN``.
* :class:`NodeProcess` is one running binary: started with the caller's
  ``ROS_DOMAIN_ID`` (from the environment), ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
  ``-p k:=v`` parameters, ``--params-file`` files, ``-r`` remaps and extra arguments;
  stdout and stderr go to one log file. :meth:`NodeProcess.stop` sends a signal
  (SIGINT by default), waits, then SIGKILLs after a timeout.
* :class:`NodeLauncher` starts any number of them for one test and stops every one
  still running at teardown (the ``launch`` fixture in ``conftest.py``).

rclpy side
----------
* :class:`Peer` wraps an rclpy node with its own executor: recording subscriptions
  (:class:`Recorder`), spinning for a time or until a condition holds, publishing from a
  background thread at a fixed rate (:class:`PeriodicPublisher`), and the latest
  ``/diagnostics`` status of each node.
* :class:`ParamClient` wraps rclpy's ``AsyncParameterClient`` with blocking calls.

Nothing here asserts on node behaviour; the tests do.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

REPO = Path(__file__).resolve().parents[2]

PLANT = "plant_sim"
CONTROLLER = "farc_controller"
BINARIES = (PLANT, CONTROLLER)

#: Log filter handed to the nodes unless ``RUST_LOG`` is already set: our crates at info
#: (start-up line, parameter changes, dropped inputs), the DDS stack at warnings only.
DEFAULT_RUST_LOG = "warn,farc_controller=info,plant_sim=info,ros_node=info"

#: The line each node logs once its publishers, subscriptions and parameter services exist.
READY_PATTERNS = {
    PLANT: re.compile(r"INFO\s+plant_sim\] /\S+: \d+ joints"),
    CONTROLLER: re.compile(r"INFO\s+farc_controller\] /\S+: \d+ joints"),
}

# Topics (msgs/src/topics.rs).
JOINT_STATES = "/joint_states"
COMMANDS = "/effort_controller/commands"
REFERENCE = "/farc_controller/reference"
TRACKING_ERROR = "/farc_controller/tracking_error"
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"
BASE_ODOMETRY = "/plant_sim/base_odometry"
END_EFFECTOR = "/plant_sim/end_effector"

#: Controller parameters for every closed loop with plant_sim: a real actuator's limit, the
#: controller's default (``farc_controller::defaults::TORQUE_LIMIT_NM``), spelled out so that
#: a test's loop keeps it if the default changes. Unlimited (0, the paper's setting) a large
#: tracking error (a restart, or late control periods on a loaded machine) can make the FARC
#: torque explode (seen: 1e4..1e100 N m) and the simulation diverge for good.
LIMITED = {"torque_limit": [200.0, 200.0]}

#: No torque limit (the paper's setting), where a test checks the law's exact output.
UNLIMITED = {"torque_limit": [0.0, 0.0]}

#: Controller parameters when rclpy is the hardware driver and staleness is not under
#: test: a publisher thread starved for > 50 ms (the default ``state_timeout``) on a loaded
#: machine must not turn the torque under test into zero.
STEADY = {"state_timeout": 2.0, **UNLIMITED}


# ---------------------------------------------------------------------------------------
# Building the binaries
# ---------------------------------------------------------------------------------------

_built: dict[str, Path] | None = None
_build_error: str | None = None


def node_binaries(target_dir: Path) -> dict[str, Path]:
    """Paths of both node binaries, built (or found up to date) by cargo once a session.

    ``$FARC_PLANT_BIN`` / ``$FARC_CONTROLLER_BIN`` override either path (no build then).
    Without cargo on PATH, existing binaries under ``target_dir/release`` are used.
    """
    global _built, _build_error
    if _built is not None:
        return _built
    if _build_error is not None:
        raise RuntimeError(_build_error)
    overrides = {PLANT: os.environ.get("FARC_PLANT_BIN"), CONTROLLER: os.environ.get("FARC_CONTROLLER_BIN")}
    paths = {b: Path(overrides[b]) if overrides[b] else target_dir / "release" / b for b in BINARIES}
    if not all(overrides.values()):
        cargo = shutil.which("cargo")
        if cargo is not None:
            cmd = [cargo, "build", "--quiet", "--release"]
            for b in BINARIES:
                cmd += ["-p", b, "--bin", b]
            proc = subprocess.run(
                cmd,
                cwd=REPO,
                env=dict(os.environ, CARGO_TARGET_DIR=str(target_dir)),
                capture_output=True,
                text=True,
                timeout=900,
            )
            if proc.returncode != 0:
                _build_error = f"cargo build of the node binaries failed:\n{proc.stderr}"
                raise RuntimeError(_build_error)
    for b, p in paths.items():
        if not p.exists():
            raise RuntimeError(f"no {b} binary at {p}")
    _built = paths
    return paths


# ---------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------


def param_text(value: Any) -> str:
    """``value`` as rcl's YAML parameter syntax types it (``-p name:=<this>``).

    bool -> ``true``/``false``; int -> ``3``; float -> always with a ``.`` or exponent
    (``3.0``, not ``3``, which would be an integer); str -> as is (the caller quotes if
    it must stay a string, e.g. ``"'true'"``); list/tuple -> ``[a, b]``.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        text = repr(value)
        return text if any(c in text for c in ".eE") else text + ".0"
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(param_text(v) for v in value) + "]"
    raise TypeError(f"no parameter syntax for {value!r}")


def ros_args(
    params: Mapping[str, Any] | None = None,
    params_files: Iterable[str | Path] = (),
    remaps: Mapping[str, str] | Iterable[tuple[str, str]] | None = None,
    extra: Sequence[str] = (),
) -> list[str]:
    """A ``--ros-args`` section: ``-p`` per parameter, ``--params-file`` per file, ``-r`` per
    remap, then ``extra`` verbatim. Empty list if there is nothing to pass."""
    out: list[str] = []
    for f in params_files:
        out += ["--params-file", str(f)]
    for k, v in (params or {}).items():
        out += ["-p", f"{k}:={param_text(v)}"]
    pairs = remaps.items() if isinstance(remaps, Mapping) else (remaps or [])
    for a, b in pairs:
        out += ["-r", f"{a}:={b}"]
    out += list(extra)
    return ["--ros-args", *out] if out else []


# ---------------------------------------------------------------------------------------
# A node process
# ---------------------------------------------------------------------------------------


class NodeProcess:
    """One node binary running as a subprocess, its stdout+stderr in ``log_path``."""

    def __init__(self, kind: str, binary: Path, argv: list[str], env: dict[str, str], log_path: Path):
        self.kind = kind
        self.argv = [str(binary), *argv]
        self.log_path = log_path
        self._log = open(log_path, "wb")
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            self.argv,
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,  # a Ctrl-C in the terminal does not reach it
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    def running(self) -> bool:
        return self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def log(self) -> str:
        """Everything the node wrote so far."""
        try:
            return self.log_path.read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def log_tail(self, lines: int = 30) -> str:
        return "\n".join(self.log().splitlines()[-lines:])

    def wait_for_log(self, pattern: str | re.Pattern, timeout: float = 20.0) -> re.Match:
        """Wait until the log matches ``pattern``; raise if the node exits or time runs out."""
        rx = re.compile(pattern) if isinstance(pattern, str) else pattern
        end = time.monotonic() + timeout
        while True:
            m = rx.search(self.log())
            if m:
                return m
            if not self.running():
                raise RuntimeError(
                    f"{self.kind} exited ({self.returncode}) before logging {rx.pattern!r}:\n{self.log_tail()}"
                )
            if time.monotonic() > end:
                raise TimeoutError(f"{self.kind} did not log {rx.pattern!r} within {timeout} s:\n{self.log_tail()}")
            time.sleep(0.02)

    def wait_ready(self, timeout: float = 20.0) -> None:
        """Wait for the node's start-up line (endpoints and parameter services created)."""
        self.wait_for_log(READY_PATTERNS[self.kind], timeout)

    def wait_exit(self, timeout: float) -> int:
        """Wait for the process to end; its exit code (raises ``subprocess.TimeoutExpired``)."""
        return self.proc.wait(timeout=timeout)

    def send_signal(self, sig: int) -> None:
        if self.running():
            self.proc.send_signal(sig)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 5.0) -> tuple[int, float]:
        """Send ``sig``, wait up to ``timeout`` s, then SIGKILL. Returns (exit code, seconds
        from the signal to the exit). Exit code is negative (``-9``) if it had to be killed."""
        t0 = time.monotonic()
        if self.running():
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5.0)
        took = time.monotonic() - t0
        self._log.close()
        return self.proc.returncode, took

    def kill(self) -> int:
        """SIGKILL (no clean exit: the node stays in the DDS graph until its lease ends)."""
        if self.running():
            self.proc.kill()
        rc = self.proc.wait(timeout=5.0)
        self._log.close()
        return rc


class NodeLauncher:
    """Starts node binaries for one test; :meth:`shutdown` stops every one still running.

    ``env`` is the base environment (normally ``os.environ`` after the test's
    ``ROS_DOMAIN_ID`` was set); ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and
    ``RUST_LOG`` are added.
    """

    def __init__(self, binaries: Mapping[str, Path], log_dir: Path, env: Mapping[str, str] | None = None):
        self.binaries = dict(binaries)
        self.log_dir = log_dir
        self.base_env = dict(os.environ if env is None else env)
        self.base_env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.base_env.pop("ROS_LOCALHOST_ONLY", None)
        self.base_env.setdefault("RUST_LOG", DEFAULT_RUST_LOG)
        self.started: list[NodeProcess] = []
        self._count = 0

    def start(
        self,
        kind: str,
        params: Mapping[str, Any] | None = None,
        *,
        params_files: Iterable[str | Path] = (),
        remaps: Mapping[str, str] | Iterable[tuple[str, str]] | None = None,
        extra: Sequence[str] = (),
        argv: Sequence[str] | None = None,
        env: Mapping[str, str | None] | None = None,
        wait_ready: bool = True,
        ready_timeout: float = 20.0,
    ) -> NodeProcess:
        """Start ``kind`` (``plant_sim`` or ``farc_controller``).

        The command line is ``argv`` verbatim if given, else :func:`ros_args` of the rest.
        ``env`` entries override the launcher's environment (``None`` unsets one). With ``wait_ready`` the call
        returns once the node logged its start-up line.
        """
        self._count += 1
        args = list(argv) if argv is not None else ros_args(params, params_files, remaps, extra)
        full_env = dict(self.base_env)
        for k, v in (env or {}).items():  # None: unset it
            if v is None:
                full_env.pop(k, None)
            else:
                full_env[k] = v
        log_path = self.log_dir / f"{self._count:02d}_{kind}.log"
        node = NodeProcess(kind, self.binaries[kind], args, full_env, log_path)
        self.started.append(node)
        if wait_ready:
            node.wait_ready(ready_timeout)
        return node

    def plant(self, params: Mapping[str, Any] | None = None, **kw) -> NodeProcess:
        return self.start(PLANT, params, **kw)

    def controller(self, params: Mapping[str, Any] | None = None, **kw) -> NodeProcess:
        return self.start(CONTROLLER, params, **kw)

    def run_to_exit(self, kind: str, timeout: float = 20.0, **kw) -> tuple[int, str]:
        """Start ``kind`` without waiting for readiness, wait for it to exit by itself;
        (exit code, log). SIGKILLs it and raises if it is still running after ``timeout``."""
        node = self.start(kind, wait_ready=False, **kw)
        try:
            rc = node.wait_exit(timeout)
        except subprocess.TimeoutExpired:
            node.kill()
            raise AssertionError(f"{kind} {node.argv[1:]} still running after {timeout} s:\n{node.log_tail()}")
        return rc, node.log()

    def shutdown(self, timeout: float = 5.0) -> list[str]:
        """Stop every node still running (SIGINT, SIGKILL after ``timeout``). Returns a
        short report per node (exit code and log tail) for the test's captured output."""
        report = []
        for node in self.started:
            was_running = node.running()
            rc, _ = node.stop(signal.SIGINT, timeout)
            report.append(
                f"--- {node.kind} {' '.join(node.argv[1:])}: exit {rc}"
                f"{' (stopped at teardown)' if was_running else ''}\n{node.log_tail(15)}"
            )
        return report


# ---------------------------------------------------------------------------------------
# rclpy side
# ---------------------------------------------------------------------------------------


@dataclass
class Recorder:
    """Messages of one subscription with their receive times (``time.monotonic()``)."""

    topic: str
    times: list[float] = field(default_factory=list)
    msgs: list[Any] = field(default_factory=list)
    subscription: Any = None

    def __call__(self, msg) -> None:
        self.times.append(time.monotonic())
        self.msgs.append(msg)

    def __len__(self) -> int:
        return len(self.msgs)

    def clear(self) -> None:
        self.times.clear()
        self.msgs.clear()

    def since(self, t: float) -> list[Any]:
        """Messages received at or after monotonic time ``t``."""
        return [m for ti, m in zip(self.times, self.msgs) if ti >= t]

    def between(self, t0: float, t1: float) -> list[Any]:
        return [m for ti, m in zip(self.times, self.msgs) if t0 <= ti < t1]

    def count_since(self, t: float) -> int:
        return sum(1 for ti in self.times if ti >= t)

    @property
    def last(self):
        return self.msgs[-1] if self.msgs else None


class PeriodicPublisher:
    """Publishes ``make()`` on ``publisher`` at ``rate_hz`` from a background thread (rcl
    publishing is thread-safe; the executor keeps spinning in the test's thread).
    ``make`` returns the message or None (skip this period)."""

    def __init__(self, publisher, make: Callable[[], Any], rate_hz: float):
        self.publisher = publisher
        self.make = make
        self.period = 1.0 / rate_hz
        self.count = 0
        #: ``time.monotonic()`` right after the latest publish (None before the first).
        self.last_time: float | None = None
        self.errors: list[BaseException] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                msg = self.make()
                if msg is not None:
                    self.publisher.publish(msg)
                    self.count += 1
                    self.last_time = time.monotonic()
            except BaseException as e:  # noqa: BLE001 - reported by stop()
                self.errors.append(e)
                return
            next_t += self.period
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_t = time.monotonic()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        if self.errors:
            raise self.errors[0]


def kv(status) -> dict[str, str]:
    """The key-values of a diagnostic_msgs/DiagnosticStatus as a dict."""
    return {v.key: v.value for v in status.values}


class Peer:
    """An rclpy node with its own single-threaded executor and blocking helpers."""

    def __init__(self, node, context):
        from rclpy.executors import SingleThreadedExecutor

        self.node = node
        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self.publishers: list[PeriodicPublisher] = []
        self._diag: Recorder | None = None

    # -- spinning ------------------------------------------------------------------------

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(0.05, left))

    def spin_until(self, pred: Callable[[], Any], timeout: float, what: str = "condition") -> Any:
        """Spin until ``pred()`` is truthy; return its value. Raises AssertionError naming
        ``what`` on timeout."""
        end = time.monotonic() + timeout
        while True:
            v = pred()
            if v:
                return v
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.02)

    def call(self, future, timeout: float = 10.0):
        """Spin until ``future`` completes; its result."""
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        if not future.done():
            raise AssertionError(f"no answer within {timeout} s")
        return future.result()

    # -- topics --------------------------------------------------------------------------

    def record(self, msg_type, topic: str, qos=10) -> Recorder:
        rec = Recorder(topic)
        rec.subscription = self.node.create_subscription(msg_type, topic, rec, qos)
        return rec

    def unrecord(self, rec: Recorder) -> None:
        if rec.subscription is not None:
            self.node.destroy_subscription(rec.subscription)
            rec.subscription = None

    def publisher(self, msg_type, topic: str, qos=10):
        return self.node.create_publisher(msg_type, topic, qos)

    def publish_periodically(self, publisher, make: Callable[[], Any], rate_hz: float) -> PeriodicPublisher:
        p = PeriodicPublisher(publisher, make, rate_hz)
        self.publishers.append(p)
        return p

    def wait_for_subscriber(self, publisher, timeout: float = 10.0, count: int = 1) -> None:
        """Spin until ``publisher`` has matched ``count`` subscriptions."""
        self.spin_until(lambda: publisher.get_subscription_count() >= count, timeout, f"a subscriber on {publisher.topic_name}")

    def wait_for_publisher(self, topic: str, timeout: float = 10.0, count: int = 1) -> None:
        self.spin_until(lambda: self.node.count_publishers(topic) >= count, timeout, f"a publisher on {topic}")

    # -- diagnostics ---------------------------------------------------------------------

    def watch_diagnostics(self) -> Recorder:
        from diagnostic_msgs.msg import DiagnosticArray

        if self._diag is None:
            self._diag = self.record(DiagnosticArray, DIAGNOSTICS, 50)
        return self._diag

    def diagnostics(self, node_fqn: str, since: float = 0.0) -> list[tuple[float, Any]]:
        """(receive time, DiagnosticStatus) of the node whose hardware_id is ``node_fqn``."""
        rec = self.watch_diagnostics()
        out = []
        for t, arr in zip(rec.times, rec.msgs):
            if t < since:
                continue
            for st in arr.status:
                if st.hardware_id == node_fqn:
                    out.append((t, st))
        return out

    def wait_diagnostic(
        self, node_fqn: str, pred: Callable[[dict[str, str]], bool], timeout: float, since: float = 0.0, what: str = ""
    ):
        """Spin until a status of ``node_fqn`` received after ``since`` satisfies
        ``pred(key_values)``; return that status."""

        def find():
            for _, st in self.diagnostics(node_fqn, since):
                if pred(kv(st)):
                    return st
            return None

        try:
            return self.spin_until(find, timeout, what or f"a matching /diagnostics status of {node_fqn}")
        except AssertionError as e:
            seen = [kv(st) for _, st in self.diagnostics(node_fqn, since)[-2:]]
            raise AssertionError(f"{e}; last statuses: {seen}") from None

    def close(self) -> None:
        for p in self.publishers:
            p._stop.set()
        for p in self.publishers:
            p._thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=1.0)


class ParamClient:
    """rclpy's AsyncParameterClient for ``remote`` (a node name or fully qualified name),
    with blocking calls spun on ``peer``'s executor."""

    def __init__(self, peer: Peer, remote: str, service_timeout: float = 20.0):
        from rclpy.parameter_client import AsyncParameterClient

        self.peer = peer
        self.remote = remote
        self.client = AsyncParameterClient(peer.node, remote)
        t0 = time.monotonic()
        if not self.client.wait_for_services(timeout_sec=service_timeout):
            raise AssertionError(f"parameter services of {remote} not found within {service_timeout} s")
        self.discovery_s = time.monotonic() - t0
        # Fast DDS: the first reply to a fresh client lags ~3 s unless it spins a little.
        peer.spin_for(0.25)

    def _read(self, request: Callable[[], Any]):
        """A read-only request (list, get, describe), asked once more if no answer comes in
        10 s. Beside parallel builds one `get_parameters` got no answer at all (2026-12-22,
        `test_namespace`, after `wait_for_services` had found the services): most likely
        the reply was written before the node's reply writer had matched this client's
        reply reader, and a volatile writer does not resend to a reader matched later
        (rmw_fastrtps waits for that match; ros2-client's `Server` does not expose its
        writer to do so). Not located further. Each retry is printed, so a run shows it;
        `set` is never repeated."""
        try:
            return self.peer.call(request())
        except AssertionError as e:
            print(f"[param] {self.remote}: {e}; asking once more (a lost reply)")
            return self.peer.call(request())

    def list(self) -> list[str]:
        return list(self._read(self.client.list_parameters).result.names)

    def get(self, *names: str) -> list[Any]:
        """Python values (None for NOT_SET)."""
        from rclpy.parameter import parameter_value_to_python

        values = self._read(lambda: self.client.get_parameters(list(names))).values
        return [parameter_value_to_python(v) for v in values]

    def get1(self, name: str) -> Any:
        return self.get(name)[0]

    def describe(self, *names: str) -> list[Any]:
        return list(self._read(lambda: self.client.describe_parameters(list(names))).descriptors)

    def set(self, name: str, value: Any, type_: Any = None):
        """Set one parameter; its ``SetParametersResult``. The type follows the Python
        value unless ``type_`` (an ``rclpy.parameter.Parameter.Type``) is given."""
        from rclpy.parameter import Parameter

        p = Parameter(name, type_, value) if type_ is not None else Parameter(name, value=value)
        return self.peer.call(self.client.set_parameters([p])).results[0]
