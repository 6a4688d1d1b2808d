//! Wire types of the FARC space-manipulator system: the one place where ROS 2
//! message types, ROS type names, topic names and QoS profiles live.
//!
//! * Message structs mirror their `.msg` definitions field by field, in `.msg`
//!   order, so that serde + CDR produce the bytes a ROS 2 node expects. They
//!   are wire types only: the simulator and the controller convert them to and
//!   from their own domain types at the node boundary.
//! * Every message implements [`RosMessage`], which names its ROS type
//!   (`("sensor_msgs", "JointState")`, `"sensor_msgs/msg/JointState"`).
//! * [`to_cdr_le`] / [`from_cdr`] encode and decode a whole serialized message
//!   (4-byte encapsulation header + plain CDR body) without any middleware;
//!   they agree with rclpy's `rclpy.serialization.serialize_message`
//!   (see `msgs/examples/golden` and `tests/python/test_golden_cdr.py`).
//! * [`fixed`] has allocation-free forms of the messages published every period,
//!   which serialize to the same bytes ([`fixed::SameBytesAs`]).
//! * [`topics`] declares every topic of the project with its message type and
//!   QoS, each profile with its reason.
//! * With the cargo feature `ros2`, [`ros2`] implements `ros2_client::Message`
//!   for every type and converts our QoS descriptions into ros2-client's.
//!
//! Conventions used in the field docs: SI units (m, rad, s, N, N·m) unless a
//! field says otherwise; "frame" means the TF frame named in the message's
//! `header.frame_id`.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod cdr;
mod fixed_array;
pub mod topics;

pub mod fixed;

pub mod builtin_interfaces;
pub mod diagnostic_msgs;
pub mod geometry_msgs;
pub mod nav_msgs;
pub mod rcl_interfaces;
pub mod recorded;
pub mod rosgraph_msgs;
pub mod sensor_msgs;
pub mod std_msgs;

#[cfg(feature = "ros2")]
pub mod ros2;

pub use cdr::{CDR_BE, CDR_LE, CdrError, ENCAPSULATION_HEADER_LEN, from_cdr, to_cdr_be, to_cdr_le};

pub use builtin_interfaces::{Time, TimeOutOfRange};
pub use diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
pub use geometry_msgs::{
    Point, PointStamped, Pose, PoseWithCovariance, Quaternion, Twist, TwistWithCovariance, Vector3,
    Vector3Stamped,
};
pub use nav_msgs::Odometry;
pub use rcl_interfaces::{Parameter, ParameterEvent, ParameterValue};
pub use recorded::Recorded;
pub use rosgraph_msgs::Clock;
pub use sensor_msgs::{JointState, JointStateLengthError};
pub use std_msgs::{Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout};

use serde::{Serialize, de::DeserializeOwned};

/// A ROS 2 message type: a serde struct whose fields follow its `.msg` file
/// in order, plus the ROS name of that type.
///
/// The ROS name matters only on the wire: RustDDS does not check it, and a
/// wrong name (`JointStates`) makes rclpy see a second, unrelated type on the
/// topic without any error anywhere. The golden tests against rclpy pin these
/// names.
pub trait RosMessage:
    Serialize + DeserializeOwned + Clone + std::fmt::Debug + PartialEq + Default + 'static
{
    /// ROS package of the type, e.g. `"sensor_msgs"`.
    const PACKAGE: &'static str;
    /// Type name inside the package, e.g. `"JointState"`.
    const NAME: &'static str;
    /// Fully qualified interface name, e.g. `"sensor_msgs/msg/JointState"`
    /// (the form `ros2 topic list -t` and rclpy's `get_message` use).
    const TYPE_NAME: &'static str;

    /// `(package, name)`, the pair ros2-client's `MessageTypeName::new` takes.
    fn ros_type() -> (&'static str, &'static str) {
        (Self::PACKAGE, Self::NAME)
    }
}

/// Implements [`RosMessage`] for `$ty` with package `$pkg` and name `$name`.
macro_rules! ros_message {
    ($ty:ty, $pkg:literal, $name:literal) => {
        impl $crate::RosMessage for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            const TYPE_NAME: &'static str = concat!($pkg, "/msg/", $name);
        }
    };
}
pub(crate) use ros_message;

/// Calls `$m!(Type)` once for every message type of this crate, so that
/// per-type code (trait impls, tests) cannot forget one.
#[macro_export]
macro_rules! for_each_message {
    ($m:ident) => {
        $m!($crate::Time);
        $m!($crate::Header);
        $m!($crate::JointState);
        $m!($crate::MultiArrayDimension);
        $m!($crate::MultiArrayLayout);
        $m!($crate::Float64MultiArray);
        $m!($crate::Point);
        $m!($crate::Quaternion);
        $m!($crate::Vector3);
        $m!($crate::Pose);
        $m!($crate::Twist);
        $m!($crate::PoseWithCovariance);
        $m!($crate::TwistWithCovariance);
        $m!($crate::PointStamped);
        $m!($crate::Vector3Stamped);
        $m!($crate::Odometry);
        $m!($crate::KeyValue);
        $m!($crate::DiagnosticStatus);
        $m!($crate::DiagnosticArray);
        $m!($crate::Clock);
        $m!($crate::ParameterValue);
        $m!($crate::Parameter);
        $m!($crate::ParameterEvent);
    };
}
