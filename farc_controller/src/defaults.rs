//! The controller node's default parameter values that other crates need without the node
//! (the offline bag writer writes a run with the topics and rates of a live run with these
//! defaults). The node's declaration table ([`crate::node_params`]) takes its defaults from
//! here; nothing else spells these values.

/// `rate_hz`: the control rate \[Hz\] (1 kHz, the paper's sampling).
pub const RATE_HZ: u32 = 1000;
/// `state_timeout` \[s\]: a joint state older than this is stale.
pub const STATE_TIMEOUT_S: f64 = 0.05;
/// `monitor_every`: control periods between reference / tracking-error samples.
pub const MONITOR_EVERY: u32 = 10;
/// `diagnostics_period` \[s\].
pub const DIAGNOSTICS_PERIOD_S: f64 = 1.0;
/// `spin_margin_us` \[µs\].
pub const SPIN_MARGIN_US: u32 = 50;
/// `torque_limit` [N m], for every joint.
pub const TORQUE_LIMIT_NM: f64 = 200.0;
/// `prediction.filter_bandwidth` [rad/s].
pub const PREDICTION_FILTER_BANDWIDTH_RAD_S: f64 = 20.0;
/// `prediction.window` \[s\].
pub const PREDICTION_WINDOW_S: f64 = 2.0;

/// `joints`: the default joint names, `joint1` … `jointN` (the plant's defaults too:
/// `plant_sim::defaults::joint_names`, checked equal in `closed_loop`'s tests).
pub fn joint_names(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("joint{i}")).collect()
}
