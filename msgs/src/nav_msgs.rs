//! `nav_msgs` messages.

use serde::{Deserialize, Serialize};

use crate::{Header, PoseWithCovariance, TwistWithCovariance};

/// `nav_msgs/msg/Odometry`: pose and velocity of a body, each with its
/// covariance.
///
/// The pose is of `child_frame_id` expressed in `header.frame_id`; the twist
/// is expressed in `child_frame_id` (the body frame), as the `.msg` specifies.
/// On `/plant_sim/base_odometry` it carries the free-floating base of the
/// manipulator: `header.frame_id` is the orbit (inertial) frame and
/// `child_frame_id` the base body frame.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Odometry {
    /// Stamp of the estimate; `frame_id` is the frame the pose is given in.
    pub header: Header,
    /// Frame of the body whose pose and twist are given; the twist is
    /// expressed in this frame.
    pub child_frame_id: String,
    /// Pose of `child_frame_id` in `header.frame_id`, m and unit quaternion.
    pub pose: PoseWithCovariance,
    /// Velocity of the body, expressed in `child_frame_id`: m/s and rad/s.
    pub twist: TwistWithCovariance,
}
crate::ros_message!(Odometry, "nav_msgs", "Odometry");
