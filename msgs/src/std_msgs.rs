//! `std_msgs` messages.

use serde::{Deserialize, Serialize};

use crate::Time;

/// `std_msgs/msg/Header`: when and in which frame the data of a stamped
/// message holds.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Header {
    /// Time the data refers to (for sensor data: when it was acquired), on the
    /// node's clock (sim time from `/clock` when `use_sim_time` is set).
    pub stamp: Time,
    /// TF frame the data is expressed in, e.g. `"base_link"`; empty when the
    /// data has no frame (joint space).
    pub frame_id: String,
}
crate::ros_message!(Header, "std_msgs", "Header");

impl Header {
    /// Header with the given stamp and frame.
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Header {
        Header {
            stamp,
            frame_id: frame_id.into(),
        }
    }
}

/// `std_msgs/msg/MultiArrayDimension`: one dimension of a
/// [`MultiArrayLayout`].
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct MultiArrayDimension {
    /// Name of the dimension, e.g. `"joints"`.
    pub label: String,
    /// Number of elements along this dimension.
    pub size: u32,
    /// Number of elements spanned by one step along this dimension and all
    /// inner ones (row-major: for the outermost dimension, the total count).
    pub stride: u32,
}
crate::ros_message!(MultiArrayDimension, "std_msgs", "MultiArrayDimension");

/// `std_msgs/msg/MultiArrayLayout`: how the flat `data` of a multi-array maps
/// to dimensions.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct MultiArrayLayout {
    /// Dimensions, outermost first. Empty for a plain vector (what
    /// ros2_controllers' forward command controllers accept and what
    /// `ros2 topic pub` sends by default).
    pub dim: Vec<MultiArrayDimension>,
    /// Number of elements to skip at the front of `data` (the `.msg` comment
    /// says "padding bytes", but the unit is elements of `data`).
    pub data_offset: u32,
}
crate::ros_message!(MultiArrayLayout, "std_msgs", "MultiArrayLayout");

/// `std_msgs/msg/Float64MultiArray`: a flat `f64` array with an optional
/// layout. Used for `/effort_controller/commands` (joint torques, N·m, in the
/// order of the joint names published on `/joint_states`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Float64MultiArray {
    /// Layout of `data`.
    pub layout: MultiArrayLayout,
    /// The elements; their unit is given by the topic.
    pub data: Vec<f64>,
}
crate::ros_message!(Float64MultiArray, "std_msgs", "Float64MultiArray");

impl Float64MultiArray {
    /// Plain vector with an empty layout, as ros2_controllers'
    /// `forward_command_controller` expects.
    pub fn from_data(data: Vec<f64>) -> Float64MultiArray {
        Float64MultiArray {
            layout: MultiArrayLayout::default(),
            data,
        }
    }

    /// Vector with a one-dimensional layout labelled `label`
    /// (`size = stride = data.len()`).
    ///
    /// # Panics
    /// When `data` has more than `u32::MAX` elements.
    pub fn vector(label: impl Into<String>, data: Vec<f64>) -> Float64MultiArray {
        let n = u32::try_from(data.len()).expect("Float64MultiArray longer than u32::MAX");
        Float64MultiArray {
            layout: MultiArrayLayout {
                dim: vec![MultiArrayDimension {
                    label: label.into(),
                    size: n,
                    stride: n,
                }],
                data_offset: 0,
            },
            data,
        }
    }
}
