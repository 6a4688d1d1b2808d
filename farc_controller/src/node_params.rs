//! The controller node's parameters: one declaration table (name, type, default, range,
//! read-only flag, description) and the typed, validated configuration built from it.
//!
//! Every parameter is declared here and nowhere else; `ros2 param describe` shows these
//! descriptions and ranges. Read-only parameters can only be set at start-up
//! (`--ros-args -p name:=value` or `--params-file`).

use crate::law::IntegralAction;
use crate::pd::GravityLink;
use crate::trajectory::{Circle, Elbow, JointHold};
use crate::{FarcParams, FuzzyConfig, PdParams, Robustness, TrajectoryConfig};
use crate::{defaults, law};
use ros_conventions::params::Value as V;
use ros_conventions::params::{ParamDecl, ParameterStore, Validator};

/// Which law drives the arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerKind {
    /// FARC with Table 2's gains, bounded by construction (`Robustness::bounded`).
    Farc,
    /// FARC exactly as printed (Eqs. 29-34, Table 2's epsilon = 0.001, no projections);
    /// the other `farc.*` gains apply.
    FarcPrinted,
    /// The default: the learning variant (`FarcParams::learning_for` the node's
    /// trajectory: composite adaptation, W_hat kept positive definite, fuzzy sets over the
    /// trajectory's range, integral action, beta Lambda = 2000); its gains are the
    /// `learning.*` parameters, the `farc.*` and `fuzzy.*` ones do not apply.
    FarcLearning,
    Pd,
}

impl ControllerKind {
    /// Every kind, in the order the `controller` parameter lists them.
    pub const ALL: [ControllerKind; 4] = [
        ControllerKind::FarcLearning,
        ControllerKind::Farc,
        ControllerKind::FarcPrinted,
        ControllerKind::Pd,
    ];

    /// Its value of the `controller` parameter (and of the `controller` diagnostic).
    pub fn as_str(self) -> &'static str {
        match self {
            ControllerKind::Farc => "farc",
            ControllerKind::FarcPrinted => "farc-printed",
            ControllerKind::FarcLearning => "farc-learning",
            ControllerKind::Pd => "pd",
        }
    }

    /// The kind named `s`, if any.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.as_str() == s)
    }
}

/// The controller's own belief about gravity; only the PD baseline's gravity term uses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GravityMode {
    Ground,
    Space,
}

impl GravityMode {
    /// Its value of the `gravity_mode` parameter (and diagnostic).
    pub fn as_str(self) -> &'static str {
        match self {
            GravityMode::Ground => "ground",
            GravityMode::Space => "space",
        }
    }

    /// The mode named `s`, if any.
    pub fn parse(s: &str) -> Option<Self> {
        [GravityMode::Ground, GravityMode::Space]
            .into_iter()
            .find(|m| m.as_str() == s)
    }
}

/// What starts a control step in real time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// A fixed-rate loop on absolute deadlines (ros2_control's way); the state used is the
    /// freshest at each tick, so it waits up to one period for the tick.
    Timer,
    /// A step as soon as a new joint state arrives (lowest state-to-command latency); the
    /// rate follows the state publisher, `rate_hz` only paces zero torque when stale.
    State,
}

/// The typed configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    pub controller: ControllerKind,
    pub gravity_mode: GravityMode,
    pub rate_hz: u32,
    pub joints: Vec<String>,
    pub state_timeout_s: f64,
    pub use_sim_time: bool,
    pub trigger: Trigger,
    pub monitor_every: u32,
    pub diagnostics_period_s: f64,
    pub spin_margin_us: u32,
    /// Bandwidth `a` of the prediction monitor's filter `a / (s + a)` [rad/s].
    pub prediction_bandwidth_rad_s: f64,
    /// Window of the prediction monitor's RMS relative error \[s\].
    pub prediction_window_s: f64,
    pub farc: FarcParams,
    pub pd: PdParams,
    pub trajectory: TrajectoryConfig,
}

/// The largest value of the unbounded ranges.
const BIG: f64 = 1e9;

ros_conventions::declare_parameters! {
    /// The controller node's parameters as declared (names, types, defaults, ranges,
    /// descriptions: the only place they are spelled), read as typed values; [`Config`] is
    /// built and validated from them. Defaults: the learning variant on the Table 2 circle;
    /// the `farc.*` gains are Table 2's with the bounded variant's departures
    /// (`docs/paper-notes.md`); the paper's PD.
    pub struct Params, mod names {
        controller: String = ("controller", ControllerKind::FarcLearning.as_str().to_string(), "Control law: farc-learning (the default: composite adaptation on the prediction error, W_hat kept positive definite, fuzzy sets over the trajectory's range, integral action, beta Lambda = 2000 N m/rad: docs/paper-notes.md, L1-L14; its gains are the learning.* parameters, the farc.* and fuzzy.* ones do not apply), farc (fuzzy adaptive robust with Table 2's gains, bounded by construction; beta Lambda = 25 000 N m/rad chatters at the torque limit after the thread stalls of a machine without real-time scheduling, L11), farc-printed (Eqs. 29-34 exactly as printed, Table 2's epsilon = 0.001, no projections; farc.delta_min, eps_hat_max, theta_max, theta_leakage, freeze_when_saturated and epsilon do not apply) or pd (the paper's PD baseline).")
            .constraints("one of: farc-learning, farc, farc-printed, pd");
        gravity_mode: String = (
            "gravity_mode",
            GravityMode::Ground.as_str().to_string(),
            "Gravity the controller assumes: ground or space. Only the PD baseline's gravity term follows it; the FARC law is unchanged by it (the paper's point).",
        )
        .constraints("one of: ground, space");
        rate_hz: i64 = ("rate_hz", defaults::RATE_HZ.into(), "Control rate [Hz]; the loop sleeps to absolute deadlines.")
            .integer_range(1, 20_000, 0)
            .read_only();
        joints: Vec<String> = (
            "joints",
            defaults::joint_names(2),
            "Joint names, in command order: /joint_states is matched by these names; data[i] of each command is for joints[i].",
        )
        .read_only();
        state_timeout: f64 = (
            "state_timeout",
            defaults::STATE_TIMEOUT_S,
            "A joint state older than this [s] (by receive time) is stale: the controller then publishes zero torque until fresh state returns.",
        )
        .float_range(1e-4, 10.0, 0.0);
        use_sim_time: bool = (
            "use_sim_time",
            false,
            "Follow /clock (rosgraph_msgs/Clock) instead of the wall clock; control steps are then triggered by joint states whose stamps reach each period's deadline.",
        )
        .read_only();
        trigger: String = (
            "trigger",
            "timer".to_string(),
            "What starts a control step in real time: timer (fixed rate on absolute deadlines, as ros2_control; a tick steps the law on a new joint state and repeats the last torque when none came since the last step) or state (as soon as a joint state arrives: lower latency, rate set by the state publisher).",
        )
        .constraints("one of: timer, state")
        .read_only();
        monitor_every: i64 = (
            "monitor_every",
            defaults::MONITOR_EVERY.into(),
            "Publish the reference and tracking error every this many control periods.",
        )
        .integer_range(1, 100_000, 0);
        diagnostics_period: f64 = ("diagnostics_period", defaults::DIAGNOSTICS_PERIOD_S, "Period of /diagnostics [s].").float_range(0.01, 3600.0, 0.0);
        spin_margin_us: i64 = (
            "spin_margin_us",
            defaults::SPIN_MARGIN_US.into(),
            "Busy-wait this long before each deadline instead of sleeping [us] (wake-up precision against CPU).",
        )
        .integer_range(0, 1000, 0)
        .read_only();
        torque_limit: Vec<f64> = (
            "torque_limit",
            vec![defaults::TORQUE_LIMIT_NM; 2],
            "Per-joint torque limit [N m], one per joint, as a real actuator has; 0 = no limit (the paper's setting: far from the reference the unlimited law asks for kN m).",
        )
        .float_range(0.0, BIG, 0.0);
        // FARC, Table 2.
        farc_alpha: Vec<f64> = ("farc.alpha", FarcParams::paper(2).alpha, "alpha, diagonal, one per joint [1/s] (Table 2: 500).").float_range(1e-9, BIG, 0.0);
        farc_beta: f64 = ("farc.beta", FarcParams::paper(2).beta, "beta (Table 2: 500).").float_range(1e-9, BIG, 0.0);
        farc_lambda: Vec<f64> = ("farc.lambda", FarcParams::paper(2).lambda, "Lambda, diagonal, one per joint [1/s] (Table 2: 50).").float_range(1e-9, BIG, 0.0);
        farc_lambda_u: f64 = ("farc.lambda_u", FarcParams::paper(2).lambda_u, "Adaptation rate of theta_u, Eq. 29 (Table 2: 5).").float_range(0.0, BIG, 0.0);
        farc_lambda_w: f64 = ("farc.lambda_w", FarcParams::paper(2).lambda_w, "Adaptation rate of theta_w, Eq. 30 (Table 2: 5).").float_range(1e-9, BIG, 0.0);
        farc_epsilon: f64 = (
            "farc.epsilon",
            FarcParams::paper(2).epsilon,
            "epsilon of Eqs. 26 and 28 (Table 2 prints 0.001; default 0.1 for delay and noise robustness, docs/paper-notes.md).",
        )
        .float_range(1e-12, BIG, 0.0);
        farc_eta0: f64 = ("farc.eta0", FarcParams::paper(2).eta0, "Adaptation rate of the robust gains, Eqs. 31-33 (Table 2: 0.001).").float_range(0.0, BIG, 0.0);
        farc_lambda0: f64 = ("farc.lambda0", FarcParams::paper(2).lambda0, "Adaptation rate of delta, Eq. 34 (Table 2: 0.001).").float_range(0.0, BIG, 0.0);
        farc_delta0: f64 = ("farc.delta0", FarcParams::paper(2).delta0, "delta(0) (Table 2: 1).").float_range(1e-12, BIG, 0.0).read_only();
        farc_delta_min: f64 = ("farc.delta_min", FarcParams::paper(2).robustness.delta_min, "Lower bound on delta; 0 = as printed (delta may cross zero).").float_range(0.0, BIG, 0.0);
        farc_eps_hat_max: f64 = ("farc.eps_hat_max", unbound(FarcParams::paper(2).robustness.eps_hat_max), "Upper bound on each robust-gain estimate; 0 = none (as printed).").float_range(0.0, BIG, 0.0);
        farc_theta_max: f64 = ("farc.theta_max", unbound(FarcParams::paper(2).robustness.theta_max), "Bound on the norm of each theta row; 0 = none (as printed).").float_range(0.0, BIG, 0.0);
        farc_theta_leakage: f64 = ("farc.theta_leakage", FarcParams::paper(2).robustness.theta_leakage, "Leakage rate on theta [1/s]; 0 = as printed.").float_range(0.0, BIG, 0.0);
        farc_freeze_when_saturated: bool = (
            "farc.freeze_when_saturated",
            FarcParams::paper(2).robustness.freeze_when_saturated,
            "Stop adapting theta while the torque is limited (anti-windup).",
        );
        // The learning variant's gains (controller farc-learning; its fuzzy partition follows
        // the trajectory's range, docs/paper-notes.md L5, and is not a parameter).
        learning_alpha: Vec<f64> = ("learning.alpha", vec![law::LEARNING_ALPHA; 2], "farc-learning: alpha, diagonal, one per joint [1/s] (docs/paper-notes.md, the learning variant).").float_range(0.0, BIG, 0.0);
        learning_beta: f64 = ("learning.beta", law::LEARNING_BETA, "farc-learning: beta; beta Lambda is the feedback stiffness per unit inertia (default 80 x 25 = 2000 N m/rad).").float_range(1e-9, BIG, 0.0);
        learning_lambda: Vec<f64> = ("learning.lambda", vec![law::LEARNING_LAMBDA; 2], "farc-learning: Lambda, diagonal, one per joint [1/s].").float_range(1e-9, BIG, 0.0);
        learning_lambda_tracking: f64 = ("learning.lambda_tracking", law::LEARNING_LAMBDA_TRACKING, "farc-learning: tracking-error adaptation rates lambda_u = lambda_w (Eqs. 29-30).").float_range(0.0, BIG, 0.0);
        learning_composite_gain: f64 = ("learning.composite_gain", law::LEARNING_COMPOSITE_GAIN, "farc-learning: normalized gain gamma [1/s] of the prediction-error update (Eq. L4); gamma dt <= 1.").float_range(0.0, BIG, 0.0);
        learning_integral_rate: f64 = ("learning.integral_rate", law::LEARNING_INTEGRAL_RATE, "farc-learning: Lambda_I [1/s^2] of the integral action r = ed + Lambda e + Lambda_I z, z = integral of e (docs/paper-notes.md, L14; default Lambda^2 / 2); 0 = none.").float_range(0.0, BIG, 0.0);
        learning_integral_limit: f64 = ("learning.integral_limit", law::LEARNING_INTEGRAL_LIMIT, "farc-learning: bound on each |z_i| [rad s] of the integral action (anti-windup; z is also held while the torque is limited).").float_range(1e-9, BIG, 0.0);
        learning_torque_scale: f64 = ("learning.torque_scale", law::LEARNING_TORQUE_SCALE, "farc-learning: torque scale tau_s [N m] of the normalization (Eq. L4).").float_range(1e-9, BIG, 0.0);
        learning_outlier_threshold: f64 = ("learning.outlier_threshold", law::LEARNING_OUTLIER_THRESHOLD, "farc-learning: a prediction error above this [rad/s^2] is an outlier and is not learned from (Eq. L3).").float_range(1e-9, BIG, 0.0);
        learning_filter_bandwidth: f64 = ("learning.filter_bandwidth", law::LEARNING_FILTER_BANDWIDTH, "farc-learning: bandwidth a [rad/s] of the filter a/(s+a) of the prediction error (Eq. L1).").float_range(1e-3, 1e4, 0.0).read_only();
        fuzzy_centres: Vec<f64> = (
            "fuzzy.centres",
            vec![-4.0, 0.0, 4.0],
            "Centres of the Gaussian sets on every fuzzy input (Table 2: -4, 0, 4) [rad, rad/s].",
        )
        .read_only();
        fuzzy_width: f64 = ("fuzzy.width", 2.0, "Width of every Gaussian set (Table 2: 2).").float_range(1e-9, BIG, 0.0).read_only();
        fuzzy_inputs: Vec<i64> = (
            "fuzzy.inputs",
            vec![0, 1, 2, 3],
            "Which signals of x = [q_1..q_n, qd_1..qd_n] feed the approximators (indices; Table 2: all).",
        )
        .integer_range(0, 63, 0)
        .read_only();
        // Live prediction error of the FARC model (farc_controller::prediction).
        prediction_filter_bandwidth: f64 = (
            "prediction.filter_bandwidth",
            defaults::PREDICTION_FILTER_BANDWIDTH_RAD_S,
            "Bandwidth a [rad/s] of the low-pass a/(s+a) through which both the measured acceleration (as a (qd - H[qd])) and the model's U_hat + W_hat tau pass before they are compared in /diagnostics (prediction_error_rel_rms).",
        )
        .float_range(1e-3, 1e4, 0.0)
        .read_only();
        prediction_window: f64 = (
            "prediction.window",
            defaults::PREDICTION_WINDOW_S,
            "Sliding window of the RMS relative prediction error in /diagnostics [s] (in control periods at rate_hz).",
        )
        .float_range(1e-3, 3600.0, 0.0)
        .read_only();
        // PD baseline.
        pd_kp: Vec<f64> = ("pd.kp", PdParams::paper().kp, "PD proportional gain per joint [N m/rad] (paper: 250).").float_range(0.0, BIG, 0.0);
        pd_kd: Vec<f64> = ("pd.kd", PdParams::paper().kd, "PD derivative gain per joint [N m s/rad] (paper: 25).").float_range(0.0, BIG, 0.0);
        // The PD's own gravity model (it is a model-based baseline): it cannot read the
        // plant's arm file or `gravity`, so it is told them, as the offline runner does
        // (closed_loop::cases::pd_gravity_model).
        pd_gravity: Vec<f64> = (
            "pd.gravity",
            PdParams::paper().gravity_model.gravity.to_vec(),
            "Gravity the PD's gravity term compensates, in the arm's base frame [m/s^2] (x, y): set it to the plant's (its `gravity` parameter or arm file, rotated by the base's mount attitude); Moon [0, -1.62], Mars [0, -3.71].",
        );
        pd_link_masses: Vec<f64> = (
            "pd.link_masses",
            PdParams::paper().gravity_model.links.iter().map(|l| l.mass).collect(),
            "Link masses of the PD's gravity model, base to tip [kg] (Table 1: 4, 3); one per joint.",
        )
        .float_range(0.0, BIG, 0.0);
        pd_link_com: Vec<f64> = (
            "pd.link_com",
            PdParams::paper().gravity_model.links.iter().map(|l| l.a).collect(),
            "Joint to centre of mass of each link of the PD's gravity model [m] (Table 1: 0.5, 0.5); one per joint.",
        );
        pd_link_lengths: Vec<f64> = (
            "pd.link_lengths",
            PdParams::paper().gravity_model.links.iter().map(|l| l.length).collect(),
            "Joint to next joint of each link of the PD's gravity model [m] (Table 1: 1, 1); one per joint.",
        );
        // Trajectory.
        trajectory_kind: String = ("trajectory.kind", "circle".to_string(), "Reference: circle (Table 2, task space via IK) or hold (constant joint target).")
            .constraints("one of: circle, hold")
            .read_only();
        trajectory_centre: Vec<f64> = ("trajectory.centre", Circle::default().centre.to_vec(), "Circle centre in the arm's base frame (origin J1) [m].").read_only();
        trajectory_radius: f64 = ("trajectory.radius", Circle::default().radius, "Circle radius [m].").float_range(0.0, 100.0, 0.0).read_only();
        trajectory_omega: f64 = ("trajectory.omega", Circle::default().omega, "Angular rate on the circle [rad/s] (Table 2: 0.5 pi).").read_only();
        trajectory_link_lengths: Vec<f64> = ("trajectory.link_lengths", Circle::default().link_lengths.to_vec(), "Link lengths for the inverse kinematics [m].").read_only();
        trajectory_elbow: String = ("trajectory.elbow", "positive".to_string(), "IK branch: positive (q2 > 0) or negative.")
            .constraints("one of: positive, negative")
            .read_only();
        trajectory_hold_q: Vec<f64> = ("trajectory.hold_q", vec![0.0, 0.0], "Joint target for trajectory.kind = hold [rad].").read_only();
    }
}

/// The declaration table ([`Params`]).
pub fn declarations() -> Vec<ParamDecl> {
    Params::declarations()
}

/// A value source: the store, possibly with proposed changes on top.
pub trait Source {
    fn get(&self, name: &str) -> Option<V>;
}

impl Source for ParameterStore {
    fn get(&self, name: &str) -> Option<V> {
        ParameterStore::get(self, name)
    }
}

/// The store with proposed changes overlaid.
pub struct Overlay<'a> {
    pub base: &'a ParameterStore,
    pub changes: &'a [(String, V)],
}

impl Source for Overlay<'_> {
    fn get(&self, name: &str) -> Option<V> {
        self.base.get_after(self.changes, name)
    }
}

fn per_joint(name: &str, v: Vec<f64>, n: usize) -> Result<Vec<f64>, String> {
    if v.len() == n {
        Ok(v)
    } else {
        Err(format!(
            "parameter '{name}' needs one value per joint ({n}), got {}",
            v.len()
        ))
    }
}

/// 0 means "no bound" for the optional bounds.
fn bound(v: f64) -> f64 {
    if v == 0.0 { f64::INFINITY } else { v }
}

/// The parameter value of a bound: `inf` (none) is declared as 0.
fn unbound(v: f64) -> f64 {
    if v.is_infinite() { 0.0 } else { v }
}

impl Config {
    /// Build and validate the whole configuration. The error names the parameter.
    pub fn from_source(src: &dyn Source) -> Result<Config, String> {
        let p = Params::read(&|name| src.get(name))?;
        let joints = p.joints;
        let n = joints.len();
        if n == 0 {
            return Err("parameter 'joints' needs at least one joint".into());
        }
        if let Some(dup) = joints
            .iter()
            .enumerate()
            .find(|(i, j)| joints[..*i].contains(j))
        {
            return Err(format!("parameter 'joints' names '{}' twice", dup.1));
        }
        let controller = match ControllerKind::parse(&p.controller) {
            Some(k) => k,
            None => {
                let other = &p.controller;
                return Err(format!(
                    "controller must be 'farc-learning', 'farc', 'farc-printed' or 'pd', got '{other}'"
                ));
            }
        };
        let gravity_mode = match GravityMode::parse(&p.gravity_mode) {
            Some(m) => m,
            None => {
                let other = &p.gravity_mode;
                return Err(format!(
                    "gravity_mode must be 'ground' or 'space', got '{other}'"
                ));
            }
        };
        let limit: Vec<f64> = per_joint(names::torque_limit, p.torque_limit, n)?
            .into_iter()
            .map(bound)
            .collect();
        let inputs: Vec<usize> = p.fuzzy_inputs.iter().map(|&i| i as usize).collect();
        let fuzzy = FuzzyConfig::uniform(inputs, &p.fuzzy_centres, p.fuzzy_width);
        let mut farc = FarcParams::paper(n);
        farc.alpha = per_joint(names::farc_alpha, p.farc_alpha, n)?;
        farc.beta = p.farc_beta;
        farc.lambda = per_joint(names::farc_lambda, p.farc_lambda, n)?;
        farc.lambda_u = p.farc_lambda_u;
        farc.lambda_w = p.farc_lambda_w;
        farc.epsilon = p.farc_epsilon;
        farc.eta0 = p.farc_eta0;
        farc.lambda0 = p.farc_lambda0;
        farc.delta0 = p.farc_delta0;
        farc.robustness.delta_min = p.farc_delta_min;
        farc.robustness.eps_hat_max = bound(p.farc_eps_hat_max);
        farc.robustness.theta_max = bound(p.farc_theta_max);
        farc.robustness.theta_leakage = p.farc_theta_leakage;
        farc.robustness.freeze_when_saturated = p.farc_freeze_when_saturated;
        farc.fuzzy_u = fuzzy.clone();
        farc.fuzzy_w = fuzzy;
        farc.torque_limit = limit.clone();
        if controller == ControllerKind::FarcPrinted {
            farc.epsilon = FarcParams::paper_as_printed(n).epsilon;
            farc.robustness = Robustness::as_printed();
        }
        farc.validate().map_err(|e| e.to_string())?;
        let mut pd = PdParams::paper();
        pd.kp = per_joint(names::pd_kp, p.pd_kp, n)?;
        pd.kd = per_joint(names::pd_kd, p.pd_kd, n)?;
        pd.torque_limit = limit.clone();
        pd.gravity_compensation = gravity_mode == GravityMode::Ground;
        let g = p.pd_gravity;
        if g.len() != 2 {
            return Err(format!(
                "parameter 'pd.gravity' needs two values (x, y) [m/s^2], got {}",
                g.len()
            ));
        }
        pd.gravity_model.gravity = [g[0], g[1]];
        let (masses, com, lengths) = (p.pd_link_masses, p.pd_link_com, p.pd_link_lengths);
        if [masses.len(), com.len(), lengths.len()] == [n; 3] {
            pd.gravity_model.links = (0..n)
                .map(|i| GravityLink {
                    a: com[i],
                    length: lengths[i],
                    mass: masses[i],
                })
                .collect();
        } else {
            if controller == ControllerKind::Pd && gravity_mode == GravityMode::Ground {
                return Err(format!(
                    "the PD baseline's gravity model needs one value per joint ({n}) in pd.link_masses, pd.link_com and pd.link_lengths (got {}, {}, {}); or use gravity_mode 'space' or controller 'farc'",
                    masses.len(),
                    com.len(),
                    lengths.len()
                ));
            }
            // Not used: a placeholder of the right size, no gravity term.
            pd.gravity_model.links = vec![pd.gravity_model.links[0]; n];
            pd.gravity_compensation = false;
        }
        pd.validate().map_err(|e| e.to_string())?;
        let trajectory = match p.trajectory_kind.as_str() {
            "circle" => {
                let (centre, ll) = (&p.trajectory_centre, &p.trajectory_link_lengths);
                if centre.len() != 2 || ll.len() != 2 {
                    return Err(
                        "trajectory.centre and trajectory.link_lengths need two values".into(),
                    );
                }
                TrajectoryConfig::Circle(Circle {
                    centre: [centre[0], centre[1]],
                    radius: p.trajectory_radius,
                    omega: p.trajectory_omega,
                    phase: 0.0,
                    link_lengths: [ll[0], ll[1]],
                    elbow: match p.trajectory_elbow.as_str() {
                        "positive" => Elbow::Positive,
                        "negative" => Elbow::Negative,
                        other => {
                            return Err(format!(
                                "trajectory.elbow must be 'positive' or 'negative', got '{other}'"
                            ));
                        }
                    },
                })
            }
            "hold" => TrajectoryConfig::Hold(JointHold {
                q: per_joint(names::trajectory_hold_q, p.trajectory_hold_q, n)?,
            }),
            other => {
                return Err(format!(
                    "trajectory.kind must be 'circle' or 'hold', got '{other}'"
                ));
            }
        };
        trajectory.validate(n).map_err(|e| e.to_string())?;
        if controller == ControllerKind::FarcLearning {
            // Its fuzzy partition follows the reference's range (docs/paper-notes.md, L5).
            farc = FarcParams::learning_for(&trajectory);
            farc.alpha = per_joint(names::learning_alpha, p.learning_alpha, n)?;
            farc.beta = p.learning_beta;
            farc.lambda = per_joint(names::learning_lambda, p.learning_lambda, n)?;
            farc.lambda_u = p.learning_lambda_tracking;
            farc.lambda_w = p.learning_lambda_tracking;
            farc.integral = (p.learning_integral_rate > 0.0).then_some(IntegralAction {
                rate: p.learning_integral_rate,
                limit: p.learning_integral_limit,
            });
            if let Some(c) = farc.composite.as_mut() {
                c.gain = p.learning_composite_gain;
                c.torque_scale = p.learning_torque_scale;
                c.outlier_threshold = p.learning_outlier_threshold;
                c.filter_bandwidth = p.learning_filter_bandwidth;
            }
            farc.torque_limit = limit;
            farc.validate().map_err(|e| e.to_string())?;
        }
        Ok(Config {
            controller,
            gravity_mode,
            rate_hz: u32::try_from(p.rate_hz).map_err(|_| "rate_hz out of range".to_string())?,
            joints,
            state_timeout_s: p.state_timeout,
            use_sim_time: p.use_sim_time,
            trigger: match p.trigger.as_str() {
                "timer" => Trigger::Timer,
                "state" => Trigger::State,
                other => return Err(format!("trigger must be 'timer' or 'state', got '{other}'")),
            },
            monitor_every: u32::try_from(p.monitor_every)
                .map_err(|_| "monitor_every out of range".to_string())?,
            diagnostics_period_s: p.diagnostics_period,
            spin_margin_us: u32::try_from(p.spin_margin_us)
                .map_err(|_| "spin_margin_us out of range".to_string())?,
            prediction_bandwidth_rad_s: p.prediction_filter_bandwidth,
            prediction_window_s: p.prediction_window,
            farc,
            pd,
            trajectory,
        })
    }
}

/// The node's validator: a change is accepted only if the whole configuration it leads to
/// is valid.
pub fn validator() -> Validator {
    Box::new(|store, changes| {
        Config::from_source(&Overlay {
            base: store,
            changes,
        })
        .map(|_| ())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn da(v: &[f64]) -> V {
        V::DoubleArray(v.to_vec())
    }
    fn s(v: &str) -> V {
        V::String(v.to_string())
    }
    use ros_conventions::params::accept_all;

    fn store(overrides: Vec<(String, V)>) -> ParameterStore {
        ParameterStore::new(declarations(), overrides, &accept_all()).unwrap()
    }

    #[test]
    fn defaults_are_the_learning_variant_on_the_paper_circle() {
        let c = Config::from_source(&store(vec![])).unwrap();
        assert_eq!(c.controller, ControllerKind::FarcLearning);
        assert_eq!(c.trajectory, TrajectoryConfig::default());
        let mut expected = FarcParams::learning_for(&c.trajectory);
        expected.torque_limit = vec![200.0, 200.0];
        assert_eq!(c.farc, expected);
        assert_eq!(c.rate_hz, 1000);
    }

    /// The default law's gains are the `learning.*` parameters (the `farc.*` ones are the
    /// other laws'): a set of `learning.beta` reaches it, one of `farc.beta` does not.
    #[test]
    fn learning_gains_are_the_learning_parameters_not_the_farc_ones() {
        let c = Config::from_source(&store(vec![
            (names::learning_beta.into(), V::Double(40.0)),
            (names::learning_lambda_tracking.into(), V::Double(0.1)),
            (names::learning_composite_gain.into(), V::Double(30.0)),
            (names::learning_integral_rate.into(), V::Double(100.0)),
            (names::learning_integral_limit.into(), V::Double(0.5)),
            (names::farc_beta.into(), V::Double(7.0)),
        ]))
        .unwrap();
        assert_eq!(c.controller, ControllerKind::FarcLearning);
        assert_eq!(c.farc.beta, 40.0);
        assert_eq!((c.farc.lambda_u, c.farc.lambda_w), (0.1, 0.1));
        assert_eq!(c.farc.composite.as_ref().unwrap().gain, 30.0);
        assert_eq!(
            c.farc.integral,
            Some(IntegralAction {
                rate: 100.0,
                limit: 0.5
            })
        );
        let none = Config::from_source(&store(vec![(
            names::learning_integral_rate.into(),
            V::Double(0.0),
        )]))
        .unwrap();
        assert_eq!(none.farc.integral, None, "learning.integral_rate 0 = none");
        let farc = Config::from_source(&store(vec![
            (names::controller.into(), s("farc")),
            (names::learning_beta.into(), V::Double(40.0)),
            (names::farc_beta.into(), V::Double(7.0)),
        ]))
        .unwrap();
        assert_eq!(farc.farc.beta, 7.0);
        let bad = Config::from_source(&store(vec![(names::learning_alpha.into(), da(&[0.2]))]))
            .unwrap_err();
        assert!(bad.contains(names::learning_alpha), "{bad}");
    }

    #[test]
    fn farc_is_table_2_bounded_by_construction() {
        let c = Config::from_source(&store(vec![(names::controller.into(), s("farc"))])).unwrap();
        assert_eq!(c.controller, ControllerKind::Farc);
        let mut expected = FarcParams::paper(2);
        expected.torque_limit = vec![200.0, 200.0];
        assert_eq!(c.farc, expected);
    }

    #[test]
    fn invalid_values_are_rejected_with_the_parameter_name() {
        let st = store(vec![]);
        let check = |name: &str, v: V| {
            let changes = vec![(name.to_string(), v)];
            Config::from_source(&Overlay {
                base: &st,
                changes: &changes,
            })
            .unwrap_err()
        };
        assert!(check(names::gravity_mode, s("moon")).contains(names::gravity_mode));
        assert!(check(names::farc_alpha, da(&[500.0])).contains(names::farc_alpha));
        assert!(check(names::torque_limit, da(&[1.0, 2.0, 3.0])).contains(names::torque_limit));
        assert!(check(names::controller, s("lqr")).contains(names::controller));
        let c = Config::from_source(&store(vec![(names::controller.into(), s("farc-learning"))]))
            .unwrap();
        assert_eq!(c.controller, ControllerKind::FarcLearning);
        assert!(c.farc.composite.is_some() && c.farc.w_spd.is_some());
        assert_eq!(c.farc.fuzzy_w.inputs, vec![0, 1], "W_hat on q only");
    }

    #[test]
    fn farc_printed_is_the_law_as_printed() {
        let st = store(vec![
            (names::controller.into(), s("farc-printed")),
            (names::torque_limit.into(), da(&[0.0, 0.0])),
        ]);
        let c = Config::from_source(&st).unwrap();
        assert_eq!(c.controller, ControllerKind::FarcPrinted);
        assert_eq!(c.farc, FarcParams::paper_as_printed(2));
    }

    #[test]
    fn the_pd_gravity_term_uses_the_configured_gravity_and_links() {
        use crate::{PdController, RefSample};
        let tau_at = |overrides: Vec<(String, V)>| {
            let mut o = vec![(names::controller.to_string(), s("pd"))];
            o.extend(overrides);
            let c = Config::from_source(&store(o)).unwrap();
            let mut pd = PdController::new(c.pd).unwrap();
            // On the reference at rest: the torque is the gravity term alone.
            let q = [0.3, 0.4];
            let r = RefSample {
                q: q.to_vec(),
                qd: vec![0.0; 2],
                qdd: vec![0.0; 2],
            };
            pd.step(&q, &[0.0; 2], &r).unwrap().tau.clone()
        };
        let earth = tau_at(vec![]);
        // Table 1 arm, Earth: G_2 = g m_2 a_2 cos(q1 + q2), G_1 adds link 1 and m_2 l_1 cos q1.
        let g2 = 9.81 * 3.0 * 0.5 * (0.7f64).cos();
        let g1 =
            9.81 * (4.0 * 0.5 * (0.3f64).cos() + 3.0 * ((0.3f64).cos() + 0.5 * (0.7f64).cos()));
        assert!(
            (earth[1] - g2).abs() < 1e-9 && (earth[0] - g1).abs() < 1e-9,
            "{earth:?}"
        );
        let moon = tau_at(vec![(names::pd_gravity.into(), da(&[0.0, -1.62]))]);
        for i in 0..2 {
            assert!(
                (moon[i] - earth[i] * 1.62 / 9.81).abs() < 1e-9,
                "{moon:?} {earth:?}"
            );
        }
        let heavy = tau_at(vec![(names::pd_link_masses.into(), da(&[4.0, 4.5]))]);
        assert!((heavy[1] - g2 * 1.5).abs() < 1e-9, "{heavy:?}");
    }

    #[test]
    fn a_three_joint_pd_needs_three_links_in_its_gravity_model() {
        let three = |links: bool| {
            let mut o = vec![
                (names::controller.to_string(), s("pd")),
                (
                    names::joints.to_string(),
                    V::StringArray(vec!["a".into(), "b".into(), "c".into()]),
                ),
                (names::torque_limit.to_string(), da(&[0.0; 3])),
                (names::pd_kp.to_string(), da(&[250.0; 3])),
                (names::pd_kd.to_string(), da(&[25.0; 3])),
                (names::farc_alpha.to_string(), da(&[500.0; 3])),
                (names::farc_lambda.to_string(), da(&[50.0; 3])),
                (
                    names::fuzzy_inputs.to_string(),
                    V::IntegerArray(vec![0, 1, 2, 3, 4, 5]),
                ),
                (names::trajectory_kind.to_string(), s("hold")),
                (names::trajectory_hold_q.to_string(), da(&[0.0; 3])),
            ];
            if links {
                o.push((names::pd_link_masses.into(), da(&[4.0, 3.0, 1.0])));
                o.push((names::pd_link_com.into(), da(&[0.5, 0.5, 0.2])));
                o.push((names::pd_link_lengths.into(), da(&[1.0, 1.0, 0.4])));
            }
            Config::from_source(&store(o))
        };
        let err = three(false).unwrap_err();
        assert!(err.contains(names::pd_link_masses), "{err}");
        let c = three(true).unwrap();
        assert!(c.pd.gravity_compensation);
        assert_eq!(c.pd.gravity_model.links[2].mass, 1.0);
    }

    /// `launch_scripts/params/farc_controller.yaml` is the table's own parameter file (every
    /// parameter at its default), and the node's command line reads it back as exactly
    /// those defaults.
    #[test]
    fn the_shipped_params_file_is_the_tables_and_reads_back_as_its_defaults() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../launch_scripts/params/farc_controller.yaml"
        );
        let decls = declarations();
        ros_conventions::params::check_params_file(
            "farc_controller",
            &decls,
            std::path::Path::new(path),
        )
        .unwrap();
    }

    #[test]
    fn readme_shows_the_current_parameter_table() {
        let readme = include_str!("../../README.md");
        assert!(
            readme.contains(&ros_conventions::params::markdown_table(&declarations())),
            "README's parameter table is stale: paste the output of --parameters-markdown"
        );
    }
}
