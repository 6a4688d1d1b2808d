//! Every topic of the project: its name, message type, who writes and reads
//! it, and the QoS our writers and readers use, each profile with its reason.
//! No other crate spells a topic name or a QoS.
//!
//! | topic | type | written by → read by | our writer | our reader |
//! |---|---|---|---|---|
//! | `/joint_states` | `sensor_msgs/JointState` | plant_sim → farc_controller, tools | reliable, volatile, 10 | best effort, volatile, 1 |
//! | `/effort_controller/commands` | `std_msgs/Float64MultiArray` | farc_controller → plant_sim | reliable, volatile, 10 | best effort, volatile, 1 |
//! | `/farc_controller/reference` | `sensor_msgs/JointState` | farc_controller → tools, tests | reliable, volatile, 10 | best effort, volatile, 10 |
//! | `/farc_controller/tracking_error` | `sensor_msgs/JointState` | farc_controller → tools, tests | reliable, volatile, 10 | best effort, volatile, 10 |
//! | `/diagnostics` | `diagnostic_msgs/DiagnosticArray` | plant_sim, farc_controller → diagnostic_aggregator, tools, tests | reliable, volatile, 10 | best effort, volatile, 10 |
//! | `/clock` | `rosgraph_msgs/Clock` | plant_sim → every node on sim time | reliable, volatile, 1 | best effort, volatile, 1 |
//! | `/plant_sim/base_odometry` | `nav_msgs/Odometry` | plant_sim → tools, tests | reliable, volatile, 10 | best effort, volatile, 10 |
//! | `/plant_sim/end_effector` | `geometry_msgs/PointStamped` | plant_sim → tools, tests | reliable, volatile, 10 | best effort, volatile, 10 |
//!
//! The rules behind the profiles (measured with ros2-client 0.12.1 against
//! rclpy / Fast DDS, see `ros2-interop-facts.md`):
//! * A best-effort writer is invisible to rclpy's default (reliable) readers
//!   and to a `ros2 topic echo` that sees only reliable publishers, so **our
//!   writers are reliable**; a reliable writer also serves best-effort
//!   (`qos_profile_sensor_data`) readers.
//! * A reliable reader gets nothing from a best-effort writer (rclpy
//!   `qos_profile_sensor_data`, hardware drivers), so **our readers are best
//!   effort**: that matches writers of either kind.
//! * Everything is volatile: no consumer must act on a sample older than
//!   itself. (A rclpy `TRANSIENT_LOCAL` reader would not match our writers.)
//! * History is always keep-last with an explicit depth: ros2-client's
//!   defaults (depth 1 for both) are not what a monitoring reader wants.

use crate::{
    Clock, DiagnosticArray, Float64MultiArray, JointState, Odometry, PointStamped, RosMessage,
};

/// DDS reliability policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Reliability {
    /// Samples may be lost; never resent. Matches writers of either kind.
    BestEffort,
    /// Lost samples are resent until acknowledged (within the history
    /// depth). Matches readers of either kind.
    Reliable,
}

/// DDS durability policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Durability {
    /// Only samples written after a reader matched reach it.
    Volatile,
    /// A late-joining reader first gets the last `depth` samples.
    TransientLocal,
}

/// A QoS profile as plain data: keep-last history of `depth` samples plus
/// reliability and durability; everything else at the ROS 2 defaults
/// (infinite deadline and lifespan, automatic liveliness).
///
/// With the `ros2` feature it converts into ros2-client's `QosProfile` and
/// RustDDS's `QosPolicies` ([`crate::ros2`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Qos {
    /// Reliability policy.
    pub reliability: Reliability,
    /// Durability policy.
    pub durability: Durability,
    /// History depth (keep last), samples; at least 1.
    pub depth: usize,
    /// Why this profile, in one line.
    pub reason: &'static str,
}

/// Our writer of a data stream.
pub const RELIABLE_WRITER: Qos = Qos {
    reliability: Reliability::Reliable,
    durability: Durability::Volatile,
    depth: 10,
    reason: "reliable so rclpy default readers and `ros2 topic echo` receive it (a reliable writer also serves best-effort readers); depth 10 as rclpy's default",
};

/// A default subscription of rclpy / rclcpp (`qos_profile_default`, what
/// `ros2 topic echo` asks): not ours, the peer our writers must serve; the tests
/// subscribe with it to stand in for one.
pub const ROS_DEFAULT_READER: Qos = Qos {
    reliability: Reliability::Reliable,
    durability: Durability::Volatile,
    depth: 10,
    reason: "ROS 2's default profile (reliable, volatile, keep last 10): rclpy's and `ros2 topic echo`'s default readers",
};

/// Our reader of a control input (state or command) where only the newest
/// sample counts.
pub const LATEST_READER: Qos = Qos {
    reliability: Reliability::BestEffort,
    durability: Durability::Volatile,
    depth: 1,
    reason: "best effort so it matches our reliable writers and rclpy/hardware sensor-data (best-effort) writers alike; depth 1 because a control loop wants only the newest sample",
};

/// Our reader of a stream that is logged or checked, where no sample should
/// be dropped just because the reader polls slower than the writer.
pub const MONITOR_READER: Qos = Qos {
    reliability: Reliability::BestEffort,
    durability: Durability::Volatile,
    depth: 10,
    reason: "best effort so it matches reliable and best-effort writers; depth 10 to absorb bursts when the reader polls slower than the writer",
};

/// Our reader in lockstep simulation (`plant_sim` with `lockstep = true`, the controller
/// with `use_sim_time = true`), where every sample must arrive: each one advances the
/// simulation by exactly one period.
pub const LOCKSTEP_READER: Qos = Qos {
    reliability: Reliability::Reliable,
    durability: Durability::Volatile,
    depth: 100,
    reason: "reliable because a lost sample would stall or skip a lockstep period (the writers are ours and reliable); depth 100 to absorb bursts",
};

/// QoS of the request reader and reply writer of each parameter service.
pub const SERVICE_QOS: Qos = Qos {
    reliability: Reliability::Reliable,
    durability: Durability::Volatile,
    depth: 1000,
    reason: "as rclcpp/rclpy parameter services (`qos_profile_parameters`: reliable, volatile, keep last 1000); rclpy's AsyncParameterClient asks reliable + volatile (`qos_profile_services_default`), which this matches, and depth 1000 keeps a burst of requests from being dropped",
};

/// QoS of our `/parameter_events` writer.
pub const PARAMETER_EVENTS_QOS: Qos = Qos {
    reliability: Reliability::Reliable,
    durability: Durability::Volatile,
    depth: 1000,
    reason: "as rclcpp's parameter event publisher (`qos_profile_parameter_events`: reliable, volatile, keep last 1000): matches rclpy's `on_parameter_event` / ParameterEventHandler readers and default readers; volatile because an event is about a change, not a state (get_parameters gives the state)",
};

/// Absolute name of the parameter events topic.
/// `/parameter_events` (`rcl_interfaces/msg/ParameterEvent`): every accepted parameter
/// change of our nodes (written by `ros_node::params`, the parameter services).
pub const PARAMETER_EVENTS: &str = "/parameter_events";

/// Our writer of `/clock`.
pub const CLOCK_WRITER: Qos = Qos {
    reliability: Reliability::Reliable,
    durability: Durability::Volatile,
    depth: 1,
    reason: "reliable so every reader matches (rclpy's TimeSource reads best effort, depth 1); depth 1 because a superseded clock sample is worthless",
};

/// Our reader of `/clock`.
pub const CLOCK_READER: Qos = Qos {
    reliability: Reliability::BestEffort,
    durability: Durability::Volatile,
    depth: 1,
    reason: "as rclpy's TimeSource (best effort, depth 1): matches any clock publisher, only the newest time counts",
};

/// A topic of the project, as a type: its name, message type and the QoS of
/// our writers and readers.
pub trait Topic {
    /// Message type carried.
    type Msg: RosMessage;
    /// Absolute topic name, e.g. `"/joint_states"`.
    const NAME: &'static str;
    /// Which node writes it.
    const WRITTEN_BY: &'static str;
    /// Which nodes or tools read it.
    const READ_BY: &'static str;
    /// QoS for our writers.
    const WRITER_QOS: Qos;
    /// QoS for our readers.
    const READER_QOS: Qos;

    /// The same facts as plain data.
    fn info() -> TopicInfo {
        TopicInfo {
            name: Self::NAME,
            type_name: <Self::Msg as RosMessage>::TYPE_NAME,
            ros_type: <Self::Msg as RosMessage>::ros_type(),
            written_by: Self::WRITTEN_BY,
            read_by: Self::READ_BY,
            writer_qos: Self::WRITER_QOS,
            reader_qos: Self::READER_QOS,
        }
    }
}

/// A [`Topic`] as plain data, for listings, docs and tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    /// Absolute topic name.
    pub name: &'static str,
    /// Full ROS type name, e.g. `"sensor_msgs/msg/JointState"`.
    pub type_name: &'static str,
    /// `(package, name)` of the type.
    pub ros_type: (&'static str, &'static str),
    /// Which node writes it.
    pub written_by: &'static str,
    /// Which nodes or tools read it.
    pub read_by: &'static str,
    /// QoS for our writers.
    pub writer_qos: Qos,
    /// QoS for our readers.
    pub reader_qos: Qos,
}

/// `/joint_states`.
pub const JOINT_STATES: &str = "/joint_states";
/// `/effort_controller/commands`.
pub const EFFORT_COMMANDS: &str = "/effort_controller/commands";
/// `/farc_controller/reference`.
pub const REFERENCE: &str = "/farc_controller/reference";
/// `/farc_controller/tracking_error`.
pub const TRACKING_ERROR: &str = "/farc_controller/tracking_error";
/// `/diagnostics`.
pub const DIAGNOSTICS: &str = "/diagnostics";
/// `/clock`.
pub const CLOCK: &str = "/clock";
/// `/plant_sim/base_odometry`.
pub const BASE_ODOMETRY: &str = "/plant_sim/base_odometry";
/// `/plant_sim/end_effector`.
pub const END_EFFECTOR: &str = "/plant_sim/end_effector";

macro_rules! topic {
    (
        $(#[$doc:meta])*
        $ty:ident, $name:expr, $msg:ty, $by:literal, $read_by:literal, $wq:expr, $rq:expr
    ) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
        pub struct $ty;

        impl Topic for $ty {
            type Msg = $msg;
            const NAME: &'static str = $name;
            const WRITTEN_BY: &'static str = $by;
            const READ_BY: &'static str = $read_by;
            const WRITER_QOS: Qos = $wq;
            const READER_QOS: Qos = $rq;
        }
    };
}

topic!(
    /// `/joint_states` ([`JointState`]): the measured joint state, plant →
    /// controller. `name` = joint names (the index order of every joint-space
    /// topic), `position` = q (rad), `velocity` = q̇ (rad/s), `effort` = τ
    /// applied (N·m); stamp = sim time of the sample.
    JointStatesTopic, JOINT_STATES, JointState, "plant_sim", "farc_controller, tools",
    RELIABLE_WRITER, LATEST_READER
);

topic!(
    /// `/effort_controller/commands` ([`Float64MultiArray`]): joint torques
    /// τ (N·m), controller → plant, in the joint order of `/joint_states`,
    /// empty layout (as ros2_controllers' `forward_command_controller`).
    EffortCommandsTopic, EFFORT_COMMANDS, Float64MultiArray, "farc_controller", "plant_sim",
    RELIABLE_WRITER, LATEST_READER
);

topic!(
    /// `/farc_controller/reference` ([`JointState`]): the reference
    /// trajectory at the stamp, `position` = q_ref (rad), `velocity` = qd_ref
    /// (rad/s), `effort` empty.
    ReferenceTopic, REFERENCE, JointState, "farc_controller", "tools, tests",
    RELIABLE_WRITER, MONITOR_READER
);

topic!(
    /// `/farc_controller/tracking_error` ([`JointState`]): `position` =
    /// e = q_ref − q (rad), `velocity` = ė = qd_ref − q̇ (rad/s), as the paper's
    /// Eq. (12); `effort` empty.
    TrackingErrorTopic, TRACKING_ERROR, JointState, "farc_controller", "tools, tests",
    RELIABLE_WRITER, MONITOR_READER
);

topic!(
    /// `/diagnostics` ([`DiagnosticArray`]): health of each node (loop
    /// overruns, timing, saturation, …).
    DiagnosticsTopic, DIAGNOSTICS, DiagnosticArray, "plant_sim, farc_controller",
    "diagnostic_aggregator, tools, tests", RELIABLE_WRITER, MONITOR_READER
);

topic!(
    /// `/clock` ([`Clock`]): simulated time, for nodes with
    /// `use_sim_time = true`.
    ClockTopic, CLOCK, Clock, "plant_sim", "every node on sim time", CLOCK_WRITER,
    CLOCK_READER
);

topic!(
    /// `/plant_sim/base_odometry` ([`Odometry`]): pose of the free-floating
    /// base in the orbit frame (`header.frame_id`) and its twist in the base
    /// frame (`child_frame_id`).
    BaseOdometryTopic, BASE_ODOMETRY, Odometry, "plant_sim", "tools, tests", RELIABLE_WRITER,
    MONITOR_READER
);

topic!(
    /// `/plant_sim/end_effector` ([`PointStamped`]): end-effector position,
    /// m, in `header.frame_id`.
    EndEffectorTopic, END_EFFECTOR, PointStamped, "plant_sim", "tools, tests", RELIABLE_WRITER,
    MONITOR_READER
);

/// All topics of the project.
pub fn all() -> [TopicInfo; 8] {
    [
        JointStatesTopic::info(),
        EffortCommandsTopic::info(),
        ReferenceTopic::info(),
        TrackingErrorTopic::info(),
        DiagnosticsTopic::info(),
        ClockTopic::info(),
        BaseOdometryTopic::info(),
        EndEffectorTopic::info(),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_absolute_valid_ros_names_and_unique() {
        let all = all();
        for t in &all {
            assert!(t.name.starts_with('/'), "{}", t.name);
            assert!(
                !t.name.ends_with('/') && !t.name.contains("//"),
                "{}",
                t.name
            );
            for token in t.name[1..].split('/') {
                let first = token.chars().next().expect("empty token");
                assert!(!first.is_ascii_digit(), "{}", t.name);
                assert!(
                    token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'),
                    "{}",
                    t.name
                );
            }
        }
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                assert_ne!(a.name, b.name);
            }
        }
    }

    /// Invariant (interop QoS matrix): our writers are reliable, our readers
    /// best effort, everything volatile, every depth explicit and ≥ 1.
    #[test]
    fn qos_follows_the_interop_rules() {
        for t in all() {
            assert_eq!(
                t.writer_qos.reliability,
                Reliability::Reliable,
                "{}",
                t.name
            );
            assert_eq!(
                t.reader_qos.reliability,
                Reliability::BestEffort,
                "{}",
                t.name
            );
            for q in [t.writer_qos, t.reader_qos] {
                assert_eq!(q.durability, Durability::Volatile, "{}", t.name);
                assert!(q.depth >= 1, "{}", t.name);
                assert!(!q.reason.is_empty(), "{}", t.name);
            }
        }
    }

    /// The table in the module docs is the data of [`all`], row by row.
    #[test]
    fn module_doc_table_matches_the_data() {
        fn qos(q: &Qos) -> String {
            let r = match q.reliability {
                Reliability::Reliable => "reliable",
                Reliability::BestEffort => "best effort",
            };
            let d = match q.durability {
                Durability::Volatile => "volatile",
                Durability::TransientLocal => "transient local",
            };
            format!("{r}, {d}, {}", q.depth)
        }
        let source = include_str!("topics.rs");
        for t in all() {
            let row = format!(
                "//! | `{}` | `{}/{}` | {} → {} | {} | {} |",
                t.name,
                t.ros_type.0,
                t.ros_type.1,
                t.written_by,
                t.read_by,
                qos(&t.writer_qos),
                qos(&t.reader_qos)
            );
            assert!(source.contains(&row), "module doc lacks the row\n{row}");
        }
    }

    #[test]
    fn types_are_paired_as_documented() {
        assert_eq!(
            JointStatesTopic::info().type_name,
            "sensor_msgs/msg/JointState"
        );
        assert_eq!(
            EffortCommandsTopic::info().ros_type,
            ("std_msgs", "Float64MultiArray")
        );
        assert_eq!(ClockTopic::info().type_name, "rosgraph_msgs/msg/Clock");
        assert_eq!(BaseOdometryTopic::info().type_name, "nav_msgs/msg/Odometry");
        assert_eq!(
            EndEffectorTopic::info().type_name,
            "geometry_msgs/msg/PointStamped"
        );
        assert_eq!(
            DiagnosticsTopic::info().type_name,
            "diagnostic_msgs/msg/DiagnosticArray"
        );
    }
}
