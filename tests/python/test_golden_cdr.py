"""Golden CDR test: msgs' bytes against rclpy's ``serialize_message``.

Invariant: for every case of ``msgs/examples/golden/cases.rs`` (mirrored in
``golden_cases.py``)

1. every byte rclpy writes equals ours at the same offset, and every byte
   rclpy does not write (CDR padding, trailing slack) is zero in ours or lies
   past our end — i.e. with its unwritten bytes set to zero, rclpy's buffer
   is exactly ``ours + b"\\0" * slack``;
2. rclpy's ``deserialize_message`` of our bytes gives the case's message;
3. ``msgs::from_cdr`` of rclpy's bytes (with their real, uninitialised
   padding and slack) gives the case's value;
4. our ROS type name of each case is the one of rclpy's class.

Why the fill bytes: rmw_fastrtps leaves padding bytes uninitialised and
returns a buffer sized by its estimate, which is up to several bytes longer
than the data (it counts 8-byte alignment before every ``float64[]``, even
empty ones). The serialization runs in two subprocesses with glibc's
``MALLOC_PERTURB_`` (and its thread cache off, which would bypass it), so
that the buffers rmw gets are filled with 0x55 in one run and 0xAA in the
other; the bytes that differ between the runs are exactly the ones rmw did
not write.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

# No importorskip: without rclpy this file must fail, not skip.
import rclpy  # noqa: F401
from rclpy.serialization import deserialize_message, serialize_message

from golden_cases import CASES, ros_type_name

HERE = Path(__file__).resolve().parent
CDR_LE_HEADER = bytes([0x00, 0x01, 0x00, 0x00])
FILLS = (0x55, 0xAA)


@pytest.fixture(scope="session")
def ours(golden_bin: Path) -> dict[str, tuple[str, bytes]]:
    """case -> (ROS type name, our CDR bytes), from ``golden encode``."""
    proc = subprocess.run(
        [str(golden_bin), "encode"], capture_output=True, text=True, timeout=60, check=True
    )
    out = {}
    for line in proc.stdout.splitlines():
        row = json.loads(line)
        out[row["case"]] = (row["type"], bytes.fromhex(row["hex"]))
    return out


def _rclpy_dump(fill: int) -> dict[str, bytes]:
    # glibc fills each block malloc returns with MALLOC_PERTURB_ ^ 0xFF (and
    # each freed block with MALLOC_PERTURB_), but not blocks recycled through
    # its per-thread cache: turn that off.
    env = dict(
        os.environ,
        MALLOC_PERTURB_=str(fill ^ 0xFF),
        GLIBC_TUNABLES="glibc.malloc.tcache_count=0",
    )
    proc = subprocess.run(
        [sys.executable, str(HERE / "rclpy_serialize_cases.py")],
        cwd=HERE,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return {case: bytes.fromhex(h) for case, h in json.loads(proc.stdout).items()}


@pytest.fixture(scope="session")
def rclpy_filled() -> dict[int, dict[str, bytes]]:
    """fill byte -> case -> rclpy's bytes with unwritten bytes = fill."""
    runs = {fill: _rclpy_dump(fill) for fill in FILLS}
    # The method only works if the fill reaches rmw's buffer: some case must
    # have padding that differs between the runs (header_base_link has two
    # bytes after its 10-byte frame_id).
    differing = [c for c in CASES if runs[0x55][c] != runs[0xAA][c]]
    assert differing, "MALLOC_PERTURB_ had no effect on rclpy's buffers (not glibc?)"
    return runs


def _hexdiff(want: bytes, got: bytes) -> str:
    first = next((i for i, (a, b) in enumerate(zip(want, got)) if a != b), min(len(want), len(got)))
    lo = max(0, first - 8)
    return (
        f"first difference at offset {first} (len ours {len(want)}, rclpy {len(got)})\n"
        f"  ours  [{lo}:]: {want[lo:first + 16].hex(' ')}\n"
        f"  rclpy [{lo}:]: {got[lo:first + 16].hex(' ')}"
    )


def test_rust_and_python_have_the_same_cases_and_type_names(ours):
    assert sorted(ours) == sorted(CASES)
    for case, (type_name, _) in ours.items():
        assert type_name == ros_type_name(type(CASES[case]())), case


@pytest.mark.parametrize("case", list(CASES))
def test_our_bytes_equal_rclpy(case, ours, rclpy_filled):
    mine = ours[case][1]
    a, b = (rclpy_filled[fill][case] for fill in FILLS)
    assert len(a) == len(b)
    unwritten = {i for i in range(len(a)) if a[i] != b[i]}
    # Unwritten bytes hold a fill (0x55/0xAA, swapped if freed before).
    assert all(a[i] ^ b[i] == 0xFF and a[i] in (0x55, 0xAA) for i in unwritten)
    zeroed = bytes(0 if i in unwritten else a[i] for i in range(len(a)))

    assert mine[:4] == CDR_LE_HEADER
    assert zeroed[:4] == CDR_LE_HEADER
    assert len(zeroed) >= len(mine), _hexdiff(mine, zeroed)
    assert zeroed[: len(mine)] == mine, _hexdiff(mine, zeroed)
    slack = set(range(len(mine), len(zeroed)))
    assert slack <= unwritten, f"rclpy wrote data past our end at {sorted(slack - unwritten)}"

    # The same in this process, with whatever garbage the allocator leaves.
    live = serialize_message(CASES[case]())
    assert len(live) == len(a)
    written = [i for i in range(len(live)) if i not in unwritten]
    assert [live[i] for i in written] == [a[i] for i in written]


@pytest.mark.parametrize("case", list(CASES))
def test_rclpy_decodes_our_bytes(case, ours):
    want = CASES[case]()
    got = deserialize_message(ours[case][1], type(want))
    assert got == want


def test_rust_decodes_rclpy_bytes(golden_bin, rclpy_filled):
    lines = []
    for case, make in CASES.items():
        lines.append(f"{case} {serialize_message(make()).hex()}")  # real garbage padding
        lines.append(f"{case} {rclpy_filled[0xAA][case].hex()}")  # padding and slack 0xAA
    proc = subprocess.run(
        [str(golden_bin), "decode"],
        input="\n".join(lines) + "\n",
        capture_output=True,
        text=True,
        timeout=60,
    )
    results = [json.loads(line) for line in proc.stdout.splitlines()]
    failures = [r for r in results if not r["ok"]]
    assert not failures, json.dumps(failures, ensure_ascii=False, indent=1)
    assert len(results) == len(lines), proc.stderr
    assert proc.returncode == 0, proc.stderr
