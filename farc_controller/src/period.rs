//! One control period, in one place: given the time on the loop's clock and the latest
//! joint state (or none), [`ControlCore::period`] decides whether a period is due, whether
//! the state is fresh, the trajectory time `t` and the step `dt`, steps the law or falls
//! back to zero torque, and says whether the monitor sample (reference and tracking error)
//! is due. The controller node's three loops (fixed-rate timer, state-triggered, simulated
//! clock) and the offline runner (`closed_loop::runner`) all run their periods through it,
//! so the node and the offline closed loop cannot drift apart.
//!
//! Pure: no middleware, no clock (every time is passed in), no I/O, no allocation per
//! period (the buffers are allocated by [`ControlCore::new`]).
//!
//! What it owns, per trigger ([`Wake`]):
//!
//! | | timer | state | simulated clock |
//! |---|---|---|---|
//! | a period is due | at every tick (a step on a new, fresh state; the last step's torque again on a fresh state already stepped: *held*) | when a new, fresh state arrives; else, while the state is not fresh, once a period (zero torque) | when a new state's stamp reaches the next deadline; else when the clock passes a deadline and the state is not fresh (zero torque) |
//! | fresh state | received at most `state_timeout` before the tick woke | received at most `state_timeout` before the wake | its stamp at most `state_timeout` behind the clock (only the zero-torque branch asks) |
//! | `t` (trajectory time) | state receipt − its age by its stamp ([`StampAge`]) − `t0` | state stamp − `t0` | state stamp (or the deadline passed) − `t0` |
//! | `t0` | receipt of the first state stepped | stamp of the first state stepped | stamp of the first state stepped, or the first deadline passed without one |
//! | `dt` | period × (ticks since the last step, with the periods the timer skipped; 1 + skipped after zero torque) | stamp − previous stamp (one period if it does not advance) | max(stamp − previous stamp, one period) |
//! | counted in [`Counts::periods`] | every tick | steps only | steps and zero-torque deadlines |
//! | monitor sample | every `monitor_every`-th counted period with a fresh state | every `monitor_every`-th step | every `monitor_every`-th counted period (also while zero torque: the reference on sim time) |
//!
//! Why the timer trigger steps only on a new state and takes `t` from its receipt and its
//! stamp: the tracking error is `q(t_s) - q_d(t_s)`, measurement and reference at the
//! measurement's time `t_s`. The receipt gives `t_s` up to the transport latency; a state
//! that arrives late (a stalled writer or transport: 5-16 ms was measured live) would be
//! compared with a reference that far ahead. The header stamp gives the lateness, but its
//! clock need not be the loop's and some publishers leave it zero, so only its
//! *variation* is used: [`StampAge`] keeps the lower envelope of `receipt - stamp` and
//! moves `t` back by how far a state is above it (0 for a stamp that does not advance or
//! jumps). Stepping again on a state already used, at the tick's time, would compare
//! an old `q` with a newer `q_d`: a phantom error `q̇_d × age` that grows through any gap
//! in the state stream (a scheduling stall, a DDS hiccup), and at FARC's stiffness
//! (βΛ = 25 000 N m/rad) a 5 ms gap at 0.5 rad/s is a 60 N m kick, a 25 ms one saturates
//! the joints (measured in the live loop, docs/paper-notes.md L11). A held tick repeats the
//! torque of the last step and does not integrate the adaptation; the next step's `dt`
//! covers the held ticks.
//!
//! Zero torque is the fallback wherever the law's torque is not sent: no state yet, a
//! stale state, a failed step or a non-finite torque (each its own [`Status`], counted
//! by [`StatusKind`] in [`Counts`]); and [`ControlCore::stop`] gives the final zero command.
//! On every trigger an accepted state that a newer one replaced before any period took it is
//! counted in [`Counts::superseded`] (from the gaps in [`Sample::seq`]).
//!
//! Times are [`LoopTime`]s: `i64` nanoseconds on the node (ROS time, or the monotonic
//! clock), `f64` seconds offline (`t = k dt` exactly as the runner always computed it).

use core::fmt::Debug;

use thiserror::Error;

use crate::TrajectoryConfig;
use crate::error::StepError;
use crate::{ConfigError, Controller, FarcLaw, PdController, RefSample, Trajectory};

/// A time on the clock that paces the loop, and a span of it.
pub trait LoopTime: Copy + PartialOrd + Debug {
    /// One period of a loop at `rate_hz` \[Hz\] (> 0), as a span of this clock.
    fn period(rate_hz: f64) -> Self;
    /// A span of this clock in seconds.
    fn span_seconds(self) -> f64;
    /// `self - earlier` \[s\] (negative if `earlier` is later).
    fn seconds_since(self, earlier: Self) -> f64;
    /// `self + span`.
    fn plus(self, span: Self) -> Self;
    /// The first point after `now` of the grid `self + k span`, `k >= 1` (`self <= now`).
    fn next_after(self, span: Self, now: Self) -> Self;
}

/// Nanoseconds (`builtin_interfaces/Time` as one integer, or a monotonic clock's).
impl LoopTime for i64 {
    fn period(rate_hz: f64) -> i64 {
        (1e9 / rate_hz).round() as i64
    }
    fn span_seconds(self) -> f64 {
        self as f64 * 1e-9
    }
    fn seconds_since(self, earlier: i64) -> f64 {
        (self - earlier) as f64 * 1e-9
    }
    fn plus(self, span: i64) -> i64 {
        self + span
    }
    fn next_after(self, span: i64, now: i64) -> i64 {
        self + span * (1 + (now - self) / span)
    }
}

/// Seconds.
impl LoopTime for f64 {
    fn period(rate_hz: f64) -> f64 {
        1.0 / rate_hz
    }
    fn span_seconds(self) -> f64 {
        self
    }
    fn seconds_since(self, earlier: f64) -> f64 {
        self - earlier
    }
    fn plus(self, span: f64) -> f64 {
        self + span
    }
    fn next_after(self, span: f64, now: f64) -> f64 {
        self + span * (1.0 + ((now - self) / span).floor())
    }
}

/// What starts the periods of a loop (fixed for a core's life).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// A fixed-rate timer on absolute deadlines: [`Wake::Timer`].
    Timer,
    /// A new joint state: [`Wake::State`].
    State,
    /// A simulated clock (`/clock`) with the plant in lockstep: [`Wake::SimClock`].
    SimClock,
}

/// Why the loop woke, and when, on its clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Wake<T> {
    /// A timer tick: its `deadline`, when the thread `woke` (states are aged against it),
    /// and the whole periods the timer `skipped` before it (late iterations).
    Timer { deadline: T, woke: T, skipped: u64 },
    /// The state trigger woke at `now` (a new state, or its wait timed out).
    State { now: T },
    /// The simulated clock reads `clock` (`None`: no `/clock` yet).
    SimClock { clock: Option<T> },
}

impl<T> Wake<T> {
    fn trigger(&self) -> Trigger {
        match self {
            Wake::Timer { .. } => Trigger::Timer,
            Wake::State { .. } => Trigger::State,
            Wake::SimClock { .. } => Trigger::SimClock,
        }
    }
}

/// The latest joint state, as the loop hands it to the core.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<'a, T> {
    /// Increments with every accepted state (tells a new state from one already used).
    pub seq: u64,
    /// Its header stamp, on the plant's clock.
    pub stamp: T,
    /// When it was received, on the loop's clock (the timer and state triggers age it by
    /// this; the simulated clock ages it by its stamp).
    pub received: T,
    /// Joint angles \[rad\], `n` of them.
    pub q: &'a [f64],
    /// Joint rates [rad/s], `n` of them.
    pub qd: &'a [f64],
}

/// Why a period's torque is not the law's.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PeriodError {
    /// The law refused the step (bad input, bad `dt`, a non-finite result).
    #[error(transparent)]
    Step(#[from] StepError),
    /// The law returned a torque that is not finite.
    #[error("the law returned a non-finite torque for joint {joint} ({value})")]
    NonFiniteTorque { joint: usize, value: f64 },
}

/// What a period did.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// No state has arrived yet: zero torque.
    NoStateYet,
    /// The latest state is older than `state_timeout`: zero torque.
    Stale,
    /// The law ran on a fresh state; its torque is out.
    Ok,
    /// As [`Status::Ok`], with the torque at its limit in some joint.
    Saturated,
    /// The law ran on a fresh state and failed, or returned a non-finite torque: zero
    /// torque.
    StepFailed(PeriodError),
}

impl Status {
    pub fn kind(&self) -> StatusKind {
        match self {
            Status::NoStateYet => StatusKind::NoStateYet,
            Status::Stale => StatusKind::Stale,
            Status::Ok => StatusKind::Ok,
            Status::Saturated => StatusKind::Saturated,
            Status::StepFailed(_) => StatusKind::StepFailed,
        }
    }

    /// Whether the torque out is the law's (not a zero-torque fallback).
    pub fn is_law_torque(&self) -> bool {
        matches!(self, Status::Ok | Status::Saturated)
    }
}

/// [`Status`] without its payload: what counters and diagnostics are keyed by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StatusKind {
    NoStateYet,
    Stale,
    Ok,
    Saturated,
    StepFailed,
}

impl StatusKind {
    pub const ALL: [StatusKind; 5] = [
        StatusKind::NoStateYet,
        StatusKind::Stale,
        StatusKind::Ok,
        StatusKind::Saturated,
        StatusKind::StepFailed,
    ];

    fn index(self) -> usize {
        self as usize
    }

    /// Whether the law ran on a fresh state (its torque is out, or it failed).
    pub fn had_fresh_state(self) -> bool {
        !matches!(self, StatusKind::NoStateYet | StatusKind::Stale)
    }
}

/// Periods counted since the core was built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counts {
    periods: u64,
    by_status: [u64; StatusKind::ALL.len()],
    held: u64,
    superseded: u64,
}

impl Counts {
    /// Periods as the trigger counts them (the table in the module doc); the monitor
    /// cadence follows this count.
    pub fn periods(&self) -> u64 {
        self.periods
    }

    /// Periods that ended with this status.
    pub fn of(&self, kind: StatusKind) -> u64 {
        self.by_status[kind.index()]
    }

    /// Periods of zero torque for want of a fresh state (no state yet, or stale).
    pub fn without_state(&self) -> u64 {
        self.of(StatusKind::NoStateYet) + self.of(StatusKind::Stale)
    }
    /// Timer periods that repeated the last step's torque: the state was fresh but already
    /// stepped (counted also under the status of that step).
    pub fn held(&self) -> u64 {
        self.held
    }

    /// Accepted states that no period stepped: a newer one replaced each in the latest-wins
    /// sample before a period took it (from the gaps in [`Sample::seq`] between the states
    /// stepped; a stale state that a newer one replaced is among them). With every state
    /// stepped once, the steps plus these are the newest stepped state's `seq`.
    pub fn superseded(&self) -> u64 {
        self.superseded
    }
}

/// The core's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodParams {
    pub trigger: Trigger,
    /// Control rate \[Hz\] (> 0; typically 1000): the timer's and the simulated clock's
    /// period, and `dt` where the states do not give one.
    pub rate_hz: f64,
    /// A state older than this is stale \[s\] (> 0, may be infinite; the node's default 0.05).
    pub state_timeout_s: f64,
    /// The monitor sample is due every this many counted periods (>= 1; the node's 10).
    pub monitor_every: u32,
}

impl PeriodParams {
    /// Each value in range, or which one is not (named as the node's parameters).
    pub fn validate(&self) -> Result<(), ConfigError> {
        use crate::node_params::names;
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(ConfigError::invalid(
                names::rate_hz,
                format!("must be finite and > 0, got {}", self.rate_hz),
            ));
        }
        if self.state_timeout_s.is_nan() || self.state_timeout_s <= 0.0 {
            return Err(ConfigError::invalid(
                names::state_timeout,
                format!("must be > 0, got {}", self.state_timeout_s),
            ));
        }
        if self.monitor_every == 0 {
            return Err(ConfigError::invalid(
                names::monitor_every,
                "must be >= 1, got 0",
            ));
        }
        Ok(())
    }
}

/// A control law as the core steps it.
pub trait Law {
    /// One step from the measured `q` \[rad\], `qd` [rad/s] towards `reference` over `dt`
    /// \[s\]: writes the torque into `tau` [N m] and returns whether it is at its limit.
    fn step_into(
        &mut self,
        q: &[f64],
        qd: &[f64],
        reference: &RefSample,
        dt: f64,
        tau: &mut [f64],
    ) -> Result<bool, StepError>;
}

impl Law for FarcLaw {
    fn step_into(
        &mut self,
        q: &[f64],
        qd: &[f64],
        reference: &RefSample,
        dt: f64,
        tau: &mut [f64],
    ) -> Result<bool, StepError> {
        let t = FarcLaw::step(self, q, qd, reference, dt)?;
        tau.copy_from_slice(t.tau.as_slice());
        Ok(t.saturated)
    }
}

impl Law for PdController {
    fn step_into(
        &mut self,
        q: &[f64],
        qd: &[f64],
        reference: &RefSample,
        _dt: f64,
        tau: &mut [f64],
    ) -> Result<bool, StepError> {
        let t = PdController::step(self, q, qd, reference)?;
        tau.copy_from_slice(&t.tau);
        Ok(t.saturated)
    }
}

impl Law for Controller {
    fn step_into(
        &mut self,
        q: &[f64],
        qd: &[f64],
        reference: &RefSample,
        dt: f64,
        tau: &mut [f64],
    ) -> Result<bool, StepError> {
        match self {
            Controller::Farc(l) => l.step_into(q, qd, reference, dt, tau),
            Controller::Pd(p) => p.step_into(q, qd, reference, dt, tau),
        }
    }
}

/// What one period produced.
#[derive(Debug, Clone, PartialEq)]
pub struct Period<'a, T> {
    /// The time this period stands for (the stamp of what is published on simulated
    /// time): the tick's deadline (timer); the state's stamp (a step) or the wake (zero torque);
    /// the state's stamp or the deadline passed.
    pub at: T,
    pub status: Status,
    /// The torque to send [N m]: the law's, or zeros.
    pub tau: &'a [f64],
    /// The step the law was given \[s\]; 0 where it did not run.
    pub dt: f64,
    /// Whether the law stepped in this period (false: zero torque, or a held tick).
    pub stepped: bool,
    /// Timer trigger: how much later than the least-delayed state the stepped state
    /// arrived, by its stamp ([`StampAge`]) \[s\]; its reference was taken that much before
    /// its receipt. 0 where the law did not step, and on the other triggers.
    pub state_age_s: f64,
    /// The latest state \[rad\], [rad/s] (zeros before the first).
    pub q: &'a [f64],
    pub qd: &'a [f64],
    /// When the monitor sample is due: the reference of this period (the tracking error
    /// is `reference - (q, qd)`).
    pub monitor: Option<&'a RefSample>,
}

/// How far a state's stamp says it is older than the least-delayed state (timer trigger).
///
/// `d = received - stamp` is the stamp clock's offset from the loop's clock plus the
/// transport latency. Its lower envelope (the running minimum, allowed to rise by
/// [`STAMP_DRIFT`] s/s so that a drifting clock is followed) stands for the offset plus the
/// smallest latency, and `d - envelope` is how much later than that the state arrived: its
/// *age*. A constant latency cannot be told from a clock offset and gives age 0. A stamp
/// that does not advance (a publisher that leaves it zero, a repeated stamp) or that is
/// more than [`STAMP_JUMP_S`] off the envelope (a restarted publisher, a reset clock) gives
/// age 0 and starts the envelope again, so such a publisher gets the receipt-time rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StampAge<T> {
    /// (stamp, receipt, envelope \[s\]) of the latest state seen.
    last: Option<(T, T, f64)>,
}

/// How fast the envelope of [`StampAge`] may rise [s/s]: clocks that drift apart by up to
/// 100 ppm are followed.
pub const STAMP_DRIFT: f64 = 1e-4;

/// A state whose `received - stamp` is farther than this from the envelope \[s\] restarts
/// [`StampAge`] (a clock jump, not a latency).
pub const STAMP_JUMP_S: f64 = 1.0;

impl<T: LoopTime> Default for StampAge<T> {
    fn default() -> Self {
        StampAge { last: None }
    }
}

impl<T: LoopTime> StampAge<T> {
    /// The age \[s\] (>= 0) of a state stamped `stamp` and received at `received`; updates
    /// the envelope.
    pub fn age(&mut self, stamp: T, received: T) -> f64 {
        let d = received.seconds_since(stamp);
        let age = match self.last {
            Some((last_stamp, last_received, envelope)) if stamp > last_stamp => {
                let risen = envelope + STAMP_DRIFT * received.seconds_since(last_received).max(0.0);
                if (d - risen).abs() > STAMP_JUMP_S {
                    None
                } else {
                    let envelope = d.min(risen);
                    self.last = Some((stamp, received, envelope));
                    Some(d - envelope)
                }
            }
            _ => None,
        };
        age.unwrap_or_else(|| {
            self.last = Some((stamp, received, d));
            0.0
        })
    }

    /// Forget the envelope (the next state has age 0).
    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// The control period of one loop (see the module doc). `T`: the loop's clock.
#[derive(Debug, Clone)]
pub struct ControlCore<T: LoopTime> {
    params: PeriodParams,
    /// One period, on the loop's clock and in seconds.
    period: T,
    period_s: f64,
    trajectory: TrajectoryConfig,
    reference: RefSample,
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Vec<f64>,
    /// The trajectory's time origin.
    t0: Option<T>,
    /// The newest state stepped (state and simulated-clock triggers).
    last_seq: u64,
    last_stamp: Option<T>,
    /// Simulated clock: the next deadline.
    next_deadline: Option<T>,
    /// State trigger: when the last command went out.
    last_output: Option<T>,
    /// Timer: the status of the newest step while its torque is still out (`None` before
    /// the first step, after zero torque and after a restart).
    last_step: Option<Status>,
    /// Timer: periods since the newest step (held ticks and the periods they skipped).
    held_periods: u64,
    /// Timer: the stepped state's age from its stamp.
    stamp_age: StampAge<T>,
    counts: Counts,
}

impl<T: LoopTime> ControlCore<T> {
    /// A core for `n` joints following `trajectory`; every buffer is allocated here.
    pub fn new(
        params: PeriodParams,
        trajectory: TrajectoryConfig,
        n: usize,
    ) -> Result<Self, ConfigError> {
        params.validate()?;
        trajectory.validate(n)?;
        let period = T::period(params.rate_hz);
        Ok(ControlCore {
            params,
            period,
            period_s: period.span_seconds(),
            trajectory,
            reference: RefSample::zeros(n),
            q: vec![0.0; n],
            qd: vec![0.0; n],
            tau: vec![0.0; n],
            t0: None,
            last_seq: 0,
            last_stamp: None,
            next_deadline: None,
            last_output: None,
            last_step: None,
            held_periods: 0,
            stamp_age: StampAge::default(),
            counts: Counts::default(),
        })
    }

    pub fn n(&self) -> usize {
        self.q.len()
    }

    pub fn params(&self) -> &PeriodParams {
        &self.params
    }

    /// Change the run-time parameters (`state_timeout_s`, `monitor_every`); the trigger
    /// and the rate are fixed for the core's life.
    pub fn set_params(&mut self, params: PeriodParams) -> Result<(), ConfigError> {
        params.validate()?;
        if params.trigger != self.params.trigger {
            return Err(ConfigError::invalid("trigger", "cannot change at run time"));
        }
        if params.rate_hz != self.params.rate_hz {
            return Err(ConfigError::invalid("rate_hz", "cannot change at run time"));
        }
        self.params = params;
        Ok(())
    }

    /// The counters since start.
    pub fn counts(&self) -> &Counts {
        &self.counts
    }

    /// The trajectory's time origin, once set.
    pub fn t0(&self) -> Option<T> {
        self.t0
    }

    /// The reference of the last period that sampled it.
    pub fn reference(&self) -> &RefSample {
        &self.reference
    }

    /// The controller restarts: the next step starts the trajectory again from `t = 0`
    /// and takes one period as its `dt`, as a restarted node does (the counters go on).
    pub fn restart(&mut self) {
        self.t0 = None;
        self.last_stamp = None;
        self.next_deadline = None;
        self.last_output = None;
        self.last_step = None;
        self.held_periods = 0;
        self.stamp_age.reset();
    }

    /// The final command when the loop stops: zero torque.
    pub fn stop(&mut self) -> &[f64] {
        self.tau.fill(0.0);
        &self.tau
    }

    /// One call of the loop: `wake` says why and when, `state` is the latest state (or
    /// none yet). Returns what to send, or `None` when no period is due (only the state
    /// and simulated-clock triggers wait). Allocates nothing.
    ///
    /// Panics if `wake` is not of the core's trigger or `state` does not have `n` joints
    /// (misuse, not a run-time condition).
    pub fn period<L: Law + ?Sized>(
        &mut self,
        law: &mut L,
        wake: Wake<T>,
        state: Option<Sample<'_, T>>,
    ) -> Option<Period<'_, T>> {
        assert_eq!(
            wake.trigger(),
            self.params.trigger,
            "a {:?} core woken by {wake:?}",
            self.params.trigger
        );
        if let Some(s) = &state {
            assert!(
                s.q.len() == self.n() && s.qd.len() == self.n(),
                "a state of {} / {} values for {} joints",
                s.q.len(),
                s.qd.len(),
                self.n()
            );
            self.q.copy_from_slice(s.q);
            self.qd.copy_from_slice(s.qd);
        }
        let timeout = self.params.state_timeout_s;
        let fresh_at = |now: T| state.is_some_and(|s| now.seconds_since(s.received) <= timeout);
        let had_state = state.is_some();
        // (time of the period, status, dt, whether a monitor sample may be due, stepped)
        let mut state_age_s = 0.0;
        let (at, status, dt, monitored, stepped) = match wake {
            Wake::Timer {
                deadline,
                woke,
                skipped,
            } => {
                self.counts.periods += 1;
                match (state, &self.last_step) {
                    (Some(s), Some(last)) if fresh_at(woke) && s.seq == self.last_seq => {
                        let status = last.clone();
                        self.counts.held += 1;
                        self.held_periods += 1 + skipped;
                        (deadline, status, 0.0, true, false)
                    }
                    (Some(s), _) if fresh_at(woke) => {
                        self.take_seq(s.seq);
                        let age = self.stamp_age.age(s.stamp, s.received);
                        let t0 = *self.t0.get_or_insert(s.received);
                        let dt = self.period_s * (1 + skipped + self.held_periods) as f64;
                        state_age_s = age;
                        let status = self.step(law, s.received.seconds_since(t0) - age, dt);
                        self.last_step = Some(status.clone());
                        self.held_periods = 0;
                        (deadline, status, dt, true, true)
                    }
                    _ => {
                        self.last_step = None;
                        self.held_periods = 0;
                        (deadline, self.zero(had_state), 0.0, false, false)
                    }
                }
            }
            Wake::State { now } => {
                let fresh = fresh_at(now);
                match state {
                    Some(s) if s.seq != self.last_seq && fresh => {
                        self.take_seq(s.seq);
                        let t0 = *self.t0.get_or_insert(s.stamp);
                        let dt = match self.last_stamp {
                            Some(l) if s.stamp > l => s.stamp.seconds_since(l),
                            _ => self.period_s,
                        };
                        let status = self.step(law, s.stamp.seconds_since(t0), dt);
                        self.last_stamp = Some(s.stamp);
                        self.last_output = Some(now);
                        self.counts.periods += 1;
                        (s.stamp, status, dt, true, true)
                    }
                    _ if !fresh
                        && self
                            .last_output
                            .is_none_or(|l| now.seconds_since(l) >= self.period_s) =>
                    {
                        self.last_output = Some(now);
                        (now, self.zero(had_state), 0.0, false, false)
                    }
                    _ => return None,
                }
            }
            Wake::SimClock { clock } => match state {
                Some(s)
                    if s.seq != self.last_seq
                        && self.next_deadline.is_none_or(|d| s.stamp >= d) =>
                {
                    self.take_seq(s.seq);
                    let t0 = *self.t0.get_or_insert(s.stamp);
                    let dt = self.last_stamp.map_or(self.period_s, |l| {
                        s.stamp.seconds_since(l).max(self.period_s)
                    });
                    let status = self.step(law, s.stamp.seconds_since(t0), dt);
                    self.last_stamp = Some(s.stamp);
                    self.next_deadline = Some(s.stamp.plus(self.period));
                    self.counts.periods += 1;
                    (s.stamp, status, dt, true, true)
                }
                _ => {
                    // The clock passes a deadline without a fresh state: zero torque, and
                    // the reference goes on on the clock.
                    let clock = clock?;
                    let deadline = *self.next_deadline.get_or_insert(clock);
                    let stale = state.is_none_or(|s| clock.seconds_since(s.stamp) > timeout);
                    if !(clock >= deadline && stale) {
                        return None;
                    }
                    let status = self.zero(had_state);
                    self.counts.periods += 1;
                    let t0 = *self.t0.get_or_insert(deadline);
                    self.trajectory
                        .sample(deadline.seconds_since(t0), &mut self.reference);
                    self.next_deadline = Some(deadline.next_after(self.period, clock));
                    (deadline, status, 0.0, true, false)
                }
            },
        };
        self.counts.by_status[status.kind().index()] += 1;
        let monitor = monitored
            && self
                .counts
                .periods
                .is_multiple_of(u64::from(self.params.monitor_every));
        Some(Period {
            at,
            status,
            tau: &self.tau,
            dt,
            stepped,
            state_age_s,
            q: &self.q,
            qd: &self.qd,
            monitor: monitor.then_some(&self.reference),
        })
    }

    /// The law's step at trajectory time `t` \[s\] over `dt` \[s\] on the state in `q`, `qd`;
    /// zero torque if it fails or its torque is not finite.
    fn step<L: Law + ?Sized>(&mut self, law: &mut L, t: f64, dt: f64) -> Status {
        self.trajectory.sample(t, &mut self.reference);
        match law.step_into(&self.q, &self.qd, &self.reference, dt, &mut self.tau) {
            Ok(saturated) => {
                if let Some((joint, &value)) =
                    self.tau.iter().enumerate().find(|(_, v)| !v.is_finite())
                {
                    self.tau.fill(0.0);
                    Status::StepFailed(PeriodError::NonFiniteTorque { joint, value })
                } else if saturated {
                    Status::Saturated
                } else {
                    Status::Ok
                }
            }
            Err(e) => {
                self.tau.fill(0.0);
                Status::StepFailed(e.into())
            }
        }
    }

    /// The state numbered `seq` is stepped: the ones between it and the last stepped were
    /// superseded (a `seq` at or below the last, as after a restarted subscriber, counts
    /// none).
    fn take_seq(&mut self, seq: u64) {
        self.counts.superseded += seq.saturating_sub(self.last_seq + 1);
        self.last_seq = seq;
    }

    /// No fresh state: zero torque.
    fn zero(&mut self, had_state: bool) -> Status {
        self.tau.fill(0.0);
        if had_state {
            Status::Stale
        } else {
            Status::NoStateYet
        }
    }
}

#[cfg(test)]
mod tests {
    //! One test per failure mode and per rule of the module doc's table, named for what it
    //! asserts (in the manner of ros2_controllers' `DropInfiniteCommandCallbackTest`).

    use super::*;
    use crate::trajectory::JointSinusoid;

    const MS: i64 = 1_000_000;

    /// A law that returns a set torque and records what it was given.
    struct Probe {
        tau: [f64; 2],
        saturated: bool,
        fail: Option<StepError>,
        /// (dt, q_ref, q) of every step.
        steps: Vec<(f64, Vec<f64>, Vec<f64>)>,
    }

    impl Probe {
        fn new() -> Self {
            Probe {
                tau: [3.0, -4.0],
                saturated: false,
                fail: None,
                steps: Vec::new(),
            }
        }
    }

    impl Law for Probe {
        fn step_into(
            &mut self,
            q: &[f64],
            _qd: &[f64],
            reference: &RefSample,
            dt: f64,
            tau: &mut [f64],
        ) -> Result<bool, StepError> {
            self.steps.push((dt, reference.q.clone(), q.to_vec()));
            if let Some(e) = &self.fail {
                return Err(e.clone());
            }
            tau.copy_from_slice(&self.tau);
            Ok(self.saturated)
        }
    }

    /// A reference that changes with every nanosecond that matters here.
    fn trajectory() -> TrajectoryConfig {
        TrajectoryConfig::Sinusoid(JointSinusoid {
            offset: vec![0.1, -0.2],
            amplitude: vec![0.5, 0.3],
            omega: vec![2.0, 3.0],
            phase: vec![0.0, 1.0],
        })
    }

    fn q_ref_at(t: f64) -> Vec<f64> {
        let mut r = RefSample::zeros(2);
        trajectory().sample(t, &mut r);
        r.q
    }

    fn core(trigger: Trigger) -> ControlCore<i64> {
        ControlCore::new(
            PeriodParams {
                trigger,
                rate_hz: 1000.0,
                state_timeout_s: 0.05,
                monitor_every: 10,
            },
            trajectory(),
            2,
        )
        .unwrap()
    }

    const Q: [f64; 2] = [0.4, 1.1];
    const QD: [f64; 2] = [0.01, -0.02];

    fn sample(seq: u64, stamp: i64, received: i64) -> Option<Sample<'static, i64>> {
        Some(Sample {
            seq,
            stamp,
            received,
            q: &Q,
            qd: &QD,
        })
    }

    fn tick(deadline: i64) -> Wake<i64> {
        Wake::Timer {
            deadline,
            woke: deadline,
            skipped: 0,
        }
    }

    /// (status, tau, dt, monitor due, at) of one period.
    type Seen = (Status, Vec<f64>, f64, bool, i64);

    fn run(
        c: &mut ControlCore<i64>,
        law: &mut Probe,
        wake: Wake<i64>,
        state: Option<Sample<'_, i64>>,
    ) -> Option<Seen> {
        c.period(law, wake, state)
            .map(|p| (p.status, p.tau.to_vec(), p.dt, p.monitor.is_some(), p.at))
    }

    fn due(
        c: &mut ControlCore<i64>,
        law: &mut Probe,
        wake: Wake<i64>,
        state: Option<Sample<'_, i64>>,
    ) -> Seen {
        run(c, law, wake, state).expect("a period is due")
    }

    #[test]
    fn no_state_yet_gives_zero_torque_and_does_not_step_the_law() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        let (status, tau, dt, monitor, _) = due(&mut c, &mut law, tick(0), None);
        assert_eq!(status, Status::NoStateYet);
        assert_eq!(tau, [0.0, 0.0]);
        assert_eq!((dt, monitor), (0.0, false));
        assert!(law.steps.is_empty());
        assert_eq!(c.counts().of(StatusKind::NoStateYet), 1);
        assert_eq!(c.t0(), None, "no trajectory origin without a state");
    }

    #[test]
    fn stale_state_gives_zero_torque_after_the_law_had_run() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        let s = sample(1, 0, 0);
        assert_eq!(due(&mut c, &mut law, tick(0), s).1, [3.0, -4.0]);
        // 50 ms after receipt it is still fresh; a nanosecond later it is stale.
        assert_eq!(due(&mut c, &mut law, tick(50 * MS), s).0, Status::Ok);
        let (status, tau, ..) = due(&mut c, &mut law, tick(50 * MS + 1), s);
        assert_eq!(status, Status::Stale);
        assert_eq!(tau, [0.0, 0.0]);
        assert_eq!(
            law.steps.len(),
            1,
            "stepped once; held while fresh; not run when stale"
        );
        assert_eq!(c.counts().held(), 1);
        assert_eq!(c.counts().without_state(), 1);
        assert_eq!(c.counts().periods(), 3);
    }

    #[test]
    fn state_returning_after_staleness_resumes_on_the_same_trajectory_clock() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        due(&mut c, &mut law, tick(5 * MS), sample(1, 0, 5 * MS));
        for k in 1..=100 {
            let seen = due(&mut c, &mut law, tick((5 + k) * MS), sample(1, 0, 5 * MS));
            assert_eq!(seen.0, if k <= 50 { Status::Ok } else { Status::Stale });
        }
        let (status, tau, dt, ..) = due(&mut c, &mut law, tick(106 * MS), sample(2, 0, 106 * MS));
        assert_eq!(status, Status::Ok);
        assert_eq!(tau, [3.0, -4.0]);
        // The trajectory did not restart: t = deadline - t0, t0 the first fresh tick.
        assert_eq!(c.t0(), Some(5 * MS));
        assert_eq!(law.steps.last().unwrap().1, q_ref_at(0.101));
        assert_eq!(dt, 1e-3, "one period (the timer skipped none)");
    }

    #[test]
    fn t0_is_the_receipt_of_the_first_state_stepped_and_t_follows_receipts_on_time() {
        // Stamps on another clock; the second state is as late after its stamp as the first.
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        due(&mut c, &mut law, tick(MS), None);
        due(&mut c, &mut law, tick(2 * MS), sample(1, 777, 2 * MS - 10));
        assert_eq!(c.t0(), Some(2 * MS - 10));
        due(
            &mut c,
            &mut law,
            tick(7 * MS),
            sample(2, 777 + 4 * MS, 6 * MS - 10),
        );
        assert_eq!(law.steps[0].1, q_ref_at(0.0));
        assert_eq!(
            law.steps[1].1,
            q_ref_at(0.004),
            "the reference at the state's receipt"
        );
    }

    #[test]
    fn a_fresh_state_already_stepped_holds_the_last_torque_without_stepping_the_law() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        due(&mut c, &mut law, tick(0), sample(1, 0, 0));
        law.tau = [7.0, 8.0];
        law.saturated = true;
        for k in 1..=4 {
            let (status, tau, dt, _, at) = due(&mut c, &mut law, tick(k * MS), sample(1, 0, 0));
            assert_eq!(
                (status, tau, dt, at),
                (Status::Ok, vec![3.0, -4.0], 0.0, k * MS)
            );
        }
        assert_eq!(
            law.steps.len(),
            1,
            "the adaptation does not integrate a held tick"
        );
        assert_eq!(c.counts().held(), 4);
        let p = c.period(&mut law, tick(5 * MS), sample(1, 0, 0)).unwrap();
        assert!(!p.stepped);
        // The next new state steps, over the held ticks.
        let (status, tau, dt, ..) = due(&mut c, &mut law, tick(6 * MS), sample(2, 0, 6 * MS));
        assert_eq!((status, tau), (Status::Saturated, vec![7.0, 8.0]));
        assert_eq!(dt, 6e-3, "dt covers the five held ticks and this one");
        assert_eq!(
            c.counts().of(StatusKind::Ok),
            6,
            "held ticks count under the held step's status"
        );
    }

    #[test]
    fn a_gap_in_the_state_stream_adds_no_phantom_error_to_the_next_step() {
        // The state of t = 0 is the last before a 25 ms gap (the loop stalled, or the DDS
        // path did): held, never re-stepped against a later reference; the next state is
        // compared with the reference at its own time.
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        due(&mut c, &mut law, tick(0), sample(1, 0, 0));
        let resumed = Wake::Timer {
            deadline: 25 * MS,
            woke: 25 * MS + 100_000,
            skipped: 24,
        };
        let (status, _, dt, ..) = due(&mut c, &mut law, resumed, sample(1, 0, 0));
        assert_eq!((status, dt), (Status::Ok, 0.0));
        assert_eq!(law.steps.len(), 1);
        due(
            &mut c,
            &mut law,
            tick(26 * MS),
            sample(2, 0, 25 * MS + 500_000),
        );
        assert_eq!(law.steps[1].1, q_ref_at(0.0255));
        assert!(
            (law.steps[1].0 - 26e-3).abs() < 1e-15,
            "dt over the gap: {}",
            law.steps[1].0
        );
    }

    /// The age of the stepped state, from a timer period on `state`.
    fn age_of(
        c: &mut ControlCore<i64>,
        law: &mut Probe,
        at: i64,
        state: Option<Sample<'_, i64>>,
    ) -> f64 {
        c.period(law, tick(at), state)
            .expect("a period is due")
            .state_age_s
    }

    #[test]
    fn a_late_state_is_compared_with_the_reference_at_its_stamps_time_not_its_receipt() {
        // Stamps on another clock (7 s ahead), states written every 1 ms and received
        // 0.3 ms later; the third is received 8 ms late (a stalled writer or transport).
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        let stamp = |k: i64| 7_000 * MS + k * MS;
        assert_eq!(
            age_of(&mut c, &mut law, MS, sample(1, stamp(0), 300_000)),
            0.0
        );
        assert_eq!(
            age_of(&mut c, &mut law, 2 * MS, sample(2, stamp(1), MS + 300_000)),
            0.0
        );
        let age = age_of(
            &mut c,
            &mut law,
            11 * MS,
            sample(3, stamp(2), 10 * MS + 300_000),
        );
        // (less the envelope's allowed drift over the 9 ms: 0.9 us)
        assert!((age - 8e-3).abs() < 2e-6, "age {age}");
        // t0 is the first state's receipt: the late state's reference is at its write time,
        // 2 ms after the first state's (plus the envelope's drift allowance), not at its
        // receipt (10 ms after).
        let (q_ref, expect) = (&law.steps[2].1, q_ref_at(2e-3 + 0.9e-6));
        assert!(
            q_ref.iter().zip(&expect).all(|(a, b)| (a - b).abs() < 1e-9),
            "{q_ref:?} vs {expect:?}"
        );
        // The next state on time: age 0 again.
        assert!(
            age_of(
                &mut c,
                &mut law,
                12 * MS,
                sample(4, stamp(11), 11 * MS + 300_000)
            )
            .abs()
                < 1e-12
        );
    }

    #[test]
    fn a_stamp_that_does_not_advance_or_jumps_gives_the_receipt_time() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        // A publisher that leaves the stamp zero: the late state is taken at its receipt.
        due(&mut c, &mut law, tick(0), sample(1, 0, 0));
        due(&mut c, &mut law, tick(MS), sample(2, 0, MS));
        assert_eq!(age_of(&mut c, &mut law, 10 * MS, sample(3, 0, 9 * MS)), 0.0);
        assert_eq!(law.steps[2].1, q_ref_at(9e-3));
        // A stamp clock that jumps (a restarted publisher): age 0, the envelope starts again.
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        due(&mut c, &mut law, tick(0), sample(1, 500_000 * MS, 0));
        due(&mut c, &mut law, tick(MS), sample(2, 500_001 * MS, MS));
        assert_eq!(
            age_of(
                &mut c,
                &mut law,
                3 * MS,
                sample(3, 500_002 * MS - 2_000 * MS, 2 * MS)
            ),
            0.0
        );
        assert_eq!(
            age_of(
                &mut c,
                &mut law,
                4 * MS,
                sample(4, 500_003 * MS - 2_000 * MS, 3 * MS)
            ),
            0.0
        );
        assert!(
            age_of(
                &mut c,
                &mut law,
                6 * MS,
                sample(5, 500_004 * MS - 2_000 * MS, 6 * MS)
            ) > 1e-3
        );
    }

    #[test]
    fn stamp_age_follows_a_clock_that_drifts_50_ppm_and_sees_latency_above_its_floor() {
        // 1000 s of states every 1 ms whose stamp clock runs 50 ppm slow (receipt - stamp
        // grows 50 us a second): the envelope follows, ages stay 0.
        let mut a = StampAge::<f64>::default();
        let mut worst = 0.0f64;
        for k in 0..1_000_000u64 {
            let stamp = k as f64 * 1e-3;
            let received = stamp * (1.0 + 50e-6) + 2e-4;
            worst = worst.max(a.age(stamp, received));
        }
        assert!(worst < 1e-9, "age {worst} s from drift alone");
        // A state 5 ms above the floor is 5 ms old.
        let stamp = 1_000_000.0 * 1e-3;
        let age = a.age(stamp, stamp * (1.0 + 50e-6) + 2e-4 + 5e-3);
        assert!((age - 5e-3).abs() < 1e-6, "age {age}");
    }

    #[test]
    fn a_failed_step_is_not_retried_on_the_same_state_and_its_zero_torque_is_held() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        law.fail = Some(StepError::BadStep(0.0));
        let (status, tau, ..) = due(&mut c, &mut law, tick(0), sample(1, 0, 0));
        assert!(matches!(status, Status::StepFailed(_)));
        let (again, tau_again, ..) = due(&mut c, &mut law, tick(MS), sample(1, 0, 0));
        assert_eq!((again, tau_again), (status, tau));
        assert_eq!(law.steps.len(), 1);
    }

    #[test]
    fn skipped_timer_periods_lengthen_dt_by_whole_periods() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        due(&mut c, &mut law, tick(0), sample(1, 0, 0));
        let late = Wake::Timer {
            deadline: 4 * MS,
            woke: 4 * MS + 300_000,
            skipped: 3,
        };
        let (_, _, dt, ..) = due(&mut c, &mut law, late, sample(2, 0, 4 * MS));
        assert_eq!(dt, 4e-3);
        assert_eq!(
            law.steps[1].0, 4e-3,
            "the law integrates over the whole gap"
        );
        assert_eq!(law.steps[1].1, q_ref_at(0.004));
    }

    #[test]
    fn non_finite_torque_is_replaced_by_zero_and_counted_as_a_step_failure() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        law.tau = [1.0, f64::NAN];
        let (status, tau, ..) = due(&mut c, &mut law, tick(0), sample(1, 0, 0));
        assert!(
            matches!(
                status,
                Status::StepFailed(PeriodError::NonFiniteTorque { joint: 1, value }) if value.is_nan()
            ),
            "{status:?}"
        );
        assert_eq!(tau, [0.0, 0.0]);
        assert_eq!(c.counts().of(StatusKind::StepFailed), 1);
        law.tau = [f64::INFINITY, 0.0];
        let (status, tau, ..) = due(&mut c, &mut law, tick(MS), sample(2, 0, MS));
        assert_eq!(
            status,
            Status::StepFailed(PeriodError::NonFiniteTorque {
                joint: 0,
                value: f64::INFINITY
            })
        );
        assert_eq!(tau, [0.0, 0.0]);
    }

    #[test]
    fn a_failed_step_gives_zero_torque_and_the_laws_error() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        due(&mut c, &mut law, tick(0), sample(1, 0, 0));
        law.fail = Some(StepError::NonFiniteOutput { what: "tau" });
        let (status, tau, ..) = due(&mut c, &mut law, tick(MS), sample(2, 0, MS));
        assert_eq!(
            status,
            Status::StepFailed(PeriodError::Step(StepError::NonFiniteOutput {
                what: "tau"
            }))
        );
        assert_eq!(tau, [0.0, 0.0], "not the previous period's torque");
        assert!(
            status.kind().had_fresh_state(),
            "the state was fine: the law failed"
        );
        assert_eq!(c.counts().of(StatusKind::StepFailed), 1);
        assert_eq!(c.counts().of(StatusKind::Ok), 1);
    }

    #[test]
    fn saturated_torque_is_sent_and_counted_as_saturated() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        law.saturated = true;
        let (status, tau, ..) = due(&mut c, &mut law, tick(0), sample(1, 0, 0));
        assert_eq!(status, Status::Saturated);
        assert!(status.is_law_torque());
        assert_eq!(tau, [3.0, -4.0]);
        assert_eq!(c.counts().of(StatusKind::Saturated), 1);
        assert_eq!(c.counts().of(StatusKind::Ok), 0);
    }

    #[test]
    fn monitor_sample_is_due_every_monitor_every_th_period_with_a_fresh_state() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        let mut due_at = Vec::new();
        for k in 1..=40i64 {
            // Periods 21..=30 have no fresh state (received more than 50 ms before).
            let received = if (21..=30).contains(&k) {
                0
            } else {
                k * MS + 60 * MS
            };
            let seen = due(
                &mut c,
                &mut law,
                tick(k * MS + 60 * MS),
                sample(1, 0, received),
            );
            if seen.3 {
                due_at.push(k);
            }
        }
        // Counted periods 10, 20, (30: stale, none), 40.
        assert_eq!(due_at, [10, 20, 40]);
        let mut c = core(Trigger::Timer);
        let p = c.period(&mut law, tick(0), sample(1, 0, 0)).unwrap();
        assert!(p.monitor.is_none());
        c.set_params(PeriodParams {
            monitor_every: 1,
            ..*c.params()
        })
        .unwrap();
        let p = c.period(&mut law, tick(MS), sample(2, 0, MS)).unwrap();
        assert_eq!(
            p.monitor.unwrap().q,
            q_ref_at(0.001),
            "the reference of this period"
        );
    }

    #[test]
    fn final_command_is_zero_torque_whatever_the_last_one_was() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        assert_eq!(
            due(&mut c, &mut law, tick(0), sample(1, 0, 0)).1,
            [3.0, -4.0]
        );
        assert_eq!(c.stop(), [0.0, 0.0]);
    }

    #[test]
    fn restart_starts_the_trajectory_again_at_the_next_step() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        due(&mut c, &mut law, tick(0), sample(1, 0, 0));
        due(&mut c, &mut law, tick(3 * MS), sample(2, 0, 3 * MS));
        c.restart();
        due(&mut c, &mut law, tick(4 * MS), sample(3, 0, 4 * MS));
        assert_eq!(c.t0(), Some(4 * MS));
        assert_eq!(law.steps[2].1, q_ref_at(0.0));
    }

    #[test]
    fn state_trigger_steps_once_per_new_state_timed_by_its_stamps() {
        let (mut c, mut law) = (core(Trigger::State), Probe::new());
        let wake = |ns| Wake::State { now: ns };
        // Stamps on the plant's clock (1000 s), receipt on the loop's.
        let s1 = sample(1, 1_000_000 * MS, 10 * MS);
        let (status, _, dt, _, at) = due(&mut c, &mut law, wake(10 * MS), s1);
        assert_eq!((status, dt, at), (Status::Ok, 1e-3, 1_000_000 * MS));
        assert_eq!(
            run(&mut c, &mut law, wake(10 * MS + 200_000), s1),
            None,
            "same state: wait"
        );
        let s2 = sample(2, 1_000_000 * MS + 3 * MS, 11 * MS);
        let (_, _, dt, ..) = due(&mut c, &mut law, wake(11 * MS), s2);
        assert_eq!(dt, 3e-3, "dt = stamp - previous stamp");
        assert_eq!(law.steps[1].1, q_ref_at(0.003), "t = stamp - t0");
        // A stamp that does not advance: one period.
        let s3 = sample(3, 1_000_000 * MS + 3 * MS, 12 * MS);
        assert_eq!(due(&mut c, &mut law, wake(12 * MS), s3).2, 1e-3);
        assert_eq!(c.counts().periods(), 3);
        assert_eq!(c.counts().of(StatusKind::Ok), 3);
    }

    #[test]
    fn states_replaced_before_a_period_took_them_are_counted_superseded_on_every_trigger() {
        let wake_state = |ns| Wake::State { now: ns };
        for trigger in [Trigger::State, Trigger::Timer] {
            let (mut c, mut law) = (core(trigger), Probe::new());
            let wake = |k: i64| match trigger {
                Trigger::State => wake_state(k * MS),
                _ => tick(k * MS),
            };
            // States 1, 2 and 3 arrive before the first period: 3 is stepped, 1 and 2 were
            // replaced. Then 4 is stepped, 5-9 replaced, 10 stepped.
            due(&mut c, &mut law, wake(1), sample(3, MS, MS));
            assert_eq!(c.counts().superseded(), 2, "{trigger:?}");
            due(&mut c, &mut law, wake(2), sample(4, 2 * MS, 2 * MS));
            assert_eq!(
                c.counts().superseded(),
                2,
                "{trigger:?}: none between 3 and 4"
            );
            due(&mut c, &mut law, wake(3), sample(10, 3 * MS, 3 * MS));
            assert_eq!(c.counts().superseded(), 7, "{trigger:?}");
            assert_eq!(law.steps.len(), 3, "{trigger:?}");
            assert_eq!(law.steps.len() as u64 + c.counts().superseded(), 10);
            // A renumbered stream (a restarted subscriber) supersedes nothing.
            due(&mut c, &mut law, wake(4), sample(1, 4 * MS, 4 * MS));
            assert_eq!(c.counts().superseded(), 7, "{trigger:?}");
        }
    }

    #[test]
    fn state_trigger_sends_zero_torque_once_a_period_while_stale() {
        let (mut c, mut law) = (core(Trigger::State), Probe::new());
        let wake = |ns| Wake::State { now: ns };
        assert_eq!(due(&mut c, &mut law, wake(0), None).0, Status::NoStateYet);
        assert_eq!(
            run(&mut c, &mut law, wake(MS / 2), None),
            None,
            "within the period"
        );
        assert_eq!(due(&mut c, &mut law, wake(MS), None).0, Status::NoStateYet);
        let s = sample(1, 0, 2 * MS);
        assert_eq!(due(&mut c, &mut law, wake(2 * MS), s).0, Status::Ok);
        // Fresh but not new: wait (no zero torque while the state is fresh).
        assert_eq!(run(&mut c, &mut law, wake(40 * MS), s), None);
        let (status, tau, ..) = due(&mut c, &mut law, wake(53 * MS), s);
        assert_eq!((status, tau), (Status::Stale, vec![0.0, 0.0]));
        // A new state that is already stale does not step the law either.
        let old = sample(2, MS, 3 * MS);
        assert_eq!(due(&mut c, &mut law, wake(54 * MS), old).0, Status::Stale);
        assert_eq!(law.steps.len(), 1);
        assert_eq!(
            c.counts().periods(),
            1,
            "zero-torque periods are not counted"
        );
    }

    #[test]
    fn sim_clock_steps_when_a_states_stamp_reaches_the_next_deadline() {
        let (mut c, mut law) = (core(Trigger::SimClock), Probe::new());
        let clock = |ns| Wake::SimClock { clock: Some(ns) };
        let (status, _, dt, _, at) = due(&mut c, &mut law, clock(0), sample(1, 0, 0));
        assert_eq!((status, dt, at), (Status::Ok, 1e-3, 0));
        // Half a period later: not yet (and the state is fresh: no zero torque).
        assert_eq!(
            run(&mut c, &mut law, clock(MS / 2), sample(2, MS / 2, MS / 2)),
            None
        );
        let (_, _, dt, _, at) = due(&mut c, &mut law, clock(MS), sample(3, MS, MS));
        assert_eq!((dt, at), (1e-3, MS));
        // Two periods on: dt = stamp - previous stamp; never less than one period.
        assert_eq!(
            due(&mut c, &mut law, clock(3 * MS), sample(4, 3 * MS, 0)).2,
            2e-3
        );
        assert_eq!(law.steps[2].1, q_ref_at(0.003));
        assert_eq!(c.counts().periods(), 3);
    }

    #[test]
    fn sim_clock_sends_zero_torque_at_each_deadline_passed_without_state_and_the_reference_goes_on()
    {
        let (mut c, mut law) = (core(Trigger::SimClock), Probe::new());
        let clock = |ns| Wake::SimClock { clock: Some(ns) };
        assert_eq!(
            run(&mut c, &mut law, Wake::SimClock { clock: None }, None),
            None
        );
        let base = 1_000_000 * MS;
        let (status, _, _, _, at) = due(&mut c, &mut law, clock(base), None);
        assert_eq!((status, at), (Status::NoStateYet, base));
        assert_eq!(c.t0(), Some(base), "t0: the first deadline passed");
        assert_eq!(run(&mut c, &mut law, clock(base + MS / 2), None), None);
        // The clock jumps 3.5 periods: one zero command, at the deadline passed; the next
        // deadline is the first on the grid after the clock.
        assert_eq!(
            due(&mut c, &mut law, clock(base + 4 * MS + MS / 2), None).4,
            base + MS
        );
        assert_eq!(
            run(&mut c, &mut law, clock(base + 4 * MS + 900_000), None),
            None
        );
        assert_eq!(
            due(&mut c, &mut law, clock(base + 5 * MS), None).4,
            base + 5 * MS
        );
        // The 10th counted period has the monitor sample, with the reference on the clock.
        for k in 6..=11 {
            assert!(!due(&mut c, &mut law, clock(base + k * MS), None).3);
        }
        let p = c.period(&mut law, clock(base + 12 * MS), None).unwrap();
        assert!(p.monitor.is_some());
        assert_eq!(p.monitor.unwrap().q, q_ref_at(0.012));
        assert!(law.steps.is_empty());
        assert_eq!(c.counts().of(StatusKind::NoStateYet), 10);
    }

    #[test]
    fn sim_clock_goes_stale_by_the_stamp_not_by_receipt() {
        let (mut c, mut law) = (core(Trigger::SimClock), Probe::new());
        let clock = |ns| Wake::SimClock { clock: Some(ns) };
        let s = sample(1, 0, 0);
        due(&mut c, &mut law, clock(0), s);
        // The clock moves on without a new state: fresh up to 50 ms of sim time.
        assert_eq!(run(&mut c, &mut law, clock(50 * MS), s), None);
        let (status, ..) = due(&mut c, &mut law, clock(50 * MS + 1), s);
        assert_eq!(status, Status::Stale);
    }

    #[test]
    fn offline_clock_gives_t_equal_k_dt_exactly() {
        let mut c = ControlCore::<f64>::new(
            PeriodParams {
                trigger: Trigger::Timer,
                rate_hz: 3000.0,
                state_timeout_s: f64::INFINITY,
                monitor_every: 1,
            },
            trajectory(),
            2,
        )
        .unwrap();
        let mut law = Probe::new();
        let dt = 1.0 / 3000.0;
        for k in 0..100 {
            let t = k as f64 * dt;
            let s = Sample {
                seq: k + 1,
                stamp: t,
                received: t,
                q: &Q,
                qd: &QD,
            };
            let p = c
                .period(
                    &mut law,
                    Wake::Timer {
                        deadline: t,
                        woke: t,
                        skipped: 0,
                    },
                    Some(s),
                )
                .unwrap();
            assert_eq!((p.status.clone(), p.dt), (Status::Ok, dt));
            assert_eq!(p.monitor.unwrap().q, q_ref_at(t), "k = {k}");
        }
    }

    #[test]
    fn invalid_parameters_name_the_parameter() {
        let ok = PeriodParams {
            trigger: Trigger::Timer,
            rate_hz: 1000.0,
            state_timeout_s: 0.05,
            monitor_every: 10,
        };
        for (bad, name) in [
            (PeriodParams { rate_hz: 0.0, ..ok }, "rate_hz"),
            (
                PeriodParams {
                    rate_hz: f64::NAN,
                    ..ok
                },
                "rate_hz",
            ),
            (
                PeriodParams {
                    state_timeout_s: 0.0,
                    ..ok
                },
                "state_timeout",
            ),
            (
                PeriodParams {
                    state_timeout_s: f64::NAN,
                    ..ok
                },
                "state_timeout",
            ),
            (
                PeriodParams {
                    monitor_every: 0,
                    ..ok
                },
                "monitor_every",
            ),
        ] {
            let e = ControlCore::<i64>::new(bad, trajectory(), 2).unwrap_err();
            assert_eq!(e.name, name, "{bad:?}");
        }
        let mut c = ControlCore::<i64>::new(ok, trajectory(), 2).unwrap();
        let e = c
            .set_params(PeriodParams {
                trigger: Trigger::State,
                ..ok
            })
            .unwrap_err();
        assert_eq!(e.name, "trigger");
        assert_eq!(c.params(), &ok);
        assert!(
            ControlCore::<i64>::new(ok, trajectory(), 3).is_err(),
            "3 joints, 2 in the trajectory"
        );
    }

    #[test]
    #[should_panic(expected = "a Timer core woken by")]
    fn a_wake_of_another_trigger_is_misuse() {
        let (mut c, mut law) = (core(Trigger::Timer), Probe::new());
        let _ = c.period(&mut law, Wake::State { now: 0 }, None);
    }
}
