//! `geometry_msgs` messages.
//!
//! Covariances (`float64[36]`) are 6×6 row-major matrices over
//! (x, y, z, rotation about X, rotation about Y, rotation about Z), in the
//! units of the matching pose or twist (m², m·rad, rad²; or per s² for
//! twists). CDR writes them as 36 doubles with no length prefix.

use serde::{Deserialize, Serialize};

use crate::Header;

/// `geometry_msgs/msg/Point`: a position, m, in the frame of the enclosing
/// message.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Point {
    /// x coordinate, m.
    pub x: f64,
    /// y coordinate, m.
    pub y: f64,
    /// z coordinate, m.
    pub z: f64,
}
crate::ros_message!(Point, "geometry_msgs", "Point");

/// `geometry_msgs/msg/Quaternion`: an orientation `w + xi + yj + zk`
/// (Hamilton convention, unit norm expected; not checked).
///
/// `Default` is the identity `(0, 0, 0, 1)`, as the `.msg` default
/// `float64 w 1` and rclpy's `Quaternion()` give; a derived all-zero default
/// would be an invalid rotation.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Quaternion {
    /// Vector part, i component.
    pub x: f64,
    /// Vector part, j component.
    pub y: f64,
    /// Vector part, k component.
    pub z: f64,
    /// Scalar part.
    pub w: f64,
}
crate::ros_message!(Quaternion, "geometry_msgs", "Quaternion");

impl Quaternion {
    /// The identity rotation.
    pub const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::IDENTITY
    }
}

/// `geometry_msgs/msg/Vector3`: a free vector (direction and magnitude, no
/// position); its unit is given by the enclosing field (m/s, rad/s, N, …).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Vector3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}
crate::ros_message!(Vector3, "geometry_msgs", "Vector3");

/// `geometry_msgs/msg/Pose`: position and orientation of a body frame in the
/// frame of the enclosing message.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose {
    /// Origin of the body frame, m.
    pub position: Point,
    /// Rotation from the body frame to the reference frame.
    pub orientation: Quaternion,
}
crate::ros_message!(Pose, "geometry_msgs", "Pose");

/// `geometry_msgs/msg/Twist`: linear and angular velocity.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}
crate::ros_message!(Twist, "geometry_msgs", "Twist");

/// `geometry_msgs/msg/PoseWithCovariance`: a pose estimate with its
/// uncertainty.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// 6×6 row-major covariance of (x, y, z, rot X, rot Y, rot Z): m², m·rad,
    /// rad². All zero means "unknown" by ROS convention.
    #[serde(with = "crate::fixed_array")]
    pub covariance: [f64; 36],
}
crate::ros_message!(PoseWithCovariance, "geometry_msgs", "PoseWithCovariance");

impl Default for PoseWithCovariance {
    fn default() -> Self {
        PoseWithCovariance {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `geometry_msgs/msg/TwistWithCovariance`: a twist estimate with its
/// uncertainty.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// 6×6 row-major covariance of (vx, vy, vz, ωx, ωy, ωz): (m/s)²,
    /// m·rad/s², (rad/s)². All zero means "unknown" by ROS convention.
    #[serde(with = "crate::fixed_array")]
    pub covariance: [f64; 36],
}
crate::ros_message!(TwistWithCovariance, "geometry_msgs", "TwistWithCovariance");

impl Default for TwistWithCovariance {
    fn default() -> Self {
        TwistWithCovariance {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `geometry_msgs/msg/PointStamped`: a position, m, in `header.frame_id` at
/// `header.stamp`. Used for `/plant_sim/end_effector`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct PointStamped {
    /// Stamp and frame of `point`.
    pub header: Header,
    /// The position, m, in `header.frame_id`.
    pub point: Point,
}
crate::ros_message!(PointStamped, "geometry_msgs", "PointStamped");

/// `geometry_msgs/msg/Vector3Stamped`: a free vector in `header.frame_id` at
/// `header.stamp`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Vector3Stamped {
    /// Stamp and frame of `vector`.
    pub header: Header,
    /// The vector; unit given by the topic.
    pub vector: Vector3,
}
crate::ros_message!(Vector3Stamped, "geometry_msgs", "Vector3Stamped");
