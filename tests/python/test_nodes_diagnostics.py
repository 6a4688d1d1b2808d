"""The nodes' own measurements in ``/diagnostics``, read by rclpy as a monitoring tool would:

* both nodes report their memory: ``rss_kib`` (resident set) and ``heap_in_use_kib`` /
  ``heap_total_kib`` (the allocator's own count), integers with in-use <= total;
* the controller with its fixed-rate timer decomposes its overruns (``run_stall*``): the
  stalls by cause add up to ``run_stalls``, which never exceeds the overruns, and every
  time is a non-negative number; with ``trigger:=state`` there is no timer, and the keys
  say ``n/a`` instead of a number that would mean nothing;
* the controller's status begins with exactly the keys, in their order, that
  ``docs/diagnostics.md`` documents (the table ``farc_controller::diagnostics`` generates):
  the contract a Python reader relies on, checked from the reader's side;
* a healthy run with a ``/diagnostics`` subscriber (as ``ros2 topic echo /diagnostics``)
  logs no warning or error: RustDDS 0.15.1 warned "Message size = N" for every datagram
  over 1500 B, i.e. one line per discovery message and per controller status (~2.3 KB),
  which trains an operator to ignore warnings (``vendor/README.md``).
"""

from __future__ import annotations

import math
import re

import pytest

from nodes import REPO, kv

pytestmark = pytest.mark.usefixtures("loopback_discovery")

CAUSES = ("on_cpu", "runqueue", "blocked", "unscheduled")
# env_logger's level field: "[2026-12-17T06:17:25Z WARN  rustdds::network::udp_sender] ..."
WARN_OR_ERROR = re.compile(r"^\[\S+ (WARN|ERROR) ")


def documented_controller_keys() -> list[str]:
    """The keys of ``docs/diagnostics.md``'s table, in order."""
    text = (REPO / "docs" / "diagnostics.md").read_text()
    return re.findall(r"^\| `([a-z0-9_]+)` \|", text, flags=re.M)


def check_memory(d: dict[str, str]) -> None:
    rss, in_use, total = int(d["rss_kib"]), int(d["heap_in_use_kib"]), int(d["heap_total_kib"])
    assert 1_000 < rss < 1_000_000, d  # a node is MBs, not bytes or GBs
    assert 0 < in_use <= total, d


@pytest.mark.timeout(60)
def test_both_nodes_report_memory_and_the_controller_its_overruns(launch, peer):
    peer.watch_diagnostics()
    plant_node = launch.plant({"diagnostics_period": 0.1})
    ctrl_node = launch.controller({"diagnostics_period": 0.1})
    ctrl = kv(peer.wait_diagnostic("/farc_controller", lambda d: int(d["periods"]) > 500, 20, what="a controller status"))
    plant = kv(peer.wait_diagnostic("/plant_sim", lambda d: "rss_kib" in d, 20, what="a plant status"))
    check_memory(ctrl)
    check_memory(plant)
    stalls = int(ctrl["run_stalls"])
    assert stalls == sum(int(ctrl[f"run_stalls_{c}"]) for c in CAUSES), ctrl
    assert stalls <= int(ctrl["overruns"]), ctrl  # a stall skips one period or more
    for c in CAUSES:
        ms = float(ctrl[f"run_stall_{c}_ms"])
        assert math.isfinite(ms) and ms >= 0.0, ctrl
    late = float(ctrl["run_stall_max_late_us"])
    assert late >= 0.0 and (stalls > 0 or late == 0.0), ctrl
    assert not any(k.startswith("run_stall") for k in plant), plant
    for node in (plant_node, ctrl_node):
        noise = [ln for ln in node.log().splitlines() if WARN_OR_ERROR.search(ln)]
        assert not noise, f"{node.kind} logged {len(noise)} warnings/errors in a healthy run: {noise[:5]}"


@pytest.mark.timeout(60)
def test_state_triggered_controller_says_na_for_the_timer_decomposition(launch, peer):
    peer.watch_diagnostics()
    launch.controller({"diagnostics_period": 0.1, "trigger": "state"}, remaps={"__node": "farc_state"})
    d = kv(peer.wait_diagnostic("/farc_state", lambda d: "run_stalls" in d, 20, what="a state-triggered status"))
    assert d["run_stalls"] == "n/a", d
    assert all(d[f"run_stalls_{c}"] == d[f"run_stall_{c}_ms"] == "n/a" for c in CAUSES), d
    check_memory(d)


@pytest.mark.timeout(60)
def test_nodes_outside_a_ros_environment_log_no_warning(launch, peer):
    """As a user starts them without sourcing ROS (no ``ROS_DISTRO``) and without
    ``RUST_LOG`` (the nodes' default filter): ready, no WARN or ERROR line, and the node
    says which distribution it speaks."""
    peer.watch_diagnostics()
    bare = {"ROS_DISTRO": None, "RUST_LOG": None}
    nodes_ = [launch.plant(env=bare), launch.controller(env=bare)]
    peer.wait_diagnostic("/farc_controller", lambda d: int(d["periods"]) > 500, 20, what="a controller status")
    for node in nodes_:
        log = node.log()
        assert "ROS_DISTRO is not set (no ROS environment sourced; none is needed): speaking ROS 2 kilted" in log, log[:2000]
        noise = [ln for ln in log.splitlines() if WARN_OR_ERROR.search(ln)]
        assert not noise, f"{node.kind} logged {len(noise)} warnings/errors: {noise[:5]}"


@pytest.mark.timeout(60)
def test_controller_status_begins_with_the_documented_keys_in_their_order(launch, peer):
    documented = documented_controller_keys()
    assert len(documented) > 50 and "publish_failures" in documented, documented
    peer.watch_diagnostics()
    launch.controller({"diagnostics_period": 0.1})
    status = peer.wait_diagnostic("/farc_controller", lambda d: int(d["periods"]) > 100, 20, what="a controller status")
    keys = [v.key for v in status.values]
    assert keys[: len(documented)] == documented, (keys, documented)
    # After them only the shell's groups: the input stream, write failures, memory.
    rest = keys[len(documented) :]
    assert rest and all(k.startswith(("state_", "write_failure", "rss_kib", "heap_")) for k in rest), rest
