"""Shared fixtures of the Python (rclpy) tests.

Run from the repo root after ``source launch_scripts/python_env.sh``:
``python -m pytest tests/python -q``.

Environment:
  FARC_TARGET_DIR   cargo target dir for the Rust helpers (default <repo>/target)
  FARC_GOLDEN_BIN   use this golden binary instead of building it with cargo
  FARC_DOMAIN_BASE  first ROS_DOMAIN_ID handed out (1..=101; default derived
                    from the pid so that parallel pytest runs rarely collide)
"""

from __future__ import annotations

import itertools
import os
import shutil
import subprocess
from pathlib import Path
from typing import Iterator

import pytest

REPO = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent

# Fast DDS computes its ports from the domain id; ids 1..=101 stay clear of
# the Linux ephemeral port range (ROS 2 docs). 0 is left to interactive use.
DOMAIN_MIN, DOMAIN_MAX = 1, 101
_DOMAIN_SPAN = DOMAIN_MAX - DOMAIN_MIN + 1


def _domain_base() -> int:
    raw = os.environ.get("FARC_DOMAIN_BASE")
    if raw is None:
        return DOMAIN_MIN + os.getpid() % _DOMAIN_SPAN
    base = int(raw)
    if not DOMAIN_MIN <= base <= DOMAIN_MAX:
        raise ValueError(f"FARC_DOMAIN_BASE={base} outside {DOMAIN_MIN}..={DOMAIN_MAX}")
    return base


_DOMAIN_BASE = _domain_base()
_domain_counter = itertools.count()


@pytest.fixture
def ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> int:
    """A ROS_DOMAIN_ID of this test's own (also exported to subprocesses).

    Successive tests get successive ids from FARC_DOMAIN_BASE, wrapping
    within 1..=101, so DDS traffic of one test never reaches another.
    """
    domain = DOMAIN_MIN + (_DOMAIN_BASE - DOMAIN_MIN + next(_domain_counter)) % _DOMAIN_SPAN
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    return domain


@pytest.fixture
def rclpy_context(ros_domain_id: int) -> Iterator["rclpy.context.Context"]:  # noqa: F821
    """An initialised rclpy context on the test's own domain, shut down after."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    try:
        yield ctx
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)


@pytest.fixture
def rclpy_node(rclpy_context, request) -> Iterator["rclpy.node.Node"]:  # noqa: F821
    """A node named after the test, in ``rclpy_context``."""
    import re

    import rclpy

    name = "pytest_" + re.sub(r"[^A-Za-z0-9_]", "_", request.node.name)[:60]
    node = rclpy.create_node(name, context=rclpy_context)
    try:
        yield node
    finally:
        node.destroy_node()


@pytest.fixture(scope="session")
def target_dir() -> Path:
    return Path(os.environ.get("FARC_TARGET_DIR", REPO / "target"))


@pytest.fixture(scope="session")
def golden_bin(target_dir: Path) -> Path:
    """The ``msgs`` example ``golden``, built (or found up to date) by cargo."""
    override = os.environ.get("FARC_GOLDEN_BIN")
    if override:
        return Path(override)
    binary = target_dir / "debug" / "examples" / "golden"
    cargo = shutil.which("cargo")
    if cargo is None:
        if binary.exists():
            return binary
        pytest.fail(f"cargo not on PATH and no prebuilt {binary}")
    env = dict(os.environ, CARGO_TARGET_DIR=str(target_dir))
    proc = subprocess.run(
        [cargo, "build", "--quiet", "-p", "msgs", "--example", "golden"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    if proc.returncode != 0:
        pytest.fail(f"cargo build of the golden example failed:\n{proc.stderr}")
    assert binary.exists(), binary
    return binary


# --- Node binaries (plant_sim, farc_controller) as subprocesses: tests/python/nodes.py ---


@pytest.fixture
def loopback_discovery(monkeypatch: pytest.MonkeyPatch) -> None:
    """ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST for rclpy and every node started after it.

    Request it before ``rclpy_context`` (``peer`` does), or with
    ``pytestmark = pytest.mark.usefixtures("loopback_discovery")``: rcl reads the
    variable at init.
    """
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)


def _node_target_dir() -> Path:
    return Path(os.environ.get("FARC_TARGET_DIR", REPO / "target"))


def pytest_collection_finish(session: pytest.Session) -> None:
    """Build the node binaries before the first test that needs them runs, so that a
    (re)build is not charged to that test's timeout. A failure is reported by
    ``node_bins`` in every test that uses it."""
    if any("node_bins" in getattr(item, "fixturenames", ()) for item in session.items):
        import nodes

        try:
            nodes.node_binaries(_node_target_dir())
        except RuntimeError:
            pass


@pytest.fixture(scope="session")
def node_bins() -> dict:
    """{"plant_sim": path, "farc_controller": path}, built once by cargo (release) into
    ``$FARC_TARGET_DIR`` (default ``<repo>/target``); ``$FARC_PLANT_BIN`` and
    ``$FARC_CONTROLLER_BIN`` override the paths (no build)."""
    import nodes

    try:
        return nodes.node_binaries(_node_target_dir())
    except RuntimeError as e:
        pytest.fail(str(e))


@pytest.fixture
def launch(node_bins, ros_domain_id: int, loopback_discovery, tmp_path: Path) -> Iterator["nodes.NodeLauncher"]:  # noqa: F821
    """Starts node binaries on the test's ROS_DOMAIN_ID; stops every one still running at
    teardown (SIGINT, SIGKILL after 5 s) and prints each node's exit code and log tail."""
    import nodes

    launcher = nodes.NodeLauncher(node_bins, tmp_path)
    try:
        yield launcher
    finally:
        for line in launcher.shutdown():
            print(line)


@pytest.fixture
def peer(loopback_discovery, rclpy_node, rclpy_context) -> Iterator["nodes.Peer"]:  # noqa: F821
    """``rclpy_node`` with its own executor and the helpers of ``nodes.Peer``."""
    import nodes

    p = nodes.Peer(rclpy_node, rclpy_context)
    try:
        yield p
    finally:
        p.close()
