//! The control loop thread and the subscription tasks that feed it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Result;
use farc_controller::{FarcLaw, PdController, RefSample, Trajectory, TrajectoryConfig};
use futures::StreamExt;
use msgs::{
    Clock, DiagnosticArray, DiagnosticStatus, Float64MultiArray, Header, JointState, KeyValue, Time,
};
use ros_node::joints::{JointStateMapper, MappedState, Throttle};
use ros_node::params::{Changes, ParameterStore};
use ros_node::timing::{LoopStats, LoopTimer};
use ros2_client::{Publisher, Subscription};
use tokio::sync::mpsc::UnboundedReceiver;
use triple_buffer::{Input, Output, triple_buffer};

use crate::config::{Config, ControllerKind, GravityMode, Trigger};

/// Most joints a node handles (fixed-size state buffers, no allocation per sample).
pub const MAX_JOINTS: usize = 16;

/// The subscriptions; they move into their tasks.
pub struct Subs {
    pub state_sub: Subscription<JointState>,
    pub clock_sub: Option<Subscription<Clock>>,
}

/// The publishers; they move into the control thread.
pub struct Io {
    pub command_pub: Publisher<Float64MultiArray>,
    pub reference_pub: Publisher<JointState>,
    pub error_pub: Publisher<JointState>,
    pub diagnostics_pub: Publisher<DiagnosticArray>,
}

/// The latest accepted joint state, as the subscriber hands it to the loop.
#[derive(Clone, Debug)]
struct StateSample {
    /// 0 = none yet; increments with every accepted message.
    seq: u64,
    received: Option<Instant>,
    stamp_ns: i64,
    q: [f64; MAX_JOINTS],
    qd: [f64; MAX_JOINTS],
    qd_estimated: bool,
}

impl StateSample {
    fn empty() -> Self {
        StateSample {
            seq: 0,
            received: None,
            stamp_ns: 0,
            q: [0.0; MAX_JOINTS],
            qd: [0.0; MAX_JOINTS],
            qd_estimated: false,
        }
    }
}

/// Input counters shared between the subscriber and the loop.
#[derive(Default, Debug)]
struct Counters {
    accepted: AtomicU64,
    missing_joint: AtomicU64,
    bad_length: AtomicU64,
    non_finite: AtomicU64,
    no_velocity: AtomicU64,
    receive_errors: AtomicU64,
}

impl Counters {
    fn dropped(&self) -> u64 {
        self.missing_joint.load(Ordering::Relaxed)
            + self.bad_length.load(Ordering::Relaxed)
            + self.non_finite.load(Ordering::Relaxed)
            + self.no_velocity.load(Ordering::Relaxed)
            + self.receive_errors.load(Ordering::Relaxed)
    }
}

async fn state_task(
    sub: Subscription<JointState>,
    mut mapper: JointStateMapper,
    mut input: Input<StateSample>,
    counters: Arc<Counters>,
    wake: SyncSender<()>,
) {
    let n = mapper.joints().len();
    let mut mapped = MappedState::zeros(n);
    let mut throttle = Throttle::new(Duration::from_secs(1));
    let mut seq = 0u64;
    let mut stream = std::pin::pin!(sub.async_stream());
    while let Some(item) = stream.next().await {
        let msg = match item {
            Ok((msg, _info)) => msg,
            Err(e) => {
                counters.receive_errors.fetch_add(1, Ordering::Relaxed);
                if let Some(s) = throttle.ready(Instant::now()) {
                    log::warn!("joint state receive error: {e:?} ({s} more suppressed)");
                }
                continue;
            }
        };
        match mapper.map(&msg, &mut mapped) {
            Ok(()) => {
                seq += 1;
                let buf = input.input_buffer_mut();
                buf.seq = seq;
                buf.received = Some(Instant::now());
                buf.stamp_ns = mapped.stamp_ns;
                buf.q[..n].copy_from_slice(&mapped.q);
                buf.qd[..n].copy_from_slice(&mapped.qd);
                buf.qd_estimated = mapped.qd_estimated;
                input.publish();
                counters.accepted.fetch_add(1, Ordering::Relaxed);
                let _ = wake.try_send(());
            }
            Err(rejection) => {
                let c = match rejection.kind() {
                    "missing_joint" => &counters.missing_joint,
                    "bad_length" => &counters.bad_length,
                    "non_finite" => &counters.non_finite,
                    _ => &counters.no_velocity,
                };
                c.fetch_add(1, Ordering::Relaxed);
                if let Some(s) = throttle.ready(Instant::now()) {
                    log::warn!("dropped a joint state: {rejection} ({s} more suppressed)");
                }
            }
        }
    }
}

async fn clock_task(sub: Subscription<Clock>, clock_ns: Arc<AtomicI64>, wake: SyncSender<()>) {
    let mut stream = std::pin::pin!(sub.async_stream());
    while let Some(item) = stream.next().await {
        if let Ok((msg, _)) = item {
            clock_ns.fetch_max(msg.clock.to_nanos(), Ordering::SeqCst);
            let _ = wake.try_send(());
        }
    }
}

fn wall_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// Everything the loop owns.
struct ControlLoop {
    cfg: Config,
    io: Io,
    farc: FarcLaw,
    pd: PdController,
    trajectory: TrajectoryConfig,
    reference: RefSample,
    output: Output<StateSample>,
    counters: Arc<Counters>,
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Vec<f64>,
    /// Trajectory start (wall: Instant of the first fresh state; sim: its stamp).
    t0_wall: Option<Instant>,
    t0_sim: Option<i64>,
    step_failures: u64,
    publish_failures: u64,
    stale_periods: u64,
    periods: u64,
    saturated_periods: u64,
    last_state: &'static str,
    hardware_id: String,
    diag_due: Instant,
    window_overruns_start: u64,
    window_dropped_start: u64,
    throttle: Throttle,
}

/// Start the subscription tasks and run the loop on its own thread until `stop`.
#[allow(clippy::too_many_arguments)]
pub fn run(
    cfg: Config,
    subs: Subs,
    io: Io,
    store: Arc<ParameterStore>,
    changes: UnboundedReceiver<Changes>,
    runtime: &tokio::runtime::Runtime,
    stop: Arc<AtomicBool>,
    hardware_id: String,
) -> Result<()> {
    let n = cfg.joints.len();
    anyhow::ensure!(n <= MAX_JOINTS, "at most {MAX_JOINTS} joints");
    let (input, output) = triple_buffer(&StateSample::empty());
    let counters = Arc::new(Counters::default());
    let clock_ns = Arc::new(AtomicI64::new(i64::MIN));
    let (wake_tx, wake_rx) = sync_channel::<()>(256);
    let Subs {
        state_sub,
        clock_sub,
    } = subs;
    runtime.spawn(state_task(
        state_sub,
        JointStateMapper::new(cfg.joints.clone()),
        input,
        Arc::clone(&counters),
        wake_tx.clone(),
    ));
    if let Some(c) = clock_sub {
        runtime.spawn(clock_task(c, Arc::clone(&clock_ns), wake_tx));
    }
    let mut lp = ControlLoop {
        farc: FarcLaw::new(cfg.farc.clone())?,
        pd: PdController::new(cfg.pd.clone())?,
        trajectory: cfg.trajectory.clone(),
        reference: RefSample::zeros(n),
        output,
        counters,
        q: vec![0.0; n],
        qd: vec![0.0; n],
        tau: vec![0.0; n],
        t0_wall: None,
        t0_sim: None,
        step_failures: 0,
        publish_failures: 0,
        stale_periods: 0,
        periods: 0,
        saturated_periods: 0,
        last_state: "no state yet",
        hardware_id,
        diag_due: Instant::now(),
        window_overruns_start: 0,
        window_dropped_start: 0,
        throttle: Throttle::new(Duration::from_secs(1)),
        io,
        cfg,
    };
    let handle = std::thread::Builder::new()
        .name("farc_control".into())
        .spawn(move || {
            if lp.cfg.use_sim_time {
                lp.run_sim(wake_rx, changes, &store, &stop, &clock_ns)
            } else {
                match lp.cfg.trigger {
                    Trigger::Timer => lp.run_wall(changes, &store, &stop),
                    Trigger::State => lp.run_state_triggered(wake_rx, changes, &store, &stop),
                }
            }
        })?;
    handle
        .join()
        .map_err(|_| anyhow::anyhow!("control thread panicked"))?
}

impl ControlLoop {
    fn n(&self) -> usize {
        self.cfg.joints.len()
    }

    fn apply_changes(&mut self, changes: &mut UnboundedReceiver<Changes>, store: &ParameterStore) {
        let mut any = false;
        while let Ok(c) = changes.try_recv() {
            for (name, value) in &c {
                log::info!("parameter {name} = {value:?}");
            }
            any = true;
        }
        if !any {
            return;
        }
        match Config::from_source(store) {
            Ok(cfg) => {
                if let Err(e) = self.farc.set_params(cfg.farc.clone()) {
                    log::error!("FARC parameters not applied: {e}");
                }
                let mut pd = cfg.pd.clone();
                pd.gravity_compensation = cfg.gravity_mode == GravityMode::Ground;
                if let Err(e) = self.pd.set_params(pd) {
                    log::error!("PD parameters not applied: {e}");
                }
                self.cfg = cfg;
            }
            // The validator accepted the change, so this cannot happen; keep running.
            Err(e) => log::error!("parameters rejected after acceptance: {e}"),
        }
    }

    /// One control step at trajectory time `t` [s] over `dt` [s] from the latest state.
    fn step(&mut self, t: f64, dt: f64) {
        self.trajectory.sample(t, &mut self.reference);
        let result = match self.cfg.controller {
            ControllerKind::Farc => {
                self.farc
                    .step(&self.q, &self.qd, &self.reference, dt)
                    .map(|terms| {
                        self.tau.copy_from_slice(terms.tau.as_slice());
                        terms.saturated
                    })
            }
            ControllerKind::Pd => self
                .pd
                .step(&self.q, &self.qd, &self.reference)
                .map(|terms| {
                    self.tau.copy_from_slice(&terms.tau);
                    terms.saturated
                }),
        };
        match result {
            Ok(saturated) => {
                if saturated {
                    self.saturated_periods += 1;
                }
                if self.tau.iter().any(|v| !v.is_finite()) {
                    self.tau.fill(0.0);
                    self.step_failures += 1;
                }
            }
            Err(e) => {
                self.tau.fill(0.0);
                self.step_failures += 1;
                if let Some(s) = self.throttle.ready(Instant::now()) {
                    log::error!("control step failed, zero torque: {e} ({s} more suppressed)");
                }
            }
        }
    }

    /// No fresh state: zero torque, counted, and the reason for diagnostics.
    fn hold_zero(&mut self, had_state: bool) {
        self.tau.fill(0.0);
        self.stale_periods += 1;
        self.last_state = if had_state {
            "stale state"
        } else {
            "no state yet"
        };
    }

    fn load_state(&mut self) -> Option<(u64, Option<Instant>, i64)> {
        let n = self.n();
        let st = self.output.read();
        if st.seq == 0 {
            return None;
        }
        self.q.copy_from_slice(&st.q[..n]);
        self.qd.copy_from_slice(&st.qd[..n]);
        Some((st.seq, st.received, st.stamp_ns))
    }

    fn publish(&mut self, stamp_ns: i64, monitor: bool) {
        let cmd = Float64MultiArray::from_data(self.tau.clone());
        if self.io.command_pub.publish(cmd).is_err() {
            self.publish_failures += 1;
        }
        if monitor {
            let header = Header::new(Time::from_nanos(stamp_ns), "");
            let reference = JointState {
                header: header.clone(),
                name: self.cfg.joints.clone(),
                position: self.reference.q.clone(),
                velocity: self.reference.qd.clone(),
                effort: vec![],
            };
            let error = JointState {
                header,
                name: self.cfg.joints.clone(),
                position: self
                    .reference
                    .q
                    .iter()
                    .zip(&self.q)
                    .map(|(r, q)| r - q)
                    .collect(),
                velocity: self
                    .reference
                    .qd
                    .iter()
                    .zip(&self.qd)
                    .map(|(r, q)| r - q)
                    .collect(),
                effort: vec![],
            };
            if self.io.reference_pub.publish(reference).is_err()
                || self.io.error_pub.publish(error).is_err()
            {
                self.publish_failures += 1;
            }
        }
    }

    fn publish_zero_final(&mut self) {
        self.tau.fill(0.0);
        let _ = self
            .io
            .command_pub
            .publish(Float64MultiArray::from_data(self.tau.clone()));
        log::info!("stopped: published a final zero command");
    }

    fn diagnostics(
        &mut self,
        stamp_ns: i64,
        stats: &mut LoopStats,
        overruns: u64,
        state_age: Option<Duration>,
    ) {
        let now = Instant::now();
        if now < self.diag_due {
            return;
        }
        self.diag_due = now + Duration::from_secs_f64(self.cfg.diagnostics_period_s);
        let dropped = self.counters.dropped();
        let new_overruns = overruns - self.window_overruns_start;
        let new_drops = dropped - self.window_dropped_start;
        self.window_overruns_start = overruns;
        self.window_dropped_start = dropped;
        let (level, message) = if self.step_failures > 0 && self.last_state == "ok" {
            (
                DiagnosticStatus::ERROR,
                format!("{} control step failures", self.step_failures),
            )
        } else if self.last_state != "ok" {
            (
                DiagnosticStatus::WARN,
                format!("{}: publishing zero torque", self.last_state),
            )
        } else if new_overruns > 0 || new_drops > 0 {
            (
                DiagnosticStatus::WARN,
                format!("{new_overruns} overruns, {new_drops} dropped inputs in the last window"),
            )
        } else {
            (DiagnosticStatus::OK, "tracking".to_string())
        };
        let (pe_mean, pe_std) = stats.period_error_mean_std();
        let (ex_mean, ex_std) = stats.exec_mean_std();
        let us = |s: f64| format!("{:.1}", s * 1e6);
        let c = &self.counters;
        let st = self.farc.state();
        let mut status = DiagnosticStatus::new(
            level,
            format!("{}: control loop", self.hardware_id),
            message,
        );
        status.hardware_id = self.hardware_id.clone();
        status.values = vec![
            KeyValue::new(
                "controller",
                match self.cfg.controller {
                    ControllerKind::Farc => "farc",
                    ControllerKind::Pd => "pd",
                },
            ),
            KeyValue::new(
                "gravity_mode",
                match self.cfg.gravity_mode {
                    GravityMode::Ground => "ground",
                    GravityMode::Space => "space",
                },
            ),
            KeyValue::new("state", self.last_state),
            KeyValue::new(
                "state_age_ms",
                state_age.map_or("none".into(), |a| format!("{:.3}", a.as_secs_f64() * 1e3)),
            ),
            KeyValue::new("rate_hz", self.cfg.rate_hz.to_string()),
            KeyValue::new("periods", self.periods.to_string()),
            KeyValue::new("period_error_mean_us", us(pe_mean)),
            KeyValue::new("period_error_std_us", us(pe_std)),
            KeyValue::new("period_error_min_us", us(stats.period_err_min)),
            KeyValue::new("period_error_max_us", us(stats.period_err_max)),
            KeyValue::new("exec_time_mean_us", us(ex_mean)),
            KeyValue::new("exec_time_std_us", us(ex_std)),
            KeyValue::new("exec_time_max_us", us(stats.exec_max)),
            KeyValue::new("wake_latency_max_us", us(stats.wake_max)),
            KeyValue::new("overruns", overruns.to_string()),
            KeyValue::new("stale_periods", self.stale_periods.to_string()),
            KeyValue::new(
                "states_accepted",
                c.accepted.load(Ordering::Relaxed).to_string(),
            ),
            KeyValue::new("dropped_inputs", dropped.to_string()),
            KeyValue::new(
                "dropped_missing_joint",
                c.missing_joint.load(Ordering::Relaxed).to_string(),
            ),
            KeyValue::new(
                "dropped_bad_length",
                c.bad_length.load(Ordering::Relaxed).to_string(),
            ),
            KeyValue::new(
                "dropped_non_finite",
                c.non_finite.load(Ordering::Relaxed).to_string(),
            ),
            KeyValue::new(
                "dropped_no_velocity",
                c.no_velocity.load(Ordering::Relaxed).to_string(),
            ),
            KeyValue::new("step_failures", self.step_failures.to_string()),
            KeyValue::new("publish_failures", self.publish_failures.to_string()),
            KeyValue::new("saturated_periods", self.saturated_periods.to_string()),
            KeyValue::new("farc_delta", format!("{:.6}", st.delta)),
            KeyValue::new("farc_adaptive_max", format!("{:.6}", st.max_abs())),
        ];
        stats.reset();
        let msg = DiagnosticArray {
            header: Header::new(Time::from_nanos(stamp_ns), ""),
            status: vec![status],
        };
        if self.io.diagnostics_pub.publish(msg).is_err() {
            self.publish_failures += 1;
        }
    }

    /// Wall-clock loop: absolute deadlines at `rate_hz`.
    fn run_wall(
        &mut self,
        mut changes: UnboundedReceiver<Changes>,
        store: &ParameterStore,
        stop: &AtomicBool,
    ) -> Result<()> {
        let period = Duration::from_secs_f64(1.0 / f64::from(self.cfg.rate_hz));
        let mut timer = LoopTimer::new(
            period,
            Duration::from_micros(u64::from(self.cfg.spin_margin_us)),
        );
        while let Some(tick) = timer.wait(|| stop.load(Ordering::SeqCst)) {
            self.apply_changes(&mut changes, store);
            let timeout = Duration::from_secs_f64(self.cfg.state_timeout_s);
            let state = self.load_state();
            let age = state
                .and_then(|(_, r, _)| r)
                .map(|r| tick.woke.saturating_duration_since(r));
            let fresh = age.is_some_and(|a| a <= timeout);
            let dt = period.as_secs_f64() * (1 + tick.skipped) as f64;
            self.periods += 1;
            if fresh {
                let t0 = *self.t0_wall.get_or_insert(tick.deadline);
                let t = tick.deadline.saturating_duration_since(t0).as_secs_f64();
                self.step(t, dt);
                self.last_state = "ok";
            } else {
                self.hold_zero(state.is_some());
            }
            let monitor = fresh
                && self
                    .periods
                    .is_multiple_of(u64::from(self.cfg.monitor_every));
            let now_ns = wall_ns();
            self.publish(now_ns, monitor);
            let overruns = timer.overruns;
            self.diagnostics(now_ns, &mut timer.stats, overruns, age);
            timer.end_iteration(&tick);
        }
        self.publish_zero_final();
        Ok(())
    }

    /// State-triggered loop (`trigger = state`): a step as soon as a new joint state
    /// arrives, timed by the state stamps (the plant's clock), so no time is lost waiting
    /// for a tick; zero torque every period while no fresh state comes.
    fn run_state_triggered(
        &mut self,
        wake: Receiver<()>,
        mut changes: UnboundedReceiver<Changes>,
        store: &ParameterStore,
        stop: &AtomicBool,
    ) -> Result<()> {
        let period = Duration::from_secs_f64(1.0 / f64::from(self.cfg.rate_hz));
        let mut stats = LoopStats::new(period);
        let mut last_seq = 0u64;
        let mut last_stamp: Option<i64> = None;
        let mut last_wake: Option<Instant> = None;
        let mut last_output = Instant::now();
        while !stop.load(Ordering::SeqCst) {
            let _ = wake.recv_timeout(period.min(Duration::from_millis(10)));
            self.apply_changes(&mut changes, store);
            let woke = Instant::now();
            let timeout = Duration::from_secs_f64(self.cfg.state_timeout_s);
            let state = self.load_state();
            let age = state
                .and_then(|(_, r, _)| r)
                .map(|r| woke.saturating_duration_since(r));
            match state {
                Some((seq, _, stamp)) if seq != last_seq && age.is_some_and(|a| a <= timeout) => {
                    last_seq = seq;
                    let t0 = *self.t0_sim.get_or_insert(stamp);
                    let dt = match last_stamp {
                        Some(l) if stamp > l => (stamp - l) as f64 * 1e-9,
                        _ => period.as_secs_f64(),
                    };
                    self.step((stamp - t0) as f64 * 1e-9, dt);
                    last_stamp = Some(stamp);
                    self.last_state = "ok";
                    self.periods += 1;
                    if let Some(prev) = last_wake {
                        stats.add_period(woke - prev);
                    }
                    last_wake = Some(woke);
                    let monitor = self
                        .periods
                        .is_multiple_of(u64::from(self.cfg.monitor_every));
                    self.publish(wall_ns(), monitor);
                    stats.add_exec(woke.elapsed());
                    last_output = Instant::now();
                }
                _ if woke.duration_since(last_output) >= period
                    && age.is_none_or(|a| a > timeout) =>
                {
                    self.hold_zero(state.is_some());
                    self.publish(wall_ns(), false);
                    last_output = Instant::now();
                }
                _ => {}
            }
            self.diagnostics(wall_ns(), &mut stats, 0, age);
        }
        self.publish_zero_final();
        Ok(())
    }

    /// Sim-time loop: a step whenever a joint state arrives whose stamp reaches the next
    /// deadline (lockstep); zero torque at each deadline the clock passes without fresh
    /// state.
    fn run_sim(
        &mut self,
        wake: Receiver<()>,
        mut changes: UnboundedReceiver<Changes>,
        store: &ParameterStore,
        stop: &AtomicBool,
        clock_ns: &AtomicI64,
    ) -> Result<()> {
        let period_ns = (1e9 / f64::from(self.cfg.rate_hz)).round() as i64;
        let mut stats = LoopStats::new(Duration::from_nanos(period_ns as u64));
        let mut next_deadline: Option<i64> = None;
        let mut last_seq = 0u64;
        let mut last_step_ns: Option<i64> = None;
        while !stop.load(Ordering::SeqCst) {
            match wake.recv_timeout(Duration::from_millis(20)) {
                Ok(()) | Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    std::thread::sleep(Duration::from_millis(20))
                }
            }
            self.apply_changes(&mut changes, store);
            let started = Instant::now();
            let clock = clock_ns.load(Ordering::SeqCst);
            let state = self.load_state();
            let timeout_ns = (self.cfg.state_timeout_s * 1e9) as i64;
            if let Some((seq, _, stamp)) = state
                && seq != last_seq
                && next_deadline.is_none_or(|d| stamp >= d)
            {
                last_seq = seq;
                let t0 = *self.t0_sim.get_or_insert(stamp);
                let dt =
                    last_step_ns.map_or(period_ns, |l| (stamp - l).max(period_ns)) as f64 * 1e-9;
                self.step((stamp - t0) as f64 * 1e-9, dt);
                self.last_state = "ok";
                self.periods += 1;
                let monitor = self
                    .periods
                    .is_multiple_of(u64::from(self.cfg.monitor_every));
                self.publish(stamp, monitor);
                last_step_ns = Some(stamp);
                next_deadline = Some(stamp + period_ns);
                stats.add_exec(started.elapsed());
                self.diagnostics(stamp, &mut stats, 0, None);
                continue;
            }
            // The clock has passed a deadline without a fresh state: zero torque.
            if clock != i64::MIN {
                let deadline = *next_deadline.get_or_insert(clock);
                let newest = state.map(|(_, _, s)| s);
                let stale = newest.is_none_or(|s| clock - s > timeout_ns);
                if clock >= deadline && stale {
                    self.hold_zero(state.is_some());
                    self.periods += 1;
                    let t0 = *self.t0_sim.get_or_insert(deadline);
                    self.trajectory
                        .sample((deadline - t0) as f64 * 1e-9, &mut self.reference);
                    let monitor = self
                        .periods
                        .is_multiple_of(u64::from(self.cfg.monitor_every));
                    self.publish(deadline, monitor);
                    next_deadline =
                        Some(deadline + period_ns * (1 + (clock - deadline) / period_ns));
                    self.diagnostics(clock, &mut stats, 0, None);
                }
            }
        }
        self.publish_zero_final();
        Ok(())
    }
}
