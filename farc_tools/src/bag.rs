//! An offline run as a rosbag2 MCAP bag with the topics, types and rates of a live run of
//! the two nodes (their default parameters), so that one analysis (`farc_bag`) serves
//! both.
//!
//! What a period `k` (at `t = k·dt`) writes, with receive time = `t` (the simulated time;
//! nanoseconds since the start of the run, not since the epoch):
//!
//! | topic | when | content |
//! |---|---|---|
//! | `/clock` | every period | `t` (as the plant in lockstep) |
//! | `/joint_states` | every period | q, q̇ at `t`, effort = τ applied over `[t, t+dt)` |
//! | `/effort_controller/commands` | every period | τ |
//! | `/farc_controller/reference`, `/tracking_error` | every `monitor_every` periods (10) | q_ref, q̇_ref; e = q_ref − q, ė |
//! | `/plant_sim/end_effector` | every `aux_every` periods (10) | end effector in the arm base frame |
//! | `/plant_sim/base_odometry` | in orbit, every `aux_every` periods | base pose; twist by finite difference |
//! | `/diagnostics` | every 1 s | plant: `gravity_mode`, `sim_time_s`; controller: `farc_delta`, `farc_adaptive_max` |
//! | `/parameter_events` | at the switch | `/plant_sim` `gravity_mode` → `space` (or `ground`) |
//!
//! Every message a live node would stamp carries `t`; the offered QoS of each topic is that
//! of our writers (`msgs::topics`).

use std::path::Path;

use msgs::topics::{
    BaseOdometryTopic, ClockTopic, DiagnosticsTopic, EffortCommandsTopic, EndEffectorTopic,
    JointStatesTopic, PARAMETER_EVENTS, PARAMETER_EVENTS_QOS, ReferenceTopic, Topic,
    TrackingErrorTopic,
};
use msgs::{
    Clock, DiagnosticArray, DiagnosticStatus, Float64MultiArray, Header, JointState, KeyValue,
    Odometry, Parameter, ParameterEvent, ParameterValue, Point, PointStamped, Quaternion, Time,
};
use plant_sim::Mode;
use rosbag2::{BagError, BagMetadata, McapBagWriter, QosProfile, TopicId};

use closed_loop::runner::{Row, Scenario};
use farc_controller::diagnostics::PartialControlDiagnostics;

// The nodes' defaults, from their libraries (`farc_controller::defaults`,
// `plant_sim::defaults`), where the nodes' declaration tables take them from.

/// Periods between reference / tracking-error samples (the controller's `monitor_every`).
pub const MONITOR_EVERY: u64 = farc_controller::defaults::MONITOR_EVERY as u64;
/// Periods between odometry / end-effector samples (the plant's `aux_every`).
pub const AUX_EVERY: u64 = plant_sim::defaults::AUX_EVERY as u64;
/// Period of `/diagnostics` \[s\] (both nodes' `diagnostics_period`; the test
/// `both_nodes_default_to_one_diagnostics_period_and_the_same_joint_names` checks that they
/// agree).
pub const DIAGNOSTICS_PERIOD_S: f64 = plant_sim::defaults::DIAGNOSTICS_PERIOD_S;

/// The joint names of the nodes' defaults.
pub fn joint_names(n: usize) -> Vec<String> {
    plant_sim::defaults::joint_names(n)
}

fn qos<T: Topic>() -> [QosProfile; 1] {
    [QosProfile::from_msgs(&T::WRITER_QOS)]
}

/// Writes the rows of one run into a bag, row by row.
pub struct BagRecorder {
    w: McapBagWriter,
    names: Vec<String>,
    dt: f64,
    k: u64,
    next_diag_s: f64,
    last_mode: Option<Mode>,
    last_base: Option<[f64; 3]>,
    /// The 1 kHz messages, filled in place each period (no allocation but the encoder's).
    state: JointState,
    command: Float64MultiArray,
    clock: TopicId<Clock>,
    states: TopicId<JointState>,
    commands: TopicId<Float64MultiArray>,
    reference: TopicId<JointState>,
    error: TopicId<JointState>,
    end_effector: TopicId<PointStamped>,
    odometry: TopicId<Odometry>,
    diagnostics: TopicId<DiagnosticArray>,
    events: TopicId<ParameterEvent>,
}

impl BagRecorder {
    /// Creates the bag directory `dir` (must not exist) for a run of `scenario` with the
    /// controller named `controller`.
    pub fn create(dir: &Path, scenario: &Scenario, controller: &str) -> Result<Self, BagError> {
        let mut w = McapBagWriter::create(dir)?;
        w.set_custom_data("source", "farc_offline");
        w.set_custom_data("controller", controller);
        w.set_custom_data("schedule", &scenario.schedule.name());
        w.set_custom_data("rate_hz", &scenario.rate_hz.to_string());
        w.set_custom_data("log_time", "simulated time since the start of the run");
        let clock = w.add_topic(ClockTopic::NAME, &qos::<ClockTopic>())?;
        let states = w.add_topic(JointStatesTopic::NAME, &qos::<JointStatesTopic>())?;
        let commands = w.add_topic(EffortCommandsTopic::NAME, &qos::<EffortCommandsTopic>())?;
        let reference = w.add_topic(ReferenceTopic::NAME, &qos::<ReferenceTopic>())?;
        let error = w.add_topic(TrackingErrorTopic::NAME, &qos::<TrackingErrorTopic>())?;
        let end_effector = w.add_topic(EndEffectorTopic::NAME, &qos::<EndEffectorTopic>())?;
        let odometry = w.add_topic(BaseOdometryTopic::NAME, &qos::<BaseOdometryTopic>())?;
        let diagnostics = w.add_topic(DiagnosticsTopic::NAME, &qos::<DiagnosticsTopic>())?;
        let events = w.add_topic(
            PARAMETER_EVENTS,
            &[QosProfile::from_msgs(&PARAMETER_EVENTS_QOS)],
        )?;
        let n = scenario.arm.n();
        Ok(BagRecorder {
            w,
            state: JointState {
                header: Header::new(Time::from_nanos(0), ""),
                name: joint_names(n),
                position: vec![0.0; n],
                velocity: vec![0.0; n],
                effort: vec![0.0; n],
            },
            command: Float64MultiArray::from_data(vec![0.0; n]),
            names: joint_names(n),
            dt: scenario.dt(),
            k: 0,
            next_diag_s: 0.0,
            last_mode: None,
            last_base: None,
            clock,
            states,
            commands,
            reference,
            error,
            end_effector,
            odometry,
            diagnostics,
            events,
        })
    }

    /// Writes what period `row` publishes.
    pub fn add(&mut self, row: &Row) -> Result<(), BagError> {
        let ns = (row.t * 1e9).round().max(0.0) as i64;
        let log = ns as u64;
        let stamp = Time::from_nanos(ns);
        let header = |frame: &str| Header::new(stamp, frame);
        if let Some(prev) = self.last_mode
            && prev != row.mode
        {
            let event = ParameterEvent {
                stamp,
                node: "/plant_sim".into(),
                changed_parameters: vec![Parameter {
                    name: "gravity_mode".into(),
                    value: ParameterValue::string(row.mode.as_str()),
                }],
                ..Default::default()
            };
            self.w.write(self.events, log, &event)?;
        }
        self.last_mode = Some(row.mode);
        self.w.write(self.clock, log, &Clock { clock: stamp })?;
        self.state.header.stamp = stamp;
        self.state.position.copy_from_slice(&row.q);
        self.state.velocity.copy_from_slice(&row.qd);
        self.state.effort.copy_from_slice(&row.tau);
        self.w.write(self.states, log, &self.state)?;
        self.command.data.copy_from_slice(&row.tau);
        self.w.write(self.commands, log, &self.command)?;
        if self.k.is_multiple_of(MONITOR_EVERY) {
            let reference = JointState {
                header: header(""),
                name: self.names.clone(),
                position: row.q_ref.clone(),
                velocity: row.qd_ref.clone(),
                effort: vec![],
            };
            let error = JointState {
                header: header(""),
                name: self.names.clone(),
                position: row.q_ref.iter().zip(&row.q).map(|(r, q)| r - q).collect(),
                velocity: row.qd_ref.iter().zip(&row.qd).map(|(r, q)| r - q).collect(),
                effort: vec![],
            };
            self.w.write(self.reference, log, &reference)?;
            self.w.write(self.error, log, &error)?;
        }
        if self.k.is_multiple_of(AUX_EVERY) {
            let ee = PointStamped {
                header: header("arm_base"),
                point: Point {
                    x: row.ee[0],
                    y: row.ee[1],
                    z: 0.0,
                },
            };
            self.w.write(self.end_effector, log, &ee)?;
            if row.mode == Mode::Space {
                let [x, y, th] = row.base;
                let [vx, vy, w] = match self.last_base {
                    Some(p) => {
                        let h = self.dt * AUX_EVERY as f64;
                        [(x - p[0]) / h, (y - p[1]) / h, (th - p[2]) / h]
                    }
                    None => [0.0; 3],
                };
                let (s, c) = th.sin_cos();
                let (hs, hc) = (0.5 * th).sin_cos();
                let mut odom = Odometry {
                    header: header("orbit"),
                    child_frame_id: "base".into(),
                    ..Default::default()
                };
                odom.pose.pose.position = Point { x, y, z: 0.0 };
                odom.pose.pose.orientation = Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: hs,
                    w: hc,
                };
                odom.twist.twist.linear.x = c * vx + s * vy;
                odom.twist.twist.linear.y = -s * vx + c * vy;
                odom.twist.twist.angular.z = w;
                self.w.write(self.odometry, log, &odom)?;
                self.last_base = Some(row.base);
            } else {
                self.last_base = None;
            }
        }
        if row.t >= self.next_diag_s - 1e-9 {
            self.next_diag_s += DIAGNOSTICS_PERIOD_S;
            let mut plant =
                DiagnosticStatus::new(DiagnosticStatus::OK, "plant_sim: simulation", "offline run");
            plant.hardware_id = "farc_offline".into();
            plant.values = vec![
                KeyValue::new("gravity_mode", row.mode.as_str()),
                KeyValue::new("sim_time_s", format!("{:.6}", row.t)),
            ];
            let mut control = DiagnosticStatus::new(
                DiagnosticStatus::OK,
                "farc_controller: control",
                "offline run",
            );
            control.hardware_id = "farc_offline".into();
            control.values = PartialControlDiagnostics {
                farc_delta: Some(row.delta),
                farc_adaptive_max: Some(row.adaptive_max),
                ..Default::default()
            }
            .to_key_values()
            .into_iter()
            .map(|(k, v)| KeyValue::new(k, v))
            .collect();
            let diag = DiagnosticArray {
                header: header(""),
                status: vec![plant, control],
            };
            self.w.write(self.diagnostics, log, &diag)?;
        }
        self.k += 1;
        Ok(())
    }

    /// Closes the bag (MCAP summary, `metadata.yaml`).
    pub fn finish(self) -> Result<BagMetadata, BagError> {
        self.w.finish()
    }
}

#[cfg(test)]
mod tests {
    /// One `/diagnostics` period and one set of joint names serve both nodes in the bag, so
    /// their defaults must agree.
    #[test]
    fn both_nodes_default_to_one_diagnostics_period_and_the_same_joint_names() {
        assert_eq!(
            farc_controller::defaults::DIAGNOSTICS_PERIOD_S,
            plant_sim::defaults::DIAGNOSTICS_PERIOD_S
        );
        for n in 1..=3 {
            assert_eq!(
                farc_controller::defaults::joint_names(n),
                plant_sim::defaults::joint_names(n)
            );
        }
    }
}
