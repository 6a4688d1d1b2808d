"""Record the project's ROS 2 topics into a rosbag2 bag (MCAP or sqlite3), as `ros2 bag record`
would, with rclpy and the pure-Python `rosbags` writer (no ROS installation needed).

    source launch_scripts/python_env.sh
    python launch_scripts/record.py -o out/run1                # every topic below, MCAP, until Ctrl-C
    python launch_scripts/record.py -o out/run2 --storage sqlite3 --duration 30
    python launch_scripts/record.py -o out/run3 --topics /joint_states /robot2/joint_states

What the bag holds:
* every topic of TOPICS (msgs/src/topics.rs, plus /parameter_events: the analysis takes the
  plant's ground/space switch from its `gravity_mode` event), or the names given with
  `--topics`, verbatim (a namespaced or remapped name is recorded as given; its type comes
  from TOPICS, else from its publishers);
* the serialized CDR bytes as received (raw subscriptions, nothing decoded or re-encoded);
* log time = receive time: the middleware's reception timestamp of each sample (system
  clock, ns; `time.time_ns()` if the middleware gives none), as `ros2 bag record` does;
* per connection the message definition and RIHS01 type hash of the rosbags typestore
  ROS2_KILTED (the hashes ROS 2 Kilted computes), and the offered QoS of the publishers seen
  when the topic was subscribed (remote DDS endpoints report history `unknown`, depth 0:
  history is not part of DDS discovery);
* rosbag2 metadata version 9 (rosbags' Writer.VERSION_LATEST), storage MCAP (default, file
  `<dir>/<dir name>.mcap`) or sqlite3 (`<dir>/<dir name>.db3`), and `metadata.yaml`.

A topic is subscribed when its first publisher appears (the graph is polled, so publishers
that start late are recorded from then on), with the QoS `ros2 bag record` adapts to the
offers: reliable if every publisher is reliable (nothing lost from reliable writers), else
best effort (matches best-effort writers); transient local only if every publisher is;
keep last 1000 (a buffer while Python catches up). A best-effort publisher joining a topic
subscribed reliable makes the recorder resubscribe best effort.

Stops on SIGINT / SIGTERM / SIGHUP or after `--duration` seconds, closes the bag (readable
afterwards) and prints per topic the message count, rate, the samples missed (gaps in each
publisher's sequence numbers after its first received sample: lost in transport, or dropped
from a reliable writer's keep-last history before this reader got them, e.g. when the
machine is overloaded) and those the middleware reported lost; the missed counts are also in
the bag's custom data (`farc.missed`). Exit code 0 if the bag was closed cleanly.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

#: Every topic recorded by default: name -> type (msgs/src/topics.rs, plus /parameter_events).
TOPICS: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/effort_controller/commands": "std_msgs/msg/Float64MultiArray",
    "/farc_controller/reference": "sensor_msgs/msg/JointState",
    "/farc_controller/tracking_error": "sensor_msgs/msg/JointState",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/plant_sim/base_odometry": "nav_msgs/msg/Odometry",
    "/plant_sim/end_effector": "geometry_msgs/msg/PointStamped",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
}

STORAGES = ("mcap", "sqlite3")

#: rosbag2 metadata version written (rosbags 0.11: Writer.VERSION_LATEST = 9).
BAG_VERSION = 9

#: History depth of the recorder's subscriptions (keep last).
DEPTH = 1000


def log(*parts: object) -> None:
    print("record:", *parts, flush=True)


def qos_to_rosbags(p):
    """An rclpy QoSProfile (as discovered for a publisher) as a rosbags Qos."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def enum(cls, policy):
        return cls.__members__.get(policy.name, cls.UNKNOWN)

    def dur(d) -> QosTime:
        ns = d.nanoseconds
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(
        history=enum(QosHistory, p.history),
        depth=int(p.depth),
        reliability=enum(QosReliability, p.reliability),
        durability=enum(QosDurability, p.durability),
        deadline=dur(p.deadline),
        lifespan=dur(p.lifespan),
        liveliness=enum(QosLiveliness, p.liveliness),
        liveliness_lease_duration=dur(p.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(p.avoid_ros_namespace_conventions),
    )


def adapted_qos(offers, best_effort: bool = False):
    """The subscription QoS for these publishers' offers (``ros2 bag record``'s rule)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = not best_effort and all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    transient = bool(offers) and all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


def message_class(type_name: str):
    """``pkg/msg/Name`` -> the rclpy message class (for the type support of a raw subscription)."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


@dataclass
class Stream:
    """One recorded topic."""

    name: str
    type_name: str | None  # None: take it from the first publisher
    connection: object = None
    cls: object = None
    subscription: object = None
    reliable: bool = False
    publishers: set = field(default_factory=set)  # gids seen
    count: int = 0
    lost: int = 0  # samples the middleware reported lost (message_lost events)
    gaps: int = 0  # publication sequence numbers never received, summed over publishers
    last_seq: dict = field(default_factory=dict)  # publisher gid -> last sequence number
    first_ns: int = 0
    last_ns: int = 0
    warned_types: set = field(default_factory=set)


class Recorder:
    def __init__(self, node, writer, typestore, topics: dict[str, str | None]):
        self.node = node
        self.writer = writer
        self.typestore = typestore
        self.streams = {name: Stream(name, t) for name, t in topics.items()}
        self.me = (node.get_name(), node.get_namespace())

    # -- graph ---------------------------------------------------------------------------

    def poll_graph(self) -> None:
        for s in self.streams.values():
            infos = [
                i
                for i in self.node.get_publishers_info_by_topic(s.name)
                if (i.node_name, i.node_namespace) != self.me
            ]
            if not infos:
                continue
            if s.type_name is None:
                s.type_name = infos[0].topic_type
            ours = []
            for i in infos:
                if i.topic_type == s.type_name:
                    ours.append(i)
                elif i.topic_type not in s.warned_types:
                    s.warned_types.add(i.topic_type)
                    log(f"warning: {s.name}: ignoring a publisher of {i.topic_type} "
                        f"(/{i.node_namespace.strip('/')}/{i.node_name}); recording {s.type_name}")
            new = [i for i in ours if bytes(i.endpoint_gid) not in s.publishers]
            if not new:
                continue
            if s.connection is None:
                self._open_stream(s, ours)
            else:
                # The connection keeps the offers seen when it was created (as `ros2 bag
                # record`): rosbags pairs the storage's connections with metadata.yaml's by
                # (topic, type, serialization, offered QoS), so they must never change.
                if s.reliable and not all(_is_reliable(i.qos_profile) for i in new):
                    log(f"{s.name}: a best-effort publisher joined; resubscribing best effort")
                    self.node.destroy_subscription(s.subscription)
                    self._subscribe(s, [i.qos_profile for i in ours], best_effort=True)
            s.publishers.update(bytes(i.endpoint_gid) for i in new)

    def _open_stream(self, s: Stream, infos) -> None:
        try:
            cls = message_class(s.type_name)
        except (ImportError, AttributeError, ValueError) as e:
            log(f"warning: {s.name}: no Python message package for {s.type_name} ({e}); not recorded")
            s.publishers.update(bytes(i.endpoint_gid) for i in infos)
            return
        if s.type_name not in self.typestore.fielddefs:
            log(f"warning: {s.name}: {s.type_name} is not in the rosbags typestore; not recorded")
            s.publishers.update(bytes(i.endpoint_gid) for i in infos)
            return
        s.connection = self.writer.add_connection(
            s.name,
            s.type_name,
            typestore=self.typestore,
            serialization_format="cdr",
            offered_qos_profiles=[qos_to_rosbags(i.qos_profile) for i in infos],
        )
        s.cls = cls
        self._subscribe(s, [i.qos_profile for i in infos])

    def _subscribe(self, s: Stream, offers, best_effort: bool = False) -> None:
        from rclpy.event_handler import SubscriptionEventCallbacks

        qos = adapted_qos(offers, best_effort)
        s.reliable = _is_reliable(qos)
        writer, conn = self.writer, s.connection

        def on_msg(data, info, s=s) -> None:
            t = info.get("received_timestamp") or time.time_ns()
            writer.write(conn, t, data)
            seq = info.get("publication_sequence_number")
            gid = info.get("publisher_gid")
            if seq is not None and gid is not None:
                key = bytes(gid["data"])
                last = s.last_seq.get(key)
                if last is not None and seq > last + 1:
                    s.gaps += seq - last - 1
                if last is None or seq > last:
                    s.last_seq[key] = seq
            if s.count == 0:
                s.first_ns = t
            s.count += 1
            s.last_ns = t

        def on_lost(status, s=s) -> None:
            s.lost += status.total_count_change

        def on_incompatible(status, s=s) -> None:
            log(f"warning: {s.name}: a publisher with incompatible QoS (policy {status.last_policy_kind})")

        s.subscription = self.node.create_subscription(
            s.cls,
            s.name,
            on_msg,
            qos,
            raw=True,
            event_callbacks=SubscriptionEventCallbacks(message_lost=on_lost, incompatible_qos=on_incompatible),
        )
        log(
            f"+ {s.name} [{s.type_name}] from {len(offers)} publisher(s); subscribed "
            f"{'reliable' if s.reliable else 'best effort'}, {qos.durability.name.lower()}, keep last {DEPTH}"
        )

    # -- end -------------------------------------------------------------------------------

    def unsubscribe(self) -> None:
        for s in self.streams.values():
            if s.subscription is not None:
                self.node.destroy_subscription(s.subscription)
                s.subscription = None

    def summary(self, elapsed: float) -> list[str]:
        rows = [
            f"{'topic':<34} {'type':<38} {'messages':>8} {'rate Hz':>9} {'missed':>6} {'lost':>5}",
        ]
        for s in self.streams.values():
            if s.connection is None:
                rows.append(f"{s.name:<34} {(s.type_name or '?'):<38} {'-':>8} {'-':>9} {'-':>6} {'-':>5}  (no publisher seen)")
                continue
            span = (s.last_ns - s.first_ns) / 1e9
            rate = (s.count - 1) / span if s.count > 1 and span > 0 else 0.0
            rows.append(f"{s.name:<34} {s.type_name:<38} {s.count:>8} {rate:>9.1f} {s.gaps:>6} {s.lost:>5}")
        total = sum(s.count for s in self.streams.values())
        gaps = sum(s.gaps for s in self.streams.values())
        lost = sum(s.lost for s in self.streams.values())
        rows.append(
            f"total {total} messages in {elapsed:.1f} s; missed {gaps} (gaps in the publishers' sequence numbers "
            f"after their first received sample); {lost} reported lost by the middleware"
        )
        return rows

    def missed(self) -> str:
        """``topic=missed,...`` for the bag's custom data."""
        return ",".join(f"{s.name}={s.gaps}" for s in self.streams.values() if s.connection is not None)


def _is_reliable(qos) -> bool:
    from rclpy.qos import ReliabilityPolicy

    return qos.reliability == ReliabilityPolicy.RELIABLE


def parse_args(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter, epilog="\n\n".join(__doc__.split("\n\n")[1:])
    )
    ap.add_argument("-o", "--output", required=True, type=Path, help="bag directory to create (must not exist)")
    ap.add_argument("-s", "--storage", choices=STORAGES, default="mcap", help="storage plugin (default mcap)")
    ap.add_argument(
        "--topics",
        nargs="+",
        metavar="TOPIC",
        help="record these topics instead of the default list (names as given; type from the table, else from the publishers)",
    )
    ap.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds (default: until a signal)")
    ap.add_argument("--poll", type=float, default=0.25, metavar="S", help="graph poll period for new publishers (default 0.25 s)")
    ap.add_argument("--node-name", default="farc_bag_recorder", help="name of the recorder's node")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    topics: dict[str, str | None]
    if args.topics:
        topics = {}
        for t in args.topics:
            name = t if t.startswith("/") else "/" + t
            topics[name] = TOPICS.get(name)
    else:
        topics = dict(TOPICS)
    if args.output.exists():
        print(f"record: error: {args.output} exists already (rosbag2 bags are never overwritten)", file=sys.stderr)
        return 2

    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signal.Signals(signum).name

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, on_signal)

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_KILTED)
    writer = Writer(
        args.output,
        version=BAG_VERSION,
        storage_plugin=StoragePlugin.MCAP if args.storage == "mcap" else StoragePlugin.SQLITE3,
    )
    writer.set_custom_data("farc.recorder", "launch_scripts/record.py (rclpy raw subscriptions, rosbags Writer)")
    writer.set_custom_data("farc.log_time", "receive time (middleware reception timestamp, system clock, ns)")
    writer.set_custom_data("farc.ros_domain_id", os.environ.get("ROS_DOMAIN_ID", "0"))
    writer.open()

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(args.node_name, start_parameter_services=False)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    rec = Recorder(node, writer, typestore, topics)
    log(
        f"recording {len(topics)} topic(s) into {args.output} ({args.storage}, rosbag2 v{BAG_VERSION}) on "
        f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}"
        + (f" for {args.duration:g} s" if args.duration is not None else "; Ctrl-C to stop")
    )
    t0 = time.monotonic()
    next_poll = t0
    ok = True
    try:
        while stop["signal"] is None:
            now = time.monotonic()
            if args.duration is not None and now - t0 >= args.duration:
                break
            if now >= next_poll:
                rec.poll_graph()
                next_poll = now + args.poll
            executor.spin_once(timeout_sec=0.02)
    except BaseException as e:  # noqa: BLE001 - reported, the bag is still closed below
        log(f"error while recording: {e!r}")
        ok = False
    elapsed = time.monotonic() - t0
    rec.unsubscribe()
    try:
        writer.set_custom_data("farc.missed", rec.missed())
        writer.close()
    except Exception as e:  # noqa: BLE001
        log(f"error closing the bag: {e!r}")
        ok = False
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.shutdown()
    why = f"on {stop['signal']}" if stop["signal"] else ("after --duration" if ok else "on error")
    log(f"stopped {why}; bag {'closed' if ok else 'NOT closed cleanly'}: {args.output}")
    for row in rec.summary(elapsed):
        print(row, flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
