//! The offline closed loop: plant and controller in one process at a fixed control rate
//! with a zero-order hold, as a digital controller sees a continuous plant.
//!
//! Each control period `k` (t = k dt):
//! 1. at a ground-then-space switch time, the plant changes model (q, qd kept, base
//!    released at rest);
//! 2. the plant state is measured (with optional Gaussian noise) into a delay line; the
//!    controller sees the measurement from `delay_periods` periods earlier;
//! 3. the controller's period runs as the node runs it (`farc_controller::period`, with a
//!    timer on `t` and the measurement always fresh): the reference is sampled at `t`, the
//!    controller computes the torque;
//! 4. the row for `t` is emitted (state at `t`, reference at `t`, torque applied over
//!    `[t, t + dt)`);
//! 5. the plant integrates `dt` with that torque held (RK4, `substeps` sub-steps), through
//!    the plant node's stepper (`plant_sim::stepper`; a failed integration ends the run).
//!
//! Everything is deterministic: the same scenario and seed give bit-identical rows.

use farc_controller::period::{ControlCore, Law, PeriodParams, Sample, Status, Trigger, Wake};
use farc_controller::{
    AdaptiveNorms, Controller, FarcLaw, FarcParams, PdController, PdParams, RefSample, StepError,
    Trajectory, TrajectoryConfig,
};
use nalgebra::DMatrix;
use plant_sim::stepper::{OnDivergence, Stepper, StepperParams};
use plant_sim::{ArmParams, Mode, Plant};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Which model the plant runs over time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    /// Fixed base with gravity throughout.
    Ground,
    /// Free-floating throughout, base starting at rest.
    Space,
    /// Ground until `switch_at` \[s\], then free-floating (launch to orbit).
    GroundThenSpace { switch_at: f64 },
    /// Ground for `period` \[s\], then orbit for `period`, then ground again, ... (space to
    /// ground clamps the base where it is).
    Alternating { period: f64 },
}

impl Schedule {
    pub fn mode_at(&self, t: f64) -> Mode {
        match *self {
            Schedule::Ground => Mode::Ground,
            Schedule::Space => Mode::Space,
            Schedule::GroundThenSpace { switch_at } if t >= switch_at => Mode::Space,
            Schedule::GroundThenSpace { .. } => Mode::Ground,
            Schedule::Alternating { period } => {
                if ((t / period).floor() as i64) % 2 == 0 {
                    Mode::Ground
                } else {
                    Mode::Space
                }
            }
        }
    }

    pub fn name(&self) -> String {
        match self {
            Schedule::Ground => "ground".into(),
            Schedule::Space => "space".into(),
            Schedule::GroundThenSpace { switch_at } => format!("switch@{switch_at}s"),
            Schedule::Alternating { period } => format!("alternate@{period}s"),
        }
    }
}

/// Measurement noise: zero-mean Gaussian on what the controller sees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    /// Standard deviation on each joint angle \[rad\].
    pub q_std: f64,
    /// Standard deviation on each joint rate [rad/s].
    pub qd_std: f64,
    pub seed: u64,
}

/// What the live loop meets, injected offline (`Scenario::disturbances`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Disturbance {
    /// A gap in the state stream over `[from, from + duration)` \[s\]: no new state; the
    /// controller's latest sample is the measurement taken at `from` (as a node's input box
    /// holds its last sample), while the plant moves on.
    Hold { from: f64, duration: f64 },
    /// The whole control loop stalls over `[from, from + duration)` \[s\] (the thread is not
    /// scheduled, or the virtual machine is paused): no period runs, the plant moves on
    /// under the last torque, and the first period after it still has only the sample from
    /// before the stall (the plant's next state is not in yet); the timer reports the
    /// periods it skipped.
    Stall { from: f64, duration: f64 },
    /// The transport delivers every state `latency` \[s\] late over `[from, from + duration)`
    /// (a stalled writer thread or DDS path, while the plant and the controller run on): a
    /// period there gets the newest measurement taken at least `latency` before it, with
    /// that measurement's own stamp, or no new state if it was delivered already. The
    /// stamp is the measurement's time, so the controller can tell the state is late
    /// (`farc_controller::period::StampAge`).
    Late {
        from: f64,
        duration: f64,
        latency: f64,
    },
    /// A burst of wildly wrong but finite states over `[from, from + duration)`: the
    /// controller sees `q` uniform in `[-q_amp, q_amp]` \[rad\] and `qd` uniform in
    /// `[-qd_amp, qd_amp]` [rad/s], independently every period (seeded, deterministic).
    Garbage {
        from: f64,
        duration: f64,
        q_amp: f64,
        qd_amp: f64,
    },
    /// The controller restarts at `at` \[s\]: a fresh law (initial adaptive state), and its
    /// trajectory time starts again from 0, as a restarted node does.
    Restart { at: f64 },
    /// From `at` \[s\] on, the law's adaptation is frozen (`Adaptation::Frozen`): the torque
    /// uses the model learned so far (to measure what the model carries). FARC only.
    FreezeAdaptation { at: f64 },
}

impl Disturbance {
    fn active(from: f64, duration: f64, t: f64) -> bool {
        t >= from - 1e-9 && t < from + duration - 1e-9
    }
}

/// Computed torque with the plant's **true** model, a model-based ideal for comparison
/// (it reads the plant: not a controller one could deploy):
/// `tau = W(x)^-1 (qdd_ref + kd ed + kp e - U(x))` with `U`, `W` of Eq. (8) at the plant's
/// true state (`Plant::true_u_w`) and `e`, `ed` from the measured state; clamped to the
/// limit. Closed loop without limit, delay or noise: `ë + kd ė + kp e = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct ComputedTorque {
    /// [1/s^2].
    pub kp: f64,
    /// [1/s].
    pub kd: f64,
    /// Per-joint torque limit [N m] (`inf` = none).
    pub torque_limit: f64,
}

/// [`ComputedTorque`] as a [`Law`] for one period, with the plant's true `U(x)`, `W(x)`
/// at this period's state.
struct ComputedTorqueStep<'a> {
    c: &'a ComputedTorque,
    u_true: &'a [f64],
    w_true: &'a DMatrix<f64>,
}

impl Law for ComputedTorqueStep<'_> {
    fn step_into(
        &mut self,
        q: &[f64],
        qd: &[f64],
        reference: &RefSample,
        _dt: f64,
        tau: &mut [f64],
    ) -> Result<bool, StepError> {
        let (c, n) = (self.c, tau.len());
        let y = nalgebra::DVector::from_fn(n, |i, _| {
            reference.qdd[i] + c.kd * (reference.qd[i] - qd[i]) + c.kp * (reference.q[i] - q[i])
                - self.u_true[i]
        });
        let solved = self
            .w_true
            .clone()
            .lu()
            .solve(&y)
            .ok_or(StepError::Singular { what: "W(x)" })?;
        let mut saturated = false;
        for i in 0..n {
            tau[i] = solved[i].clamp(-c.torque_limit, c.torque_limit);
            saturated |= solved[i].abs() > c.torque_limit;
        }
        Ok(saturated)
    }
}

/// The controller to run.
/// Why a run could not start or go on (a diverging closed loop is not an error: it ends
/// the run with [`RunSummary::diverged`]).
#[derive(Debug, Error)]
pub enum RunError {
    /// The controller's or the trajectory's parameters are invalid.
    #[error(transparent)]
    Config(#[from] farc_controller::ConfigError),
    /// The plant refused the arm, the initial state or a model query.
    #[error("plant: {0}")]
    Plant(#[from] plant_sim::PlantError),
    /// The control period's parameters are invalid.
    #[error(transparent)]
    Period(#[from] farc_controller::PeriodError),
    /// Computed torque reads the plant's model: only the runner runs it.
    #[error("computed torque reads the plant's model: only the runner runs it")]
    ComputedTorqueOutsideTheRunner,
    /// The scenario does not fit the arm or is empty.
    #[error("scenario: {0}")]
    Scenario(String),
}

#[derive(Debug, Clone, PartialEq)]
pub enum ControllerSpec {
    Farc(Box<FarcParams>),
    Pd(PdParams),
    /// Runs inside the runner (it needs the plant's model); [`ControllerSpec::build`]
    /// refuses it.
    ComputedTorque(ComputedTorque),
}

impl ControllerSpec {
    pub fn build(&self) -> Result<Controller, RunError> {
        Ok(match self {
            ControllerSpec::Farc(p) => Controller::Farc(Box::new(FarcLaw::new((**p).clone())?)),
            ControllerSpec::Pd(p) => Controller::Pd(Box::new(PdController::new(p.clone())?)),
            ControllerSpec::ComputedTorque(_) => {
                return Err(RunError::ComputedTorqueOutsideTheRunner);
            }
        })
    }

    pub fn name(&self) -> &'static str {
        match self {
            ControllerSpec::Farc(_) => "farc",
            ControllerSpec::Pd(_) => "pd",
            ControllerSpec::ComputedTorque(_) => "computed_torque",
        }
    }
}

/// One closed-loop experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Simulated time \[s\]. Paper: 10.
    pub duration: f64,
    /// Control rate \[Hz\]. Default 1000.
    pub rate_hz: f64,
    /// RK4 sub-steps per control period. Default 1.
    pub substeps: u32,
    pub schedule: Schedule,
    /// Added to `q_ref(0)` to get the initial joint angles \[rad\]; the initial rates are
    /// `qd_ref(0)`. Zero = start on the reference (the paper's setting).
    pub initial_error: Vec<f64>,
    /// If set, the exact initial `(q, qd)` instead of `q_ref(0) + initial_error`,
    /// `qd_ref(0)` (to replay a run that started elsewhere, e.g. a DDS node).
    pub initial_state: Option<(Vec<f64>, Vec<f64>)>,
    pub noise: Option<Noise>,
    /// Whole control periods between measurement and use (transport delay).
    pub delay_periods: usize,
    pub arm: ArmParams,
    pub trajectory: TrajectoryConfig,
    /// Compare the fuzzy estimates with the plant's true U(x), W(x) (costs a few solves per
    /// period).
    pub analyze_approximation: bool,
    /// Disturbances of the live loop, injected (none in the paper's setting).
    pub disturbances: Vec<Disturbance>,
    /// Whether a state's stamp is its measurement's time (`true`, the default), or its
    /// receipt (`false`: a publisher without usable stamps; the controller cannot tell a
    /// late state, [`Disturbance::Late`]).
    pub stamped_states: bool,
}

impl Scenario {
    /// The paper's Section 5 setting: 10 s, 1 kHz, Table 1 arm, Table 2 circle, on the
    /// reference, no noise, no delay.
    pub fn paper(schedule: Schedule) -> Self {
        Scenario {
            duration: 10.0,
            rate_hz: 1000.0,
            substeps: 1,
            schedule,
            initial_error: vec![0.0; 2],
            initial_state: None,
            noise: None,
            delay_periods: 0,
            arm: ArmParams::paper(),
            trajectory: TrajectoryConfig::default(),
            analyze_approximation: false,
            disturbances: Vec::new(),
            stamped_states: true,
        }
    }

    pub fn dt(&self) -> f64 {
        1.0 / self.rate_hz
    }

    pub fn periods(&self) -> usize {
        (self.duration * self.rate_hz).round() as usize
    }
}

/// One row of the time series, at control period start `t`.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub t: f64,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub q_ref: Vec<f64>,
    pub qd_ref: Vec<f64>,
    /// Torque applied over `[t, t + dt)` [N m].
    pub tau: Vec<f64>,
    /// End effector in the arm's base frame \[m\].
    pub ee: [f64; 2],
    /// Its reference (forward kinematics of `q_ref`) \[m\].
    pub ee_ref: [f64; 2],
    /// Base pose `[x0, y0, theta0]` in the inertial frame (constant on the ground).
    pub base: [f64; 3],
    pub mode: Mode,
    /// FARC: `delta`, the robust gain `s`, and the largest absolute adaptive estimate.
    /// PD: zeros.
    pub delta: f64,
    pub s: f64,
    pub adaptive_max: f64,
    /// FARC: the sizes of its adaptive state after this period's update. PD: zeros.
    pub adaptive: AdaptiveNorms,
    /// With `Scenario::analyze_approximation`, for FARC: the law against the plant's
    /// truth this period. `None` otherwise.
    pub analysis: Option<RowAnalysis>,
}

/// One period of a FARC law measured against the plant's truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowAnalysis {
    /// `|U_hat(x) + W_hat(x) tau - qdd|^2` for the torque applied this period, with
    /// `qdd = U + W tau` of Eq. (8) at the true state [(rad/s^2)^2].
    pub qdd_err2: f64,
    /// `|qdd|^2` [(rad/s^2)^2].
    pub qdd_true2: f64,
    /// `FarcLaw::effective_stiffness` [N m/rad].
    pub stiffness: f64,
    /// `|U_hat(x) - U(x)|^2` and `|U(x)|^2` [(rad/s^2)^2].
    pub u_err2: f64,
    pub u_true2: f64,
    /// `||W_hat(x) - W(x)||_F^2` and `||W(x)||_F^2`, `W = M^-1` [(rad/(N m s^2))^2].
    pub w_err2: f64,
    pub w_true2: f64,
}

impl Row {
    pub fn task_error(&self) -> f64 {
        (self.ee[0] - self.ee_ref[0]).hypot(self.ee[1] - self.ee_ref[1])
    }
}

/// How the fuzzy estimates compare with the plant's true U(x), W(x) over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ApproxStats {
    /// RMS over time of |U_hat - U| and of |U| [rad/s^2].
    pub u_err_rms: f64,
    pub u_rms: f64,
    /// RMS over time of ||W_hat - W||_F and of ||W||_F.
    pub w_err_rms: f64,
    pub w_rms: f64,
    /// RMS of ||W_hat||_F.
    pub w_hat_rms: f64,
    samples: usize,
}

impl ApproxStats {
    /// One period: the squared errors and truths of its [`RowAnalysis`], and `||W_hat||_F^2`.
    fn add(&mut self, a: &RowAnalysis, w_hat2: f64) {
        self.u_err_rms += a.u_err2;
        self.u_rms += a.u_true2;
        self.w_err_rms += a.w_err2;
        self.w_rms += a.w_true2;
        self.w_hat_rms += w_hat2;
        self.samples += 1;
    }

    fn finish(mut self) -> Self {
        let k = self.samples.max(1) as f64;
        for v in [
            &mut self.u_err_rms,
            &mut self.u_rms,
            &mut self.w_err_rms,
            &mut self.w_rms,
            &mut self.w_hat_rms,
        ] {
            *v = (*v / k).sqrt();
        }
        self
    }
}

/// Why a run stopped early.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    pub t: f64,
    pub reason: String,
}

/// Outcome of a run: the summary is always filled; rows only by [`run`].
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub n: usize,
    /// Periods simulated.
    pub periods: usize,
    pub diverged: Option<Divergence>,
    /// Approximation quality (if requested, FARC only).
    pub approx: Option<ApproxStats>,
    /// Smallest delta and largest adaptive estimate seen (FARC).
    pub delta_min: f64,
    pub adaptive_max: f64,
    /// FARC: delta at the end.
    pub delta_end: f64,
    /// FARC: first time delta was <= 0 (the printed law's robust-term denominator can
    /// then vanish), if it happened.
    pub delta_nonpositive_at: Option<f64>,
    /// Peak |tau| over the whole run, per joint [N m].
    pub tau_peak: Vec<f64>,
    /// FARC: peaks of every part of the adaptive state over the run (`delta`: its minimum).
    pub adaptive_peak: AdaptiveNorms,
}

/// Divergence thresholds: beyond these the run is declared diverged and stopped.
const MAX_TASK_ERROR_M: f64 = 1.0;
const MAX_RATE_RAD_S: f64 = 100.0;

/// Run the scenario, calling `visit` with every row. Returns the summary.
pub fn run_with(
    scenario: &Scenario,
    spec: &ControllerSpec,
    mut visit: impl FnMut(&Row),
) -> Result<RunSummary, RunError> {
    let ct = match spec {
        ControllerSpec::ComputedTorque(c) => Some(c.clone()),
        _ => None,
    };
    let mut controller = match ct {
        None => Some(spec.build()?),
        Some(_) => None,
    };
    let n = scenario.arm.n();
    if let Some(c) = &controller
        && c.n() != n
    {
        return Err(RunError::Scenario(format!(
            "controller has {} joints, arm has {n}",
            c.n()
        )));
    }
    scenario.trajectory.validate(n)?;
    if scenario.initial_error.len() != n {
        return Err(RunError::Scenario(format!(
            "initial_error needs {n} values"
        )));
    }
    if !(scenario.rate_hz > 0.0 && scenario.duration > 0.0) {
        return Err(RunError::Scenario("rate and duration must be > 0".into()));
    }
    let dt = scenario.dt();
    let mut plant = Plant::new(scenario.arm.clone(), scenario.schedule.mode_at(0.0))?;
    let mut reference = RefSample::zeros(n);
    scenario.trajectory.sample(0.0, &mut reference);
    let (q0, qd0): (Vec<f64>, Vec<f64>) = match &scenario.initial_state {
        Some((q, qd)) => (q.clone(), qd.clone()),
        None => (
            reference
                .q
                .iter()
                .zip(&scenario.initial_error)
                .map(|(a, b)| a + b)
                .collect(),
            reference.qd.clone(),
        ),
    };
    plant.reset(&q0, &qd0)?;
    // The plant node's stepper: the torque held over each period; offline a divergence
    // ends the run (no command timeout, no runaway limit: the run's own checks below).
    let mut stepper = Stepper::new(
        plant,
        StepperParams {
            max_substep_s: dt / f64::from(scenario.substeps.max(1)),
            command_timeout_s: f64::INFINITY,
            max_joint_velocity: f64::INFINITY,
            on_divergence: OnDivergence::Report,
        },
    );

    let mut rng = ChaCha8Rng::seed_from_u64(scenario.noise.map_or(0, |n| n.seed));
    let noise = scenario.noise.map(|n| {
        (
            Normal::new(0.0, n.q_std).unwrap(),
            Normal::new(0.0, n.qd_std).unwrap(),
        )
    });
    // Delay line of measurements (q, qd), oldest first; capacity delay + 1.
    let depth = scenario.delay_periods + 1;
    let mut line: Vec<(Vec<f64>, Vec<f64>)> = vec![(q0.clone(), qd0.clone()); depth];
    let mut head = 0usize;

    let mut row = Row {
        t: 0.0,
        q: vec![0.0; n],
        qd: vec![0.0; n],
        q_ref: vec![0.0; n],
        qd_ref: vec![0.0; n],
        tau: vec![0.0; n],
        ee: [0.0; 2],
        ee_ref: [0.0; 2],
        base: [0.0; 3],
        mode: stepper.plant().mode(),
        delta: 0.0,
        s: 0.0,
        adaptive_max: 0.0,
        adaptive: AdaptiveNorms::default(),
        analysis: None,
    };
    let mut summary = RunSummary {
        n,
        periods: 0,
        diverged: None,
        approx: None,
        delta_min: f64::INFINITY,
        adaptive_max: 0.0,
        delta_end: f64::NAN,
        delta_nonpositive_at: None,
        tau_peak: vec![0.0; n],
        adaptive_peak: AdaptiveNorms::empty(),
    };
    let mut approx = ApproxStats::default();
    let mut u_true = vec![0.0; n];
    let mut w_true = DMatrix::zeros(n, n);
    let link_lengths: Vec<f64> = scenario.arm.links.iter().map(|l| l.length()).collect();
    // Disturbances: their own random stream, so the noise sequence does not change.
    let mut garbage_rng =
        ChaCha8Rng::seed_from_u64(scenario.noise.map_or(0, |n| n.seed) ^ 0x9e37_79b9_7f4a_7c15);
    let mut held: Option<(Vec<f64>, Vec<f64>, u64, f64)> = None;
    // Stall: periods skipped so far, and the sample delivered last before it (q, qd, seq,
    // stamp, received).
    let mut stalled_periods = 0u64;
    let mut last_delivered: (Vec<f64>, Vec<f64>, u64, f64, f64) =
        (q0.clone(), qd0.clone(), 0, 0.0, 0.0);
    // Late: the measurements of the last `late_depth` periods (ring, by period index), and
    // the index of the newest one delivered.
    let late_depth = scenario
        .disturbances
        .iter()
        .filter_map(|d| match *d {
            Disturbance::Late { latency, .. } => Some((latency / dt).round() as usize + 1),
            _ => None,
        })
        .max()
        .unwrap_or(0);
    let mut late_ring: Vec<(Vec<f64>, Vec<f64>)> = vec![(q0.clone(), qd0.clone()); late_depth];
    let mut newest_delivered = 0usize;
    let mut late_repeat = (q0.clone(), qd0.clone());
    let mut garbage = (vec![0.0; n], vec![0.0; n]);
    // The control period, on the runner's clock `t = k dt` [s] (a restart moves its
    // trajectory origin).
    let mut core = ControlCore::<f64>::new(
        PeriodParams {
            trigger: Trigger::Timer,
            rate_hz: scenario.rate_hz,
            state_timeout_s: f64::INFINITY,
            monitor_every: 1,
        },
        scenario.trajectory.clone(),
        n,
    )?;

    for k in 0..scenario.periods() {
        let t = k as f64 * dt;
        for d in &scenario.disturbances {
            if let Disturbance::Restart { at } = *d
                && (t - at).abs() < 0.5 * dt
            {
                if controller.is_some() {
                    controller = Some(spec.build()?);
                }
                core.restart();
            }
            if let Disturbance::FreezeAdaptation { at } = *d
                && (t - at).abs() < 0.5 * dt
                && let Some(Controller::Farc(law)) = &mut controller
            {
                law.set_adaptation(farc_controller::Adaptation::Frozen);
            }
        }
        let mode = scenario.schedule.mode_at(t);
        if mode != stepper.plant().mode() {
            stepper.plant_mut().set_mode(mode);
        }
        // Measure into the delay line.
        {
            let slot = &mut line[head];
            slot.0.copy_from_slice(stepper.plant().q());
            slot.1.copy_from_slice(stepper.plant().qd());
            if let Some((nq, nqd)) = &noise {
                slot.0.iter_mut().for_each(|v| *v += nq.sample(&mut rng));
                slot.1.iter_mut().for_each(|v| *v += nqd.sample(&mut rng));
            }
            head = (head + 1) % depth;
        }
        // The oldest entry is the one `delay` periods back (for k < delay, the initial state).
        let (mut q_meas, mut qd_meas) = (&line[head % depth].0, &line[head % depth].1);
        let mut holding = false;
        for d in &scenario.disturbances {
            match *d {
                Disturbance::Hold { from, duration } if Disturbance::active(from, duration, t) => {
                    holding = true;
                }
                Disturbance::Garbage {
                    from,
                    duration,
                    q_amp,
                    qd_amp,
                } if Disturbance::active(from, duration, t) => {
                    use rand::Rng;
                    for i in 0..n {
                        garbage.0[i] = garbage_rng.random_range(-q_amp..=q_amp);
                        garbage.1[i] = garbage_rng.random_range(-qd_amp..=qd_amp);
                    }
                    q_meas = &garbage.0;
                    qd_meas = &garbage.1;
                }
                _ => {}
            }
        }
        let (mut seq, mut stamp, mut received) = (k as u64 + 1, t, t);
        if late_depth > 0 {
            let slot = &mut late_ring[k % late_depth];
            slot.0.copy_from_slice(q_meas);
            slot.1.copy_from_slice(qd_meas);
            let late = scenario.disturbances.iter().find_map(|d| match *d {
                Disturbance::Late {
                    from,
                    duration,
                    latency,
                } if Disturbance::active(from, duration, t) => {
                    Some((latency / dt).round() as usize)
                }
                _ => None,
            });
            match late {
                Some(lag) if k >= lag && k - lag > newest_delivered => {
                    // The newest measurement that has arrived, with its own stamp.
                    let idx = k - lag;
                    newest_delivered = idx;
                    let m = &late_ring[idx % late_depth];
                    (q_meas, qd_meas, seq, stamp) = (&m.0, &m.1, idx as u64 + 1, idx as f64 * dt);
                }
                Some(_) => {
                    // Nothing newer has arrived: the state delivered last, as it was.
                    late_repeat.0.copy_from_slice(&last_delivered.0);
                    late_repeat.1.copy_from_slice(&last_delivered.1);
                    (q_meas, qd_meas, seq, stamp, received) = (
                        &late_repeat.0,
                        &late_repeat.1,
                        last_delivered.2,
                        last_delivered.3,
                        last_delivered.4,
                    );
                }
                None => newest_delivered = k,
            }
        }
        if holding {
            let h = held.get_or_insert_with(|| (q_meas.clone(), qd_meas.clone(), seq, t));
            (q_meas, qd_meas, seq, stamp, received) = (&h.0, &h.1, h.2, h.3, h.3);
        } else {
            held = None;
        }
        let stalled = scenario.disturbances.iter().any(|d| {
            matches!(*d, Disturbance::Stall { from, duration } if Disturbance::active(from, duration, t))
        });
        if stalled {
            // No period: the plant moves on under the torque it holds.
            stalled_periods += 1;
            row.t = t;
            row.q.copy_from_slice(stepper.plant().q());
            row.qd.copy_from_slice(stepper.plant().qd());
            row.ee = stepper.plant().end_effector_in_base();
            row.base = stepper.plant().base_pose();
            row.mode = stepper.plant().mode();
            row.analysis = None;
            visit(&row);
            summary.periods = k + 1;
            if let Err(e) = stepper.step(dt, scenario.substeps) {
                summary.diverged = Some(Divergence {
                    t,
                    reason: format!("plant: {e}"),
                });
                break;
            }
            continue;
        }
        let skipped = std::mem::take(&mut stalled_periods);
        if skipped == 0 {
            if seq != last_delivered.2 {
                last_delivered.0.copy_from_slice(q_meas);
                last_delivered.1.copy_from_slice(qd_meas);
                (last_delivered.2, last_delivered.3, last_delivered.4) = (seq, stamp, received);
            }
        } else {
            // The first period after a stall: the state from before it.
            (q_meas, qd_meas, seq, stamp, received) = (
                &last_delivered.0,
                &last_delivered.1,
                last_delivered.2,
                last_delivered.3,
                last_delivered.4,
            );
        }
        let sample = Sample {
            seq,
            stamp: if scenario.stamped_states {
                stamp
            } else {
                received
            },
            received,
            q: q_meas,
            qd: qd_meas,
        };
        let wake = Wake::Timer {
            deadline: t,
            woke: t,
            skipped,
        };
        let period = match (&mut controller, &ct) {
            (Some(c), _) => core.period(c, wake, Some(sample)),
            (None, Some(c)) => {
                stepper.plant_mut().true_u_w(&mut u_true, &mut w_true)?;
                let mut law = ComputedTorqueStep {
                    c,
                    u_true: &u_true,
                    w_true: &w_true,
                };
                core.period(&mut law, wake, Some(sample))
            }
            (None, None) => unreachable!("a spec is a law or computed torque"),
        }
        .expect("a timer period is always due");
        if let Status::StepFailed(e) = &period.status {
            summary.diverged = Some(Divergence {
                t,
                reason: format!("controller: {e}"),
            });
            break;
        }
        row.tau.copy_from_slice(period.tau);
        let reference = core.reference();
        row.t = t;
        row.q.copy_from_slice(stepper.plant().q());
        row.qd.copy_from_slice(stepper.plant().qd());
        row.q_ref.copy_from_slice(&reference.q);
        row.qd_ref.copy_from_slice(&reference.qd);
        row.ee = stepper.plant().end_effector_in_base();
        row.ee_ref = farc_controller::trajectory::planar_fk(&link_lengths, &reference.q);
        row.base = stepper.plant().base_pose();
        row.mode = stepper.plant().mode();
        if let Some(Controller::Farc(law)) = &controller {
            let terms = law.terms();
            row.delta = terms.delta;
            row.s = terms.s;
            row.adaptive_max = law.state().max_abs();
            row.adaptive = law.state().norms();
            summary.adaptive_peak.peak(&row.adaptive);
            summary.delta_min = summary.delta_min.min(law.state().delta);
            summary.adaptive_max = summary.adaptive_max.max(row.adaptive_max);
            summary.delta_end = law.state().delta;
            if summary.delta_nonpositive_at.is_none() && law.state().delta <= 0.0 {
                summary.delta_nonpositive_at = Some(t);
            }
            if scenario.analyze_approximation {
                stepper.plant_mut().true_u_w(&mut u_true, &mut w_true)?;
                let (mut err2, mut true2) = (0.0, 0.0);
                for i in 0..n {
                    let (mut qdd, mut qdd_hat) = (u_true[i], terms.u_hat[i]);
                    for j in 0..n {
                        qdd += w_true[(i, j)] * row.tau[j];
                        qdd_hat += terms.w_hat[(i, j)] * row.tau[j];
                    }
                    err2 += (qdd_hat - qdd).powi(2);
                    true2 += qdd * qdd;
                }
                let analysis = RowAnalysis {
                    qdd_err2: err2,
                    qdd_true2: true2,
                    stiffness: law.effective_stiffness(),
                    u_err2: (0..n).map(|i| (u_true[i] - terms.u_hat[i]).powi(2)).sum(),
                    u_true2: u_true.iter().map(|u| u * u).sum(),
                    w_err2: (&w_true - &terms.w_hat).norm_squared(),
                    w_true2: w_true.norm_squared(),
                };
                approx.add(&analysis, terms.w_hat.norm_squared());
                row.analysis = Some(analysis);
            }
        }
        for (p, v) in summary.tau_peak.iter_mut().zip(&row.tau) {
            *p = p.max(v.abs());
        }
        visit(&row);
        summary.periods = k + 1;
        if row.task_error() > MAX_TASK_ERROR_M
            || stepper
                .plant()
                .qd()
                .iter()
                .any(|v| v.abs() > MAX_RATE_RAD_S)
        {
            summary.diverged = Some(Divergence {
                t,
                reason: format!(
                    "task error {:.3} m, rates {:?}",
                    row.task_error(),
                    stepper.plant().qd()
                ),
            });
            break;
        }
        stepper.hold(t, &row.tau);
        if let Err(e) = stepper.step(dt, scenario.substeps) {
            summary.diverged = Some(Divergence {
                t,
                reason: format!("plant: {e}"),
            });
            break;
        }
    }
    if scenario.analyze_approximation && matches!(spec, ControllerSpec::Farc(_)) {
        summary.approx = Some(approx.finish());
    }
    Ok(summary)
}

/// Run and keep every row: memory grows with the duration (about 250 B per row for two
/// joints, ~900 MB for an hour at 1 kHz). For tests and short runs; long runs stream
/// through [`run_with`] and keep at most a [`DecimatedRows`] copy.
pub fn run(scenario: &Scenario, spec: &ControllerSpec) -> Result<(RunSummary, Vec<Row>), RunError> {
    let mut rows = Vec::with_capacity(scenario.periods());
    let summary = run_with(scenario, spec, |r| rows.push(r.clone()))?;
    Ok((summary, rows))
}

/// A bounded, evenly spaced copy of a stream of rows (for figures of runs of any length):
/// it keeps the rows whose index is a multiple of `stride`, starting with `stride = 1`, and
/// when it holds `capacity` rows and another is due it drops every second one and doubles
/// `stride`. So it never holds more than `capacity` rows, holds at least `capacity / 2` once
/// that many have been seen, and a run shorter than `capacity` rows is kept whole.
#[derive(Debug, Clone)]
pub struct DecimatedRows {
    rows: Vec<Row>,
    capacity: usize,
    stride: usize,
    seen: usize,
}

impl DecimatedRows {
    /// Rows a figure keeps by default (a 20 s run at 1 kHz is kept whole).
    pub const DEFAULT_CAPACITY: usize = 20_000;

    /// Keeps at most `capacity` (>= 2) rows.
    pub fn new(capacity: usize) -> Self {
        assert!(capacity >= 2, "a decimated copy needs room for 2 rows");
        DecimatedRows {
            rows: Vec::with_capacity(capacity),
            capacity,
            stride: 1,
            seen: 0,
        }
    }

    /// Offers the next row of the stream.
    pub fn push(&mut self, row: &Row) {
        let k = self.seen;
        self.seen += 1;
        if !k.is_multiple_of(self.stride) {
            return;
        }
        if self.rows.len() == self.capacity {
            // Positions i hold rows i * stride: keep the even positions.
            let mut i = 0;
            self.rows.retain(|_| {
                i += 1;
                (i - 1) % 2 == 0
            });
            self.stride *= 2;
            if !k.is_multiple_of(self.stride) {
                return;
            }
        }
        self.rows.push(row.clone());
    }

    /// Every `stride()`-th row of the stream is kept.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Rows offered so far.
    pub fn seen(&self) -> usize {
        self.seen
    }

    pub fn rows(&self) -> &[Row] {
        &self.rows
    }

    pub fn into_rows(self) -> Vec<Row> {
        self.rows
    }
}

impl Row {
    /// A 2-joint row at time `t` \[s\] with every other field zero, on the ground: the
    /// base of the rows that tests (here and in `farc_tools`) build field by field.
    pub fn at_rest(t: f64) -> Row {
        Row {
            t,
            q: vec![0.0; 2],
            qd: vec![0.0; 2],
            q_ref: vec![0.0; 2],
            qd_ref: vec![0.0; 2],
            tau: vec![0.0; 2],
            ee: [0.0; 2],
            ee_ref: [0.0; 2],
            base: [0.0; 3],
            mode: Mode::Ground,
            delta: 0.0,
            s: 0.0,
            adaptive_max: 0.0,
            adaptive: AdaptiveNorms::default(),
            analysis: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row_at(k: usize) -> Row {
        Row::at_rest(k as f64 * 1e-3)
    }

    #[test]
    fn decimated_rows_stay_within_capacity_and_evenly_spaced_whatever_the_length() {
        let cap = 1000;
        let mut d = DecimatedRows::new(cap);
        let mut largest = 0;
        for k in 0..1_000_000 {
            d.push(&row_at(k));
            largest = largest.max(d.rows().len());
        }
        // An hour's worth of rows would be a thousand times the capacity: the copy is bounded.
        assert_eq!(largest, cap);
        assert!(d.rows().len() >= cap / 2, "{}", d.rows().len());
        let s = d.stride();
        assert_eq!(d.seen(), 1_000_000);
        assert!(
            s * cap >= 1_000_000 && s * cap / 2 < 1_000_000,
            "stride {s}"
        );
        for (i, r) in d.rows().iter().enumerate() {
            assert_eq!(
                r.t,
                (i * s) as f64 * 1e-3,
                "row {i} is row {} of the stream",
                i * s
            );
        }
    }

    #[test]
    fn decimated_rows_keep_a_run_shorter_than_the_capacity_whole() {
        let mut d = DecimatedRows::new(10_001);
        let rows: Vec<Row> = (0..10_001).map(row_at).collect();
        rows.iter().for_each(|r| d.push(r));
        assert_eq!(d.stride(), 1);
        assert_eq!(d.into_rows(), rows);
    }
}
