//! Turning a rosbag2 bag of a run — live over DDS (`launch_scripts/record.py`) or offline
//! (`farc_offline run --bag`) — into the paper's metrics and figures.
//!
//! What is read, by topic (names from `msgs::topics`; the reference and tracking-error
//! topics can be renamed, for a remapped or namespaced controller):
//! * `/farc_controller/tracking_error` and `/farc_controller/reference` (required): joint errors
//!   e = q_ref − q and the reference, paired by header stamp; q = q_ref − e is the state the
//!   controller used. Task-space error = ‖FK(q_ref) − FK(q)‖ with the arm's link lengths.
//! * `/effort_controller/commands` (required): the torques, for the peaks per phase and
//!   the torque in each row (the newest command received at or before the row).
//! * `/parameter_events`: the ground/space switch, the plant's `gravity_mode` change
//!   (first the plant's node, `--plant`; no event = one phase, named from the plant's
//!   `/diagnostics` `gravity_mode` when present).
//! * `/plant_sim/base_odometry` (optional): base pose in orbit; `/diagnostics`
//!   (optional): the controller's `farc_delta`, `farc_adaptive_max`, and (nodes since
//!   issue 14) its adaptive norms (`farc_theta_u_max`, `farc_theta_w_max`,
//!   `farc_theta_u_norm`, `farc_theta_w_norm`, `farc_eps_hat_max`), the window's
//!   `saturated_fraction` and the live `prediction_error_rel_rms`: one [`AdaptiveSample`]
//!   per controller status, in [`Report::adaptive`], plotted by `farc_bag analyze`. (They
//!   come from `/diagnostics`, which every recorder of the project already records, at the
//!   controller's `diagnostics_period`: 1 Hz by default, down to 100 Hz. A typed topic
//!   would give typed values at any rate, but it would be a second, non-standard channel
//!   for the same numbers; these values move over seconds, and a sliding 2 s error needs no
//!   more than a few samples a second.)
//! * every topic: count, rate, median interval and largest gap of the receive times.
//!
//! Time axis: the plant's simulated time, as seconds. Every message is placed by its receive
//! time (the bag's log time) minus the offset between receive time and `/joint_states`
//! stamp (the plant's simulated time; the smallest offset seen, i.e. the least delayed
//! sample). Two recorders of one run thus share one time axis, and a live bag lines up with
//! the offline run of the same scenario: the plant's time starts with the first command
//! (`wait_for_first_command`). Without joint states, time 0 is the first command. For an
//! offline bag the receive time is the simulated time.

use std::collections::BTreeMap;
use std::path::Path;

use msgs::topics::{
    BaseOdometryTopic, DiagnosticsTopic, EffortCommandsTopic, JointStatesTopic, PARAMETER_EVENTS,
    ReferenceTopic, Topic, TrackingErrorTopic,
};
use msgs::{
    DiagnosticArray, Float64MultiArray, JointState, Odometry, ParameterEvent, RosMessage, from_cdr,
};
use plant_sim::{ArmParams, Mode};
use rosbag2::{Bag, BagError};
use serde::Serialize;

use farc_controller::AdaptiveNorms;
use farc_controller::diagnostics::PartialControlDiagnostics;

use closed_loop::metrics::{Metrics, MetricsAcc};
use closed_loop::runner::Row;

/// What the analysis needs to know besides the bag.
#[derive(Debug, Clone)]
pub struct Options {
    /// The controller's reference topic (default `msgs::topics::REFERENCE`).
    pub reference_topic: String,
    /// The controller's tracking-error topic (default `msgs::topics::TRACKING_ERROR`).
    pub error_topic: String,
    /// Plant node, e.g. `/plant_sim` (its `gravity_mode` events mark the phases).
    pub plant: String,
    /// Joint names in the order of the figures and tables; empty = as in the messages.
    pub joints: Vec<String>,
    /// Arm (for the link lengths of the forward kinematics).
    pub arm: ArmParams,
    /// Seconds at the start of each phase left out of its "settled" metrics.
    pub skip_s: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            reference_topic: ReferenceTopic::NAME.into(),
            error_topic: TrackingErrorTopic::NAME.into(),
            plant: "/plant_sim".into(),
            joints: Vec::new(),
            arm: ArmParams::paper(),
            skip_s: 2.0,
        }
    }
}

/// Why a bag cannot be analysed.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// The bag itself is unreadable.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// A required topic is absent or empty.
    #[error("{bag}: no messages on {topic} ({what}); topics in the bag: {present}")]
    MissingTopic {
        /// The bag.
        bag: String,
        /// The topic.
        topic: String,
        /// What it is for.
        what: &'static str,
        /// The topics the bag has.
        present: String,
    },
    /// A topic carries another type than the analysis decodes.
    #[error("{bag}: topic {topic} has type {found}, expected {expected}")]
    WrongType {
        /// The bag.
        bag: String,
        /// The topic.
        topic: String,
        /// Its type in the bag.
        found: String,
        /// The type expected.
        expected: &'static str,
    },
    /// A message does not decode as its type.
    #[error("{bag}: message {index} on {topic} does not decode as {type_name}: {reason}")]
    Decode {
        /// The bag.
        bag: String,
        /// The topic.
        topic: String,
        /// Index of the message on its topic.
        index: usize,
        /// Its type.
        type_name: String,
        /// The decoder's words.
        reason: String,
    },
    /// The joint names do not match.
    #[error("{bag}: {reason}")]
    Joints {
        /// The bag.
        bag: String,
        /// What is wrong.
        reason: String,
    },
}

/// Receive-time statistics of one topic.
#[derive(Debug, Clone, Serialize)]
pub struct TopicStats {
    /// Topic name.
    pub topic: String,
    /// Message type.
    pub type_name: String,
    /// Messages.
    pub count: usize,
    /// Mean rate over the topic's own span \[Hz\] (0 with fewer than 2 messages).
    pub rate_hz: f64,
    /// Median interval between receive times \[s\].
    pub median_interval_s: f64,
    /// Largest interval \[s\] and when it ended (analysis time \[s\]).
    pub max_gap_s: f64,
    /// End of the largest gap \[s\].
    pub max_gap_at_s: f64,
    /// Intervals longer than twice the median.
    pub gaps_over_2x_median: usize,
}

/// Metrics of one phase.
#[derive(Debug, Clone, Serialize)]
pub struct PhaseMetrics {
    /// `ground` or `space` (or `unknown`).
    pub mode: String,
    /// Phase start and end \[s\].
    pub from_s: f64,
    /// Phase end \[s\].
    pub to_s: f64,
    /// Over the whole phase.
    pub all: MetricsSummary,
    /// From `from_s + skip` to the end.
    pub settled: MetricsSummary,
    /// Peak |command| per joint over the phase, at the full command rate [N m].
    pub tau_peak: Vec<f64>,
}

/// The error part of [`Metrics`], serializable.
#[derive(Debug, Clone, Serialize)]
pub struct MetricsSummary {
    /// Rows in the window.
    pub samples: usize,
    /// RMS task-space error \[m\].
    pub task_rms: f64,
    /// Max task-space error \[m\].
    pub task_max: f64,
    /// Median task-space error \[m\]: the typical error, which a short disturbance of the
    /// window (a stall of a live loop) moves little, where it moves the RMS and the max.
    pub task_median: f64,
    /// RMS joint errors \[rad\].
    pub joint_rms: Vec<f64>,
    /// Max |joint error| \[rad\].
    pub joint_max: Vec<f64>,
}

impl From<&Metrics> for MetricsSummary {
    fn from(m: &Metrics) -> Self {
        MetricsSummary {
            samples: m.samples,
            task_rms: m.task_rms,
            task_max: m.task_max,
            task_median: f64::NAN,
            joint_rms: m.joint_rms.clone(),
            joint_max: m.joint_max.clone(),
        }
    }
}

/// One status of the controller in `/diagnostics`: its adaptive state and the live
/// prediction error (`None` where the key is absent or `n/a`).
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct AdaptiveSample {
    /// Analysis time \[s\].
    pub t: f64,
    /// `delta`.
    pub delta: Option<f64>,
    /// Largest `|theta_u|`, `|theta_w|` component.
    pub theta_u_max: Option<f64>,
    pub theta_w_max: Option<f64>,
    /// Frobenius norms of `theta_u`, `theta_w`.
    pub theta_u_norm: Option<f64>,
    pub theta_w_norm: Option<f64>,
    /// Largest robust-gain estimate.
    pub eps_hat_max: Option<f64>,
    /// Largest absolute adaptive estimate (older nodes and the offline bag).
    pub adaptive_max: Option<f64>,
    /// Fraction of the status window's periods at the torque limit.
    pub saturated_fraction: Option<f64>,
    /// RMS relative prediction error of `U_hat + W_hat tau` over the controller's window.
    pub prediction_error: Option<f64>,
}

impl AdaptiveSample {
    /// From a status's key-values (`farc_controller::diagnostics`, read leniently: older
    /// nodes and the offline recorder write only some keys); `None` if it is not a
    /// controller's (no readable `farc_delta`). Non-finite values read as absent.
    fn from_status(t: f64, status: &msgs::DiagnosticStatus) -> Option<Self> {
        let p = controller_keys(std::slice::from_ref(status));
        let finite = |v: Option<f64>| v.filter(|v| v.is_finite());
        p.farc_delta.is_some().then(|| AdaptiveSample {
            t,
            delta: finite(p.farc_delta),
            theta_u_max: finite(p.farc_theta_u_max),
            theta_w_max: finite(p.farc_theta_w_max),
            theta_u_norm: finite(p.farc_theta_u_norm),
            theta_w_norm: finite(p.farc_theta_w_norm),
            eps_hat_max: finite(p.farc_eps_hat_max),
            adaptive_max: finite(p.farc_adaptive_max),
            saturated_fraction: finite(p.saturated_fraction),
            prediction_error: finite(p.prediction_error_rel_rms.flatten()),
        })
    }

    /// The number of [`AdaptiveSample::fields`].
    pub const FIELDS: usize = 9;

    /// The fields as (name, value), in a fixed order.
    pub fn fields(&self) -> [(&'static str, Option<f64>); Self::FIELDS] {
        [
            ("delta", self.delta),
            ("theta_u_max", self.theta_u_max),
            ("theta_w_max", self.theta_w_max),
            ("theta_u_norm", self.theta_u_norm),
            ("theta_w_norm", self.theta_w_norm),
            ("eps_hat_max", self.eps_hat_max),
            ("adaptive_max", self.adaptive_max),
            ("saturated_fraction", self.saturated_fraction),
            ("prediction_error", self.prediction_error),
        ]
    }
}

/// Everything the analysis found in one bag.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The bag path.
    pub bag: String,
    /// `mcap` or `sqlite3`.
    pub storage: String,
    /// Joint names, in the order of the vectors.
    pub joints: Vec<String>,
    /// Analysis time of the first and last row \[s\].
    pub span_s: (f64, f64),
    /// Time of each ground/space switch and the mode switched to.
    pub switches: Vec<(f64, String)>,
    /// The phases.
    pub phases: Vec<PhaseMetrics>,
    /// Per topic, in name order.
    pub topics: Vec<TopicStats>,
    /// Tracking-error samples without a reference of the same stamp (skipped).
    pub unpaired_errors: usize,
    /// Seconds left out at the start of each phase in its settled metrics.
    pub skip_s: f64,
    /// The controller's adaptive state and prediction error, one sample per `/diagnostics`
    /// status of the controller (empty without them).
    pub adaptive: Vec<AdaptiveSample>,
    /// The rows (one per tracking-error sample), for figures.
    #[serde(skip)]
    pub rows: Vec<Row>,
}

struct Timed<T> {
    log_ns: u64,
    msg: T,
}

fn expect_type<T: RosMessage>(bag: &Bag, topic: &str) -> Result<Option<usize>, AnalysisError> {
    match bag.topic(topic) {
        None => Ok(None),
        Some((i, t)) if t.type_name == T::TYPE_NAME => Ok(Some(i)),
        Some((_, t)) => Err(AnalysisError::WrongType {
            bag: bag.path().display().to_string(),
            topic: topic.into(),
            found: t.type_name.clone(),
            expected: T::TYPE_NAME,
        }),
    }
}

/// Decoded messages of the topics the analysis reads.
#[derive(Default)]
struct Decoded {
    errors: Vec<Timed<JointState>>,
    references: Vec<Timed<JointState>>,
    commands: Vec<Timed<Float64MultiArray>>,
    odometry: Vec<Timed<Odometry>>,
    diagnostics: Vec<Timed<DiagnosticArray>>,
    events: Vec<Timed<ParameterEvent>>,
    log_times: BTreeMap<usize, Vec<u64>>,
    /// Smallest receive time minus stamp of `/joint_states` \[ns\].
    state_offset_ns: Option<i64>,
}

fn decode_all(bag: &Bag, opts: &Options) -> Result<Decoded, AnalysisError> {
    let (err_topic, ref_topic) = (&opts.error_topic, &opts.reference_topic);
    let idx_err = expect_type::<JointState>(bag, err_topic)?;
    let idx_ref = expect_type::<JointState>(bag, ref_topic)?;
    let idx_cmd = expect_type::<Float64MultiArray>(bag, EffortCommandsTopic::NAME)?;
    let idx_odom = expect_type::<Odometry>(bag, BaseOdometryTopic::NAME)?;
    let idx_diag = expect_type::<DiagnosticArray>(bag, DiagnosticsTopic::NAME)?;
    let idx_ev = expect_type::<ParameterEvent>(bag, PARAMETER_EVENTS)?;
    let idx_js = expect_type::<JointState>(bag, JointStatesTopic::NAME)?;
    let mut d = Decoded::default();
    let mut failure: Option<AnalysisError> = None;
    let mut counts: BTreeMap<usize, usize> = BTreeMap::new();
    let bag_name = bag.path().display().to_string();
    let result = bag.for_each_message(|m| {
        d.log_times.entry(m.topic).or_default().push(m.log_time_ns);
        let index = {
            let c = counts.entry(m.topic).or_default();
            *c += 1;
            *c - 1
        };
        if failure.is_some() {
            return;
        }
        fn get<T: RosMessage>(
            m: &rosbag2::Message<'_>,
            bag: &Bag,
            bag_name: &str,
            index: usize,
        ) -> Result<Timed<T>, AnalysisError> {
            from_cdr::<T>(m.data)
                .map(|msg| Timed {
                    log_ns: m.log_time_ns,
                    msg,
                })
                .map_err(|e| AnalysisError::Decode {
                    bag: bag_name.into(),
                    topic: bag.topics()[m.topic].name.clone(),
                    index,
                    type_name: T::TYPE_NAME.into(),
                    reason: e.to_string(),
                })
        }
        let t = Some(m.topic);
        let r = if t == idx_err {
            get(&m, bag, &bag_name, index).map(|x| d.errors.push(x))
        } else if t == idx_ref {
            get(&m, bag, &bag_name, index).map(|x| d.references.push(x))
        } else if t == idx_cmd {
            get(&m, bag, &bag_name, index).map(|x| d.commands.push(x))
        } else if t == idx_odom {
            get(&m, bag, &bag_name, index).map(|x| d.odometry.push(x))
        } else if t == idx_diag {
            get(&m, bag, &bag_name, index).map(|x| d.diagnostics.push(x))
        } else if t == idx_ev {
            get(&m, bag, &bag_name, index).map(|x| d.events.push(x))
        } else if t == idx_js {
            get::<JointState>(&m, bag, &bag_name, index).map(|x| {
                let off = x.log_ns as i64 - x.msg.header.stamp.to_nanos();
                d.state_offset_ns = Some(d.state_offset_ns.map_or(off, |o| o.min(off)));
            })
        } else {
            Ok(())
        };
        if let Err(e) = r {
            failure = Some(e);
        }
    });
    result?;
    if let Some(e) = failure {
        return Err(e);
    }
    let present = || {
        bag.topics()
            .iter()
            .map(|t| t.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    for (topic, empty, what) in [
        (
            err_topic.as_str(),
            d.errors.is_empty(),
            "the controller's tracking error",
        ),
        (
            ref_topic.as_str(),
            d.references.is_empty(),
            "the controller's reference",
        ),
        (
            EffortCommandsTopic::NAME,
            d.commands.is_empty(),
            "the torque commands",
        ),
    ] {
        if empty {
            return Err(AnalysisError::MissingTopic {
                bag: bag_name.clone(),
                topic: topic.into(),
                what,
                present: present(),
            });
        }
    }
    for v in d.log_times.values_mut() {
        v.sort_unstable();
    }
    d.errors.sort_by_key(|x| x.log_ns);
    d.commands.sort_by_key(|x| x.log_ns);
    d.odometry.sort_by_key(|x| x.log_ns);
    d.diagnostics.sort_by_key(|x| x.log_ns);
    d.events.sort_by_key(|x| x.log_ns);
    Ok(d)
}

/// Positions of the wanted joints in a message's `name`, recomputed only when the names
/// change (joints are matched by name, as ros2_control does).
#[derive(Default)]
struct JointOrder {
    names: Vec<String>,
    order: Vec<usize>,
}

impl JointOrder {
    fn get(&mut self, msg: &JointState, wanted: &[String]) -> Result<Vec<usize>, String> {
        if self.order.is_empty() || self.names != msg.name {
            self.order = wanted
                .iter()
                .map(|n| {
                    msg.name
                        .iter()
                        .position(|m| m == n)
                        .ok_or_else(|| format!("joint {n} is not in {:?}", msg.name))
                })
                .collect::<Result<_, _>>()?;
            self.names = msg.name.clone();
        }
        Ok(self.order.clone())
    }
}

fn pick(values: &[f64], order: &[usize]) -> Option<Vec<f64>> {
    order.iter().map(|&i| values.get(i).copied()).collect()
}

fn topic_stats(bag: &Bag, d: &Decoded, t0: u64) -> Vec<TopicStats> {
    let mut out: Vec<TopicStats> = bag
        .topics()
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let times = d.log_times.get(&i).map(Vec::as_slice).unwrap_or(&[]);
            let mut gaps: Vec<f64> = times
                .windows(2)
                .map(|w| (w[1] - w[0]) as f64 * 1e-9)
                .collect();
            let (mut max_gap, mut max_gap_at) = (0.0, 0.0);
            for (k, g) in gaps.iter().enumerate() {
                if *g > max_gap {
                    max_gap = *g;
                    max_gap_at = (times[k + 1] as f64 - t0 as f64) * 1e-9;
                }
            }
            let span = match (times.first(), times.last()) {
                (Some(a), Some(b)) if b > a => (b - a) as f64 * 1e-9,
                _ => 0.0,
            };
            gaps.sort_by(f64::total_cmp);
            let median = gaps.get(gaps.len() / 2).copied().unwrap_or(0.0);
            TopicStats {
                topic: t.name.clone(),
                type_name: t.type_name.clone(),
                count: times.len(),
                rate_hz: if span > 0.0 {
                    (times.len() - 1) as f64 / span
                } else {
                    0.0
                },
                median_interval_s: median,
                max_gap_s: max_gap,
                max_gap_at_s: max_gap_at,
                gaps_over_2x_median: gaps.iter().filter(|g| **g > 2.0 * median).count(),
            }
        })
        .collect();
    out.sort_by(|a, b| a.topic.cmp(&b.topic));
    out
}

/// Newest element of `v` (sorted by log time) received at or before `log_ns`.
fn latest<T>(v: &[Timed<T>], log_ns: u64) -> Option<&T> {
    let k = v.partition_point(|x| x.log_ns <= log_ns);
    k.checked_sub(1).map(|k| &v[k].msg)
}

fn mode_of(s: &str) -> Option<Mode> {
    match s {
        "ground" => Some(Mode::Ground),
        "space" => Some(Mode::Space),
        _ => None,
    }
}

/// Analyses the bag at `path`.
pub fn analyse(path: &Path, opts: &Options) -> Result<Report, AnalysisError> {
    let bag = Bag::open(path)?;
    let bag_name = bag.path().display().to_string();
    let d = decode_all(&bag, opts)?;

    // Joint order: given, else the tracking error's own.
    let first = &d.errors[0].msg;
    let joints = if opts.joints.is_empty() {
        first.name.clone()
    } else {
        opts.joints.clone()
    };
    let n = joints.len();
    if n == 0 || n != opts.arm.n() {
        return Err(AnalysisError::Joints {
            bag: bag_name,
            reason: format!(
                "{n} joints {joints:?} in the tracking error, but the arm has {} links (give --joints or --arm)",
                opts.arm.n()
            ),
        });
    }

    // The end effector from the joint angles, as the plant computes it.
    let model = plant_sim::ArmModel::new(opts.arm.clone());

    let t0 = match d.state_offset_ns {
        Some(off) => off.max(0) as u64,
        None => d.commands[0].log_ns.min(d.errors[0].log_ns),
    };
    let rel = |ns: u64| (ns as f64 - t0 as f64) * 1e-9;

    // Phase boundaries from the plant's gravity_mode events.
    let plant = opts.plant.trim_end_matches('/');
    let mut switches: Vec<(f64, Mode)> = Vec::new();
    for ev in &d.events {
        if ev.msg.node != plant {
            continue;
        }
        let changed = ev
            .msg
            .changed_parameters
            .iter()
            .chain(&ev.msg.new_parameters)
            .find(|p| p.name == "gravity_mode");
        if let Some(m) = changed.and_then(|p| p.value.as_str()).and_then(mode_of) {
            switches.push((rel(ev.log_ns), m));
        }
    }
    // The mode before the first switch: the plant's diagnostics before it, else the
    // opposite of the first switch, else ground.
    let diag_mode_at = |log_ns: u64| -> Option<Mode> {
        d.diagnostics
            .iter()
            .take_while(|x| x.log_ns <= log_ns)
            .flat_map(|x| x.msg.status.iter())
            .flat_map(|s| s.values.iter())
            .filter(|kv| kv.key == "gravity_mode")
            .filter_map(|kv| mode_of(&kv.value))
            .last()
    };
    let first_switch_ns = switches
        .first()
        .map(|(t, _)| t0 + (t * 1e9).max(0.0) as u64)
        .unwrap_or(u64::MAX);
    let initial = diag_mode_at(first_switch_ns.saturating_sub(1))
        .or_else(|| {
            switches.first().map(|(_, m)| match m {
                Mode::Ground => Mode::Space,
                Mode::Space => Mode::Ground,
            })
        })
        .unwrap_or(Mode::Ground);
    let mode_at = |t: f64| {
        switches
            .iter()
            .take_while(|(ts, _)| *ts <= t)
            .last()
            .map_or(initial, |(_, m)| *m)
    };

    // Rows: one per tracking-error sample with a reference of the same stamp.
    let mut refs: BTreeMap<i64, &JointState> = BTreeMap::new();
    for r in &d.references {
        refs.insert(r.msg.header.stamp.to_nanos(), &r.msg);
    }
    let mut rows = Vec::with_capacity(d.errors.len());
    let mut unpaired = 0;
    let mut order_err = JointOrder::default();
    let mut order_ref = JointOrder::default();
    let mut cmd_len_bad = 0usize;
    for e in &d.errors {
        let Some(r) = refs.get(&e.msg.header.stamp.to_nanos()) else {
            unpaired += 1;
            continue;
        };
        let oe = order_err
            .get(&e.msg, &joints)
            .map_err(|reason| AnalysisError::Joints {
                bag: bag_name.clone(),
                reason: format!("tracking error: {reason}"),
            })?;
        let or = order_ref
            .get(r, &joints)
            .map_err(|reason| AnalysisError::Joints {
                bag: bag_name.clone(),
                reason: format!("reference: {reason}"),
            })?;
        let (Some(err_q), Some(err_qd), Some(q_ref), Some(qd_ref)) = (
            pick(&e.msg.position, &oe),
            pick(&e.msg.velocity, &oe),
            pick(&r.position, &or),
            pick(&r.velocity, &or),
        ) else {
            unpaired += 1;
            continue;
        };
        let q: Vec<f64> = q_ref.iter().zip(&err_q).map(|(a, b)| a - b).collect();
        let qd: Vec<f64> = qd_ref.iter().zip(&err_qd).map(|(a, b)| a - b).collect();
        let tau = match latest(&d.commands, e.log_ns) {
            Some(c) if c.data.len() == n => c.data.clone(),
            Some(_) => {
                cmd_len_bad += 1;
                vec![0.0; n]
            }
            None => vec![0.0; n],
        };
        let base = latest(&d.odometry, e.log_ns).map_or([0.0; 3], |o| {
            let p = &o.pose.pose;
            let th = 2.0 * p.orientation.z.atan2(p.orientation.w);
            [p.position.x, p.position.y, th]
        });
        let p = latest(&d.diagnostics, e.log_ns)
            .map_or_else(Default::default, |x| controller_keys(&x.status));
        let farc = |v: Option<f64>| v.unwrap_or(0.0);
        let t = rel(e.log_ns);
        rows.push(Row {
            t,
            ee: model.end_effector_in_base(&q),
            ee_ref: model.end_effector_in_base(&q_ref),
            q,
            qd,
            q_ref,
            qd_ref,
            tau,
            base,
            mode: mode_at(t),
            delta: farc(p.farc_delta),
            s: 0.0,
            adaptive_max: farc(p.farc_adaptive_max),
            adaptive: AdaptiveNorms {
                theta_u_max: farc(p.farc_theta_u_max),
                theta_w_max: farc(p.farc_theta_w_max),
                theta_u_norm: farc(p.farc_theta_u_norm),
                theta_w_norm: farc(p.farc_theta_w_norm),
                eps_hat_max: farc(p.farc_eps_hat_max),
                delta: farc(p.farc_delta),
            },
            analysis: None,
        });
    }
    if rows.is_empty() {
        return Err(AnalysisError::Joints {
            bag: bag_name,
            reason: "no tracking-error sample has a reference with the same stamp".into(),
        });
    }
    if cmd_len_bad > 0 {
        log_warn(&format!(
            "{cmd_len_bad} rows used a command of the wrong length (torque taken as 0)"
        ));
    }

    let end = rows.last().map_or(0.0, |r| r.t) + 1e-6;
    let start = rows[0].t;
    let mut bounds = vec![(start, initial)];
    for &(t, m) in &switches {
        if t > start && t < end && bounds.last().is_some_and(|(_, lm)| *lm != m) {
            bounds.push((t, m));
        }
    }
    let mut phases = Vec::new();
    for (k, &(from, mode)) in bounds.iter().enumerate() {
        let to = bounds.get(k + 1).map_or(end, |b| b.0);
        let window = |a: f64| {
            let mut acc = MetricsAcc::new(n, a, to);
            rows.iter().for_each(|r| acc.add(r));
            let mut summary = MetricsSummary::from(&acc.finish());
            summary.task_median = task_median(&rows, a, to);
            summary
        };
        let mut tau_peak = vec![0.0f64; n];
        for c in &d.commands {
            let t = rel(c.log_ns);
            if t >= from && t < to && c.msg.data.len() == n {
                for (p, v) in tau_peak.iter_mut().zip(&c.msg.data) {
                    *p = p.max(v.abs());
                }
            }
        }
        phases.push(PhaseMetrics {
            mode: mode.as_str().into(),
            from_s: from,
            to_s: to,
            all: window(from),
            settled: window(from + opts.skip_s),
            tau_peak,
        });
    }

    Ok(Report {
        bag: bag_name,
        storage: bag.storage().identifier().into(),
        joints,
        span_s: (start, end),
        switches: switches
            .iter()
            .map(|(t, m)| (*t, m.as_str().to_string()))
            .collect(),
        phases,
        topics: topic_stats(&bag, &d, t0),
        unpaired_errors: unpaired,
        skip_s: opts.skip_s,
        adaptive: d
            .diagnostics
            .iter()
            .flat_map(|x| {
                x.msg
                    .status
                    .iter()
                    .filter_map(move |st| AdaptiveSample::from_status(rel(x.log_ns), st))
            })
            .collect(),
        rows,
    })
}

/// The controller's diagnostics keys among `statuses`' values, as far as they hold them.
fn controller_keys(statuses: &[msgs::DiagnosticStatus]) -> PartialControlDiagnostics {
    PartialControlDiagnostics::from_key_values(
        statuses
            .iter()
            .flat_map(|s| s.values.iter())
            .map(|kv| (kv.key.as_str(), kv.value.as_str())),
    )
}

fn log_warn(s: &str) {
    eprintln!("warning: {s}");
}

impl Report {
    /// The report as Markdown tables.
    pub fn markdown(&self) -> String {
        use std::fmt::Write;
        let mut o = String::new();
        let _ = writeln!(o, "## {} ({})\n", self.bag, self.storage);
        if self.switches.is_empty() {
            let _ = writeln!(o, "No ground/space switch in the bag.\n");
        }
        for (t, m) in &self.switches {
            let _ = writeln!(o, "Switch to {m} at t = {t:.3} s.\n");
        }
        let j = &self.joints;
        let _ = writeln!(
            o,
            "| phase | window (s) | rows | task RMS (mm) | task max (mm) | {} | {} | {} |",
            j.iter()
                .map(|n| format!("{n} RMS (mrad)"))
                .collect::<Vec<_>>()
                .join(" | "),
            j.iter()
                .map(|n| format!("{n} max (mrad)"))
                .collect::<Vec<_>>()
                .join(" | "),
            j.iter()
                .map(|n| format!("{n} peak τ (N·m)"))
                .collect::<Vec<_>>()
                .join(" | "),
        );
        let _ = writeln!(o, "|{}", "---|".repeat(5 + 3 * j.len()));
        for p in &self.phases {
            for (label, m, from) in [
                ("all", &p.all, p.from_s),
                ("settled", &p.settled, p.from_s + self.skip_s),
            ] {
                let _ = writeln!(
                    o,
                    "| {} ({label}) | [{:.2}, {:.2}) | {} | {:.4} | {:.4} | {} | {} | {} |",
                    p.mode,
                    from,
                    p.to_s,
                    m.samples,
                    m.task_rms * 1e3,
                    m.task_max * 1e3,
                    m.joint_rms
                        .iter()
                        .map(|v| format!("{:.4}", v * 1e3))
                        .collect::<Vec<_>>()
                        .join(" | "),
                    m.joint_max
                        .iter()
                        .map(|v| format!("{:.4}", v * 1e3))
                        .collect::<Vec<_>>()
                        .join(" | "),
                    p.tau_peak
                        .iter()
                        .map(|v| format!("{v:.1}"))
                        .collect::<Vec<_>>()
                        .join(" | "),
                );
            }
        }
        let _ = writeln!(
            o,
            "\n| topic | type | messages | rate (Hz) | median interval (ms) | max gap (ms) at t (s) | gaps > 2× median |"
        );
        let _ = writeln!(o, "|---|---|---|---|---|---|---|");
        for t in &self.topics {
            let _ = writeln!(
                o,
                "| {} | {} | {} | {:.1} | {:.3} | {:.3} at {:.3} | {} |",
                t.topic,
                t.type_name,
                t.count,
                t.rate_hz,
                t.median_interval_s * 1e3,
                t.max_gap_s * 1e3,
                t.max_gap_at_s,
                t.gaps_over_2x_median
            );
        }
        if self
            .adaptive
            .iter()
            .any(|a| a.fields().iter().any(|f| f.1.is_some()))
        {
            let _ = writeln!(
                o,
                "\nController adaptive state and prediction error ({} `/diagnostics` statuses):\n",
                self.adaptive.len()
            );
            let _ = writeln!(o, "| value | first | min | max | last |");
            let _ = writeln!(o, "|---|---|---|---|---|");
            for k in 0..AdaptiveSample::FIELDS {
                let vals: Vec<f64> = self
                    .adaptive
                    .iter()
                    .filter_map(|a| a.fields()[k].1)
                    .collect();
                let (Some(first), Some(last)) = (vals.first(), vals.last()) else {
                    continue;
                };
                let min = vals.iter().copied().fold(f64::INFINITY, f64::min);
                let max = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let _ = writeln!(
                    o,
                    "| {} | {first:.4e} | {min:.4e} | {max:.4e} | {last:.4e} |",
                    self.adaptive[0].fields()[k].0
                );
            }
        }
        if self.unpaired_errors > 0 {
            let _ = writeln!(
                o,
                "\n{} tracking-error samples had no reference of the same stamp (skipped).",
                self.unpaired_errors
            );
        }
        o
    }

    /// Rows of the phase `k`.
    pub fn phase_rows(&self, k: usize) -> &[Row] {
        let p = &self.phases[k];
        let a = self.rows.partition_point(|r| r.t < p.from_s - 1e-9);
        let b = self.rows.partition_point(|r| r.t < p.to_s - 1e-9);
        &self.rows[a..b]
    }
}

/// Median of the task-space error norm over the rows in `[from, to)` (the window rule of
/// [`MetricsAcc`]) \[m\]; NaN for an empty window.
fn task_median(rows: &[Row], from: f64, to: f64) -> f64 {
    let mut e: Vec<f64> = rows
        .iter()
        .filter(|r| r.t >= from - 1e-9 && r.t < to - 1e-9)
        .map(Row::task_error)
        .collect();
    if e.is_empty() {
        return f64::NAN;
    }
    e.sort_by(f64::total_cmp);
    let k = e.len() / 2;
    if e.len() % 2 == 1 {
        e[k]
    } else {
        0.5 * (e[k - 1] + e[k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::topics::Topic;
    use msgs::{DiagnosticStatus, Header, KeyValue, Time};
    use rosbag2::{McapBagWriter, QosProfile};

    fn qos<T: Topic>() -> [QosProfile; 1] {
        [QosProfile::from_msgs(&T::WRITER_QOS)]
    }

    /// A bag as a live run records it: reference and tracking error at 100 Hz, commands,
    /// and every 0.5 s a `/diagnostics` array with a plant status and a controller status
    /// whose adaptive keys follow known laws of time (`prediction_error_rel_rms` is `n/a`
    /// in the first status, as the node says before the arm moves).
    fn write_bag(dir: &Path) {
        let mut w = McapBagWriter::create(dir).unwrap();
        let err = w
            .add_topic::<JointState>(TrackingErrorTopic::NAME, &qos::<TrackingErrorTopic>())
            .unwrap();
        let rf = w
            .add_topic::<JointState>(ReferenceTopic::NAME, &qos::<ReferenceTopic>())
            .unwrap();
        let cmd = w
            .add_topic::<Float64MultiArray>(
                EffortCommandsTopic::NAME,
                &qos::<EffortCommandsTopic>(),
            )
            .unwrap();
        let diag = w
            .add_topic::<DiagnosticArray>(DiagnosticsTopic::NAME, &qos::<DiagnosticsTopic>())
            .unwrap();
        let names = vec!["joint1".to_string(), "joint2".to_string()];
        for k in 0..300u64 {
            let ns = k * 10_000_000;
            let js = |p: Vec<f64>| JointState {
                header: Header::new(Time::from_nanos(ns as i64), ""),
                name: names.clone(),
                position: p,
                velocity: vec![0.0, 0.0],
                effort: vec![],
            };
            w.write(rf, ns, &js(vec![-0.9, 1.9])).unwrap();
            w.write(err, ns, &js(vec![1e-3, -1e-3])).unwrap();
            let c = Float64MultiArray {
                data: vec![10.0, -5.0],
                ..Default::default()
            };
            w.write(cmd, ns, &c).unwrap();
            if k % 50 == 0 {
                let i = (k / 50) as f64;
                let mut plant = DiagnosticStatus::new(DiagnosticStatus::OK, "plant", "");
                plant.values = vec![KeyValue::new("gravity_mode", "ground")];
                let mut ctl = DiagnosticStatus::new(DiagnosticStatus::OK, "controller", "");
                let pred = if k == 0 {
                    "n/a".to_string()
                } else {
                    format!("{:.6e}", 1.0 / (1.0 + i))
                };
                ctl.values = vec![
                    KeyValue::new("farc_delta", format!("{:.6}", 1.0 - 0.01 * i)),
                    KeyValue::new("farc_adaptive_max", format!("{:.6}", 3.0 * i)),
                    KeyValue::new("saturated_fraction", format!("{:.4}", 0.1 * i)),
                    KeyValue::new("farc_theta_u_max", format!("{:.6e}", 2.0 * i)),
                    KeyValue::new("farc_theta_w_max", format!("{:.6e}", 0.5 * i)),
                    KeyValue::new("farc_theta_u_norm", format!("{:.6e}", 3.0 * i)),
                    KeyValue::new("farc_theta_w_norm", format!("{:.6e}", 0.7 * i)),
                    KeyValue::new("farc_eps_hat_max", format!("{:.6e}", 1e-3 * i)),
                    KeyValue::new("prediction_error_rel_rms", pred),
                ];
                let msg = DiagnosticArray {
                    header: Header::new(Time::from_nanos(ns as i64), ""),
                    status: vec![plant, ctl],
                };
                w.write(diag, ns, &msg).unwrap();
            }
        }
        w.finish().unwrap();
    }

    /// `got` is `want` to the 7 significant digits the node prints.
    fn near(got: Option<f64>, want: f64) {
        let g = got.expect("a value");
        assert!(
            (g - want).abs() <= 1e-6 * want.abs().max(1e-3),
            "{g} != {want}"
        );
    }

    #[test]
    fn task_median_is_the_typical_error_which_a_short_burst_leaves_where_the_rms_is_not() {
        let row = |t: f64, e: f64| Row {
            ee: [e, 0.0],
            ..Row::at_rest(t)
        };
        // 1 mm for 100 samples at 100 Hz, 5 of them (a 50 ms stall) at 50 mm.
        let rows: Vec<Row> = (0..100)
            .map(|k| {
                row(
                    k as f64 * 0.01,
                    if (40..45).contains(&k) { 0.05 } else { 1e-3 },
                )
            })
            .collect();
        assert_eq!(task_median(&rows, 0.0, 1.0), 1e-3);
        let rms = closed_loop::metrics::metrics(&rows, 0.0, 1.0).task_rms;
        assert!(rms > 10.0 * 1e-3, "{rms}");
        // Half-open windows, as MetricsAcc's; even counts take the mean of the middle two.
        assert_eq!(task_median(&rows, 0.40, 0.42), 0.05);
        assert_eq!(task_median(&rows, 0.39, 0.41), 0.5 * (1e-3 + 0.05));
        assert!(task_median(&rows, 2.0, 3.0).is_nan());
    }

    #[test]
    fn the_controller_adaptive_state_and_prediction_error_come_out_of_diagnostics() {
        let dir =
            std::env::temp_dir().join(format!("farc-analysis-{}-adaptive", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        write_bag(&dir);
        let report = analyse(&dir, &Options::default()).unwrap();
        // One sample per controller status (the plant's status is not one).
        assert_eq!(report.adaptive.len(), 6);
        for (k, a) in report.adaptive.iter().enumerate() {
            let i = k as f64;
            assert!((a.t - 0.5 * i).abs() < 1e-9, "{}", a.t);
            near(a.delta, 1.0 - 0.01 * i);
            near(a.theta_u_max, 2.0 * i);
            near(a.theta_w_max, 0.5 * i);
            near(a.theta_u_norm, 3.0 * i);
            near(a.theta_w_norm, 0.7 * i);
            near(a.eps_hat_max, 1e-3 * i);
            near(a.adaptive_max, 3.0 * i);
            near(a.saturated_fraction, 0.1 * i);
            let want = (k > 0).then(|| format!("{:.6e}", 1.0 / (1.0 + i)).parse().unwrap());
            assert_eq!(a.prediction_error, want, "n/a is None, numbers parse");
        }
        // Each row carries the norms of the newest status at or before it.
        let row = report.rows.iter().find(|r| r.t >= 1.25).unwrap();
        near(Some(row.adaptive.theta_w_norm), 0.7 * 2.0);
        near(Some(row.adaptive.delta), 1.0 - 0.02);
        assert!(
            report
                .markdown()
                .contains("| prediction_error | 5.0000e-1 |")
        );
        // The figure is drawn.
        let png = dir.join("adaptive.png");
        crate::plots::adaptive_figure(&png, "test", &[("bag", &report.adaptive)]).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_bag_without_the_new_keys_has_samples_without_values() {
        // Older nodes and the offline bag write only farc_delta and farc_adaptive_max.
        let st = DiagnosticStatus {
            values: vec![
                KeyValue::new("farc_delta", "0.5"),
                KeyValue::new("farc_adaptive_max", "2.0"),
            ],
            ..DiagnosticStatus::new(DiagnosticStatus::OK, "c", "")
        };
        let a = AdaptiveSample::from_status(1.0, &st).unwrap();
        assert_eq!((a.delta, a.adaptive_max), (Some(0.5), Some(2.0)));
        assert_eq!((a.theta_u_norm, a.prediction_error), (None, None));
        let plant = DiagnosticStatus::new(DiagnosticStatus::OK, "p", "");
        assert!(AdaptiveSample::from_status(1.0, &plant).is_none());
    }
}
