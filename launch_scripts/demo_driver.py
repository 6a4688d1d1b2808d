"""Drive the main demo as a ROS 2 user would, with rclpy: watch the tracking on the ground,
switch the plant to orbit through its parameter service, watch again, print a summary.

Run by launch_scripts/demo.sh (which starts the nodes); usable alone against running nodes:
    python launch_scripts/demo_driver.py --ground 10 --space 10
    python launch_scripts/demo_driver.py --record out/demo/bag            # also record a bag
    python launch_scripts/demo_driver.py --record out/demo/bag_db --storage sqlite3

With --record DIR the run is recorded by launch_scripts/record.py (every topic of the
project and /parameter_events, MCAP unless --storage sqlite3): started first, the phases
begin once it has subscribed, stopped (SIGINT, the bag closed) after the last phase.
"""

from __future__ import annotations

import argparse
import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState

LINKS = (1.0, 1.0)  # Table 1: a + b per link (m)


def fk(q):
    x = y = phi = 0.0
    for length, qi in zip(LINKS, q):
        phi += qi
        x += length * math.cos(phi)
        y += length * math.sin(phi)
    return x, y


class Phase:
    def __init__(self, name: str):
        self.name = name
        self.t_start = time.monotonic()
        self.samples: list[tuple[float, list[float], float]] = []  # (t, e, task error)

    def add(self, e: list[float], q_ref: list[float]):
        q = [r - ei for r, ei in zip(q_ref, e)]
        (xr, yr), (x, y) = fk(q_ref), fk(q)
        self.samples.append((time.monotonic() - self.t_start, e, math.hypot(xr - x, yr - y)))

    def stats(self, skip: float):
        s = [x for x in self.samples if x[0] >= skip]
        if not s:
            return None
        n = len(s)
        joints = len(s[0][1])
        return {
            "n": n,
            "task_rms": math.sqrt(sum(x[2] ** 2 for x in s) / n),
            "task_max": max(x[2] for x in s),
            "joint_rms": [math.sqrt(sum(x[1][j] ** 2 for x in s) / n) for j in range(joints)],
            "joint_max": [max(abs(x[1][j]) for x in s) for j in range(joints)],
        }


class Driver(Node):
    def __init__(self, plant: str, controller: str):
        super().__init__("farc_demo_driver")
        self.phase: Phase | None = None
        self.pending_ref: dict[tuple[int, int], list[float]] = {}
        self.pending_err: dict[tuple[int, int], list[float]] = {}
        self.joint_states = 0
        self.base_pose = None
        self.diag: dict[str, dict[str, str]] = {}
        self.create_subscription(JointState, "/farc_controller/reference", self.on_ref, 100)
        self.create_subscription(JointState, "/farc_controller/tracking_error", self.on_err, 100)
        self.create_subscription(JointState, "/joint_states", self.on_js, 10)
        self.create_subscription(Odometry, "/plant_sim/base_odometry", self.on_odom, 10)
        self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diag, 10)
        self.set_params = self.create_client(SetParameters, f"{plant}/set_parameters")
        self.controller = controller

    def on_js(self, _msg):
        self.joint_states += 1

    def on_odom(self, msg: Odometry):
        p = msg.pose.pose.position
        self.base_pose = (p.x, p.y, 2.0 * math.atan2(msg.pose.pose.orientation.z, msg.pose.pose.orientation.w))

    def on_diag(self, msg: DiagnosticArray):
        for st in msg.status:
            self.diag[st.name] = {kv.key: kv.value for kv in st.values} | {"_message": st.message}

    def _pair(self, key, mine, other, is_ref: bool):
        if key in other:
            ref, err = (mine, other.pop(key)) if is_ref else (other.pop(key), mine)
            if self.phase is not None:
                self.phase.add(list(err), list(ref))
        else:
            (self.pending_ref if is_ref else self.pending_err)[key] = mine
            if len(self.pending_ref) + len(self.pending_err) > 1000:
                self.pending_ref.clear()
                self.pending_err.clear()

    def on_ref(self, msg: JointState):
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        self._pair(key, list(msg.position), self.pending_err, True)

    def on_err(self, msg: JointState):
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        self._pair(key, list(msg.position), self.pending_ref, False)

    def spin_for(self, seconds: float):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self, timeout_sec=0.05)

    def switch(self, mode: str) -> bool:
        if not self.set_params.wait_for_service(timeout_sec=10.0):
            print("parameter service of the plant not found", file=sys.stderr)
            return False
        self.spin_for(0.2)  # Fast DDS: the first response lags without a short spin
        req = SetParameters.Request()
        req.parameters = [
            Parameter(name="gravity_mode", value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=mode))
        ]
        fut = self.set_params.call_async(req)
        rclpy.spin_until_future_complete(self, fut, timeout_sec=10.0)
        if not fut.done() or fut.result() is None:
            print("set_parameters timed out", file=sys.stderr)
            return False
        r = fut.result().results[0]
        if not r.successful:
            print(f"set_parameters refused: {r.reason}", file=sys.stderr)
        return r.successful


RECORD = Path(__file__).resolve().parent / "record.py"
#: What the recorder must have subscribed before the run starts: every topic of the table the
#: nodes publish in real time (/clock only comes from a lockstep plant).
RECORD_WAIT_FOR = ("/joint_states", "/effort_controller/commands", "/farc_controller/reference",
                   "/farc_controller/tracking_error", "/diagnostics", "/plant_sim/base_odometry",
                   "/plant_sim/end_effector", "/parameter_events")


class BagRecorder:
    """launch_scripts/record.py as a child process; its output kept, warnings shown live."""

    def __init__(self, out: Path, storage: str):
        self.out = out
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            [sys.executable, str(RECORD), "-o", str(out), "--storage", storage],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True,  # stopped by us (SIGINT), not by the terminal's Ctrl-C
        )
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.lines.append(line)
            if line.startswith(("record: warning", "record: error")):
                print(line, flush=True)

    def subscribed(self) -> set[str]:
        return {ln.split()[2] for ln in self.lines if ln.startswith("record: + ")}

    def wait_subscribed(self, topics, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end and self.proc.poll() is None:
            if self.subscribed() >= set(topics):
                return True
            time.sleep(0.05)
        return self.subscribed() >= set(topics)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            rc = self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self.thread.join(timeout=5)
        return rc


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--ground", type=float, default=10.0, help="seconds on the ground")
    ap.add_argument("--space", type=float, default=10.0, help="seconds in orbit after the switch")
    ap.add_argument("--skip", type=float, default=2.0, help="seconds of each phase left out of the 'settled' rows")
    ap.add_argument("--plant", default="/plant_sim")
    ap.add_argument("--controller", default="/farc_controller")
    ap.add_argument("--wait", type=float, default=30.0, help="seconds to wait for the nodes")
    ap.add_argument("--record", type=Path, metavar="DIR", help="record the run into the rosbag2 bag DIR (must not exist)")
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="storage of --record (default mcap)")
    args = ap.parse_args()
    if args.record is not None and args.record.exists():
        print(f"{args.record} exists already: a bag is never overwritten, choose another --record DIR", file=sys.stderr)
        return 2
    recorder = None
    if args.record is not None:
        args.record.parent.mkdir(parents=True, exist_ok=True)
        recorder = BagRecorder(args.record, args.storage)
    rclpy.init()
    d = Driver(args.plant, args.controller)
    try:
        if recorder is not None:
            if recorder.wait_subscribed(RECORD_WAIT_FOR, args.wait):
                print(f"recording into {args.record} ({args.storage})", flush=True)
            elif recorder.proc.poll() is not None:
                print("the recorder exited:\n" + "\n".join(recorder.lines), file=sys.stderr)
                return 1
            else:
                missing = sorted(set(RECORD_WAIT_FOR) - recorder.subscribed())
                print(f"recording into {args.record}, but no publisher yet on {', '.join(missing)}", flush=True)
        end = time.monotonic() + args.wait
        while (d.joint_states == 0 or not d.pending_ref) and time.monotonic() < end:
            rclpy.spin_once(d, timeout_sec=0.05)
        if d.joint_states == 0:
            print("no /joint_states: is plant_sim running on this ROS_DOMAIN_ID?", file=sys.stderr)
            return 1
        print(f"tracking the circle on the ground for {args.ground:.0f} s ...", flush=True)
        ground = Phase("ground")
        d.phase = ground
        d.spin_for(args.ground)
        print("switching the plant to space (gravity_mode := space) ...", flush=True)
        if not d.switch("space"):
            return 1
        space = Phase("space")
        d.phase = space
        d.spin_for(args.space)
        d.phase = None
        record_rc = None
        if recorder is not None:  # stop recording with the run
            record_rc = recorder.stop()
        rows = []
        for ph, length in ((ground, args.ground), (space, args.space)):
            for label, skip in (("whole phase", 0.0), (f"after {args.skip:.0f} s", args.skip)):
                st = ph.stats(skip)
                if st:
                    rows.append((f"{ph.name}, {label}", st))
        print()
        print("| phase | samples | task RMS (mm) | task max (mm) | q1 RMS (mrad) | q2 RMS (mrad) | joint max (mrad) |")
        print("|---|---|---|---|---|---|---|")
        for label, st in rows:
            print(
                f"| {label} | {st['n']} | {st['task_rms'] * 1e3:.3f} | {st['task_max'] * 1e3:.3f} | "
                f"{st['joint_rms'][0] * 1e3:.3f} | {st['joint_rms'][1] * 1e3:.3f} | {max(st['joint_max']) * 1e3:.3f} |"
            )
        if d.base_pose:
            print(f"\nbase pose at the end (orbit frame): x0 = {d.base_pose[0]:.4f} m, y0 = {d.base_pose[1]:.4f} m, theta0 = {d.base_pose[2]:.4f} rad")
        for name, kv in d.diag.items():
            keys = ("state", "overruns", "dropped_inputs", "step_failures", "period_error_max_us", "exec_time_mean_us",
                    "dropped_commands", "command_timeouts", "gravity_mode")
            shown = ", ".join(f"{k}={kv[k]}" for k in keys if k in kv)
            print(f"{name}: {kv.get('_message', '')} ({shown})")
        if recorder is not None:
            summary = [ln for ln in recorder.lines if not ln.startswith(("record: +", "record: recording"))]
            print("\n" + "\n".join(summary))
            recorder = None
            if record_rc != 0:
                print(f"the recorder failed (exit {record_rc}); the bag at {args.record} may be unreadable", file=sys.stderr)
                return 1
            print(f"\nbag: {args.record.resolve()} ({args.storage}; open it with rosbags.highlevel.AnyReader)")
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        print("\ninterrupted", file=sys.stderr)
        return 130
    finally:
        if recorder is not None:  # an early return or Ctrl-C: still close the bag
            rc = recorder.stop()
            print(f"recording stopped (exit {rc}): {args.record}", file=sys.stderr)
        d.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
