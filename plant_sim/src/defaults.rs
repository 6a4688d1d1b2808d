//! The plant node's default parameter values that other crates need without the node (the
//! offline bag writer writes a run with the topics and rates of a live run with these
//! defaults). The node's declaration table ([`crate::node_params`]) takes its defaults from
//! here; nothing else spells these values.

/// `rate_hz`: the joint-state publication rate \[Hz\].
pub const RATE_HZ: u32 = 1000;
/// `max_substep` \[s\]: the longest RK4 step.
pub const MAX_SUBSTEP_S: f64 = 2.5e-4;
/// `command_timeout` \[s\]: zero torque when no valid command arrived for this long.
pub const COMMAND_TIMEOUT_S: f64 = 0.1;
/// `aux_every`: state publications between odometry / end-effector samples.
pub const AUX_EVERY: u32 = 10;
/// `diagnostics_period` \[s\].
pub const DIAGNOSTICS_PERIOD_S: f64 = 1.0;
/// `max_joint_velocity` [rad/s]: beyond it the loop has diverged and the arm is stopped.
pub const MAX_JOINT_VELOCITY_RAD_S: f64 = 100.0;

/// `joints`: the default joint names, `joint1` … `jointN`, base to tip.
pub fn joint_names(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("joint{i}")).collect()
}
