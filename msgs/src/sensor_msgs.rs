//! `sensor_msgs` messages.

use serde::{Deserialize, Serialize};

use crate::Header;

/// `sensor_msgs/msg/JointState`: per-joint position, velocity and effort.
///
/// All arrays are indexed like `name`; each of `position`, `velocity`,
/// `effort` is either empty (not provided) or exactly as long as `name`
/// ([`JointState::check_lengths`]). Units are those of the joint: revolute
/// joints in rad, rad/s, N·m; prismatic joints in m, m/s, N.
///
/// The project uses it on three topics (see [`crate::topics`]):
/// `/joint_states` (measured q, q̇, applied τ), `/farc_controller/reference`
/// (`position` = q_ref, `velocity` = qd_ref) and
/// `/farc_controller/tracking_error` (`position` = e, `velocity` = ė).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct JointState {
    /// Stamp of the sample; `frame_id` is empty (joint space).
    pub header: Header,
    /// Joint names, e.g. `"joint1"`; define the index order of the arrays.
    pub name: Vec<String>,
    /// Joint positions, rad (revolute) or m (prismatic).
    pub position: Vec<f64>,
    /// Joint velocities, rad/s or m/s.
    pub velocity: Vec<f64>,
    /// Joint efforts, N·m (revolute) or N (prismatic).
    pub effort: Vec<f64>,
}
crate::ros_message!(JointState, "sensor_msgs", "JointState");

/// A [`JointState`] array that is neither empty nor as long as `name`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("JointState.{field} has {len} elements, but name has {names} (must be 0 or {names})")]
pub struct JointStateLengthError {
    /// Which array: `"position"`, `"velocity"` or `"effort"`.
    pub field: &'static str,
    /// Its length.
    pub len: usize,
    /// Length of `name`.
    pub names: usize,
}

impl JointState {
    /// Checks that `position`, `velocity` and `effort` are each empty or as
    /// long as `name`, as the `.msg` requires.
    pub fn check_lengths(&self) -> Result<(), JointStateLengthError> {
        let names = self.name.len();
        for (field, len) in [
            ("position", self.position.len()),
            ("velocity", self.velocity.len()),
            ("effort", self.effort.len()),
        ] {
            if len != 0 && len != names {
                return Err(JointStateLengthError { field, len, names });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_lengths_accepts_empty_or_full_and_names_the_bad_array() {
        let mut js = JointState {
            name: vec!["a".into(), "b".into()],
            position: vec![0.0, 1.0],
            ..Default::default()
        };
        assert_eq!(js.check_lengths(), Ok(()));
        js.effort = vec![1.0];
        assert_eq!(
            js.check_lengths(),
            Err(JointStateLengthError {
                field: "effort",
                len: 1,
                names: 2
            })
        );
    }
}
