"""``launch_scripts/isolate.sh``, which the demo and the venv's install check use to run
DDS participants: inside a loopback-only namespace when one can be made, else as they
are with a warning; never silently on the real network. Only ``sh``/``ip`` run here, no
DDS participant."""

import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ISOLATE = REPO / "launch_scripts" / "isolate.sh"

# What the command sees: whether it is in a FARC namespace, its discovery range, its
# network namespace, and how many interfaces besides loopback exist.
PROBE = 'echo "netns=${FARC_NETNS:-0} range=$ROS_AUTOMATIC_DISCOVERY_RANGE ns=$(readlink /proc/self/ns/net)"; ip -o link show | grep -vc " lo:" || true'


def run_isolated(env_changes: dict[str, str | None], path_prefix: Path | None = None):
    env = dict(os.environ)
    for k, v in env_changes.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    if path_prefix is not None:
        env["PATH"] = f"{path_prefix}:{env['PATH']}"
    return subprocess.run(
        ["bash", "-c", f'source "{ISOLATE}"; farc_isolated sh -c \'{PROBE}\''],
        env=env,
        capture_output=True,
        text=True,
        timeout=20,
        check=True,
    )


OWN_NS = "ns=" + os.readlink("/proc/self/ns/net")


def test_a_command_outside_any_namespace_runs_in_a_new_loopback_only_one():
    r = run_isolated({"FARC_NETNS": None, "FARC_NO_NETNS": None})
    lines = r.stdout.split()
    assert "netns=1" in lines and "range=LOCALHOST" in lines, r.stdout
    assert OWN_NS not in lines, f"not a new namespace: {r.stdout}"
    assert lines[-1] == "0", f"interfaces besides loopback: {r.stdout}"
    assert "WARNING" not in r.stderr, r.stderr


def test_without_namespaces_it_warns_and_still_sets_localhost(tmp_path):
    shim = tmp_path / "bin"
    shim.mkdir()
    fake = shim / "unshare"
    fake.write_text("#!/bin/sh\necho 'unshare: unshare failed: Operation not permitted' >&2\nexit 1\n")
    fake.chmod(0o755)
    r = run_isolated({"FARC_NETNS": None, "FARC_NO_NETNS": None}, path_prefix=shim)
    assert "WARNING: cannot create a network namespace" in r.stderr, r.stderr
    assert "range=LOCALHOST" in r.stdout and OWN_NS in r.stdout.split(), r.stdout


def test_inside_a_farc_namespace_it_does_not_nest_another():
    r = run_isolated({"FARC_NETNS": "1"})
    assert OWN_NS in r.stdout.split() and "WARNING" not in r.stderr, (r.stdout, r.stderr)
