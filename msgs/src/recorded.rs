//! What a rosbag2 bag stores about a message type besides its name: the
//! concatenated `.msg` definition (rosbag2's `ros2msg` schema text, the
//! `message_definition` of a sqlite3 bag) and the RIHS01 type hash of ROS 2
//! Iron and later (`type_description_hash` in `metadata.yaml`).
//!
//! The texts in `msgs/defs/` and the hashes below are those the Python
//! `rosbags` library computes for ROS 2 Kilted (`get_typestore(Stores.ROS2_KILTED)`:
//! `generate_msgdef(name, ros_version=2)`, `hash_rihs01(name)`), so a bag written
//! from Rust is indistinguishable in these fields from one written by rosbags.
//! `tests/python/test_bag_typeinfo.py` checks both against rosbags and the
//! hashes against the `.json` type descriptions the ROS packages install.

use crate::{
    Clock, DiagnosticArray, Float64MultiArray, JointState, Odometry, ParameterEvent, PointStamped,
    RosMessage,
};

/// A top-level message type that the project records on a topic.
pub trait Recorded: RosMessage {
    /// rosbag2 message definition (`ros2msg`): the type's `.msg` text, then every
    /// nested type's after a `=====` separator line and `MSG: pkg/Name`.
    const DEFINITION: &'static str;
    /// RIHS01 type hash, e.g. `"RIHS01_a13e…"`.
    const TYPE_HASH: &'static str;
}

macro_rules! recorded {
    ($ty:ty, $file:literal, $hash:literal) => {
        impl Recorded for $ty {
            const DEFINITION: &'static str = include_str!(concat!("../defs/", $file));
            const TYPE_HASH: &'static str = $hash;
        }
    };
}

recorded!(
    JointState,
    "sensor_msgs__JointState.msg",
    "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
);
recorded!(
    Float64MultiArray,
    "std_msgs__Float64MultiArray.msg",
    "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f"
);
recorded!(
    Odometry,
    "nav_msgs__Odometry.msg",
    "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
);
recorded!(
    PointStamped,
    "geometry_msgs__PointStamped.msg",
    "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897"
);
recorded!(
    DiagnosticArray,
    "diagnostic_msgs__DiagnosticArray.msg",
    "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e"
);
recorded!(
    Clock,
    "rosgraph_msgs__Clock.msg",
    "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564"
);
recorded!(
    ParameterEvent,
    "rcl_interfaces__ParameterEvent.msg",
    "RIHS01_043e627780fcad87a22d225bc2a037361dba713fca6a6b9f4b869a5aa0393204"
);

/// `(type name, definition, type hash)` of every [`Recorded`] type, for tools
/// and tests that look a type up by name.
pub const RECORDED_TYPES: [(&str, &str, &str); 7] = [
    entry::<JointState>(),
    entry::<Float64MultiArray>(),
    entry::<Odometry>(),
    entry::<PointStamped>(),
    entry::<DiagnosticArray>(),
    entry::<Clock>(),
    entry::<ParameterEvent>(),
];

const fn entry<T: Recorded>() -> (&'static str, &'static str, &'static str) {
    (T::TYPE_NAME, T::DEFINITION, T::TYPE_HASH)
}

/// Definition and hash of the recorded type named `type_name`
/// (`"sensor_msgs/msg/JointState"`), if it is one.
pub fn lookup(type_name: &str) -> Option<(&'static str, &'static str)> {
    RECORDED_TYPES
        .iter()
        .find(|(n, _, _)| *n == type_name)
        .map(|&(_, d, h)| (d, h))
}
