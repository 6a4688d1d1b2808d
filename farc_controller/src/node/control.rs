//! The control loop thread and the subscription tasks that feed it.
//!
//! The loop is a thin trigger: a fixed-rate timer (`run_wall`), a new joint state
//! (`run_state_triggered`) or the simulated clock (`run_sim`) wakes it, and it hands the
//! time and the latest state to the library's control period
//! (`farc_controller::period::ControlCore`, which decides staleness, the trajectory time,
//! `dt`, the zero-torque fallback and the monitor cadence), then publishes what that returns.
//!
//! One iteration of the real-time loop allocates nothing on the heap on our side (test:
//! `alloc_test.rs`): the state comes through a triple buffer, the law and the reference are
//! allocation-free, the outgoing messages are the fixed-size forms of `msgs::fixed`, and the
//! once-a-period diagnostics are a plain snapshot handed to a diagnostics thread, which
//! formats and publishes them. What the DDS write itself allocates inside RustDDS is
//! measured there too (BENCHMARKS.md, "Allocations").

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Result;
use farc_controller::period::{
    ControlCore, Law, PeriodParams, Sample, Status, StatusKind, Trigger as CoreTrigger, Wake,
};
use farc_controller::prediction::PredictionMonitor;
use farc_controller::{AdaptiveNorms, FarcLaw, PdController, RefSample};
use futures::StreamExt;
use msgs::{Clock, DiagnosticArray, DiagnosticStatus, Header, JointState, KeyValue, Time};
use ros_conventions::joints::{JointStateMapper, MappedState, RejectionKind, Throttle};
use ros_conventions::params::{Changes, ParameterStore};
use ros_conventions::sched::{StallCause, StallTotals};
use ros_conventions::stream::{StreamMonitor, StreamTotals};
use ros_conventions::timing::{LoopHistograms, LoopStats, LoopTimer, Summary, Tick};
use ros_conventions::writes::WriteFailures;
use ros_node::topic::CountedPublisher;
use ros2_client::{Gid, Subscription};
use tokio::sync::mpsc::UnboundedReceiver;
use triple_buffer::{Input, Output, triple_buffer};

use crate::config::{Config, ControllerKind, GravityMode, Trigger};
use farc_controller::diagnostics::{ControlDiagnostics, InputState};

/// Most joints a node handles (fixed-size state buffers, no allocation per sample).
pub const MAX_JOINTS: usize = 16;

/// The command as published: `std_msgs/Float64MultiArray`, allocation-free.
pub type CommandMsg = msgs::fixed::Float64MultiArrayFixed<MAX_JOINTS>;
/// The reference and the tracking error as published: `sensor_msgs/JointState`,
/// allocation-free.
pub type MonitorMsg = msgs::fixed::JointStateFixed<MAX_JOINTS>;

/// The subscriptions; they move into their tasks.
pub struct Subs {
    pub state_sub: Subscription<JointState>,
    pub clock_sub: Option<Subscription<Clock>>,
}

/// The publishers: the first three move into the control thread, the diagnostics publisher
/// into the diagnostics thread.
pub struct Io {
    pub command_pub: CountedPublisher<CommandMsg>,
    pub reference_pub: CountedPublisher<MonitorMsg>,
    pub error_pub: CountedPublisher<MonitorMsg>,
    pub diagnostics_pub: CountedPublisher<DiagnosticArray>,
}

/// The control thread's publishers.
pub struct LoopIo {
    pub command_pub: CountedPublisher<CommandMsg>,
    pub reference_pub: CountedPublisher<MonitorMsg>,
    pub error_pub: CountedPublisher<MonitorMsg>,
}

impl LoopIo {
    /// The topics of [`LoopIo::failures`], in that order.
    fn topics(&self) -> [String; 3] {
        [
            self.command_pub.topic().to_string(),
            self.reference_pub.topic().to_string(),
            self.error_pub.topic().to_string(),
        ]
    }

    /// Failed writes of the command, reference and tracking-error publishers.
    fn failures(&self) -> [WriteFailures; 3] {
        [
            self.command_pub.failures(),
            self.reference_pub.failures(),
            self.error_pub.failures(),
        ]
    }
}

/// The latest accepted joint state, as the subscriber hands it to the loop.
#[derive(Clone, Debug)]
pub struct StateSample {
    /// 0 = none yet; increments with every accepted message.
    pub seq: u64,
    /// When the subscriber accepted it (meaningless while `seq` is 0).
    pub received: Instant,
    pub stamp_ns: i64,
    pub q: [f64; MAX_JOINTS],
    pub qd: [f64; MAX_JOINTS],
    pub qd_estimated: bool,
}

impl StateSample {
    pub fn empty() -> Self {
        StateSample {
            seq: 0,
            received: Instant::now(),
            stamp_ns: 0,
            q: [0.0; MAX_JOINTS],
            qd: [0.0; MAX_JOINTS],
            qd_estimated: false,
        }
    }
}

/// Input counters shared between the subscriber and the loop.
#[derive(Default, Debug)]
pub struct Counters {
    accepted: AtomicU64,
    missing_joint: AtomicU64,
    bad_length: AtomicU64,
    non_finite: AtomicU64,
    no_velocity: AtomicU64,
    receive_errors: AtomicU64,
    /// Continuity of the joint-state stream (lost samples, gaps in time), updated by the
    /// subscriber for every sample received, read once a period by diagnostics.
    state_stream: std::sync::Mutex<StreamTotals>,
    /// The gap threshold of `state_stream` \[ns\]: [`STATE_GAP_PERIODS`] control periods.
    state_gap_threshold_ns: AtomicI64,
}

/// A pause in the joint-state stream longer than this many control periods is a gap,
/// counted and reported with its time in `/diagnostics` (`state_gap_*`).
pub const STATE_GAP_PERIODS: u32 = 5;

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
    let mut gap_log = Throttle::new(Duration::from_secs(1));
    let mut seq = 0u64;
    let mut continuity =
        StreamMonitor::<Gid>::new(counters.state_gap_threshold_ns.load(Ordering::Relaxed));
    let started = Instant::now();
    let mut stream = std::pin::pin!(sub.async_stream());
    while let Some(item) = stream.next().await {
        let msg = match item {
            Ok((msg, info)) => {
                let (_, gap) = continuity.observe(
                    info.publisher_gid(),
                    info.sequence_number(),
                    info.source_timestamp().map(|t| t.to_nanos()),
                    started.elapsed().as_nanos() as i64,
                    wall_ns(),
                );
                if let Ok(mut t) = counters.state_stream.lock() {
                    *t = continuity.totals();
                }
                if let Some(g) = gap
                    && let Some(s) = gap_log.ready(Instant::now())
                {
                    log::info!(
                        "no joint state for {:.1} ms (written {} apart; {s} more gaps suppressed)",
                        g.length_ns as f64 * 1e-6,
                        g.source_step_ns
                            .map_or("?".into(), |n| format!("{:.1} ms", n as f64 * 1e-6)),
                    );
                }
                msg
            }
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
                buf.received = Instant::now();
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
                    RejectionKind::MissingJoint => &counters.missing_joint,
                    RejectionKind::BadLength => &counters.bad_length,
                    RejectionKind::NonFinite => &counters.non_finite,
                    RejectionKind::NoVelocity => &counters.no_velocity,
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

/// What the loop hands to the diagnostics thread once per `diagnostics_period`: plain
/// numbers (no allocation to build or send); the thread formats the message.
#[derive(Clone, Debug)]
pub struct DiagSnapshot {
    stamp_ns: i64,
    controller: ControllerKind,
    gravity_mode: GravityMode,
    /// What the last period did (as `InputState`, the `state` key).
    last_status: StatusKind,
    state_age: Option<Duration>,
    rate_hz: u32,
    periods: u64,
    window: LoopStats,
    run_period_err: Summary,
    run_exec: Summary,
    run_wake: Summary,
    run_outside_band: u64,
    /// Overruns decomposed (wall-clock timer only, where the kernel offers the counters).
    run_stalls: Option<StallTotals>,
    overruns: u64,
    new_overruns: u64,
    new_drops: u64,
    stale_periods: u64,
    held_periods: u64,
    /// Accepted states no period stepped (a newer one replaced each first).
    states_superseded: u64,
    /// Steps on a state that arrived more than one period late by its stamp (since start),
    /// and the latest such lateness in the window \[s\] (`period::StampAge`).
    late_states: u64,
    window_state_late_max_s: f64,
    step_failures: u64,
    /// Failed writes of the command, reference and tracking-error publishers.
    write_failures: [WriteFailures; 3],
    /// Snapshots the diagnostics thread had no room for (it lags by 4 windows).
    snapshots_dropped: u64,
    saturated_periods: u64,
    /// Periods and saturated periods in this diagnostics window.
    window_periods: u64,
    window_saturated: u64,
    farc_delta: f64,
    farc_adaptive_max: f64,
    /// Sizes of the FARC adaptive state (whichever law is active: it is the FARC law's).
    farc_norms: AdaptiveNorms,
    /// The prediction monitor: relative RMS error, RMS of the filtered measured
    /// acceleration [rad/s^2], window \[s\]. `None` where not defined (PD, no motion).
    prediction_rel_rms: Option<f64>,
    prediction_accel_rms: Option<f64>,
    prediction_window_s: f64,
}

/// The control thread's outgoing messages, built in place every period, and their
/// publishers.
struct Outbox {
    io: LoopIo,
    command: CommandMsg,
    reference_msg: MonitorMsg,
    error_msg: MonitorMsg,
}

impl Outbox {
    /// Fill the outgoing messages in place (no allocation): the command from `tau`, and
    /// with a monitor sample, the reference and the tracking error `reference - (q, qd)`.
    fn prepare(
        &mut self,
        stamp_ns: i64,
        tau: &[f64],
        monitor: Option<(&RefSample, &[f64], &[f64])>,
    ) {
        self.command.data.as_mut_slice().copy_from_slice(tau);
        let Some((reference, q, qd)) = monitor else {
            return;
        };
        let stamp = Time::from_nanos(stamp_ns);
        let (r, e) = (&mut self.reference_msg, &mut self.error_msg);
        r.stamp = stamp;
        e.stamp = stamp;
        r.position.as_mut_slice().copy_from_slice(&reference.q);
        r.velocity.as_mut_slice().copy_from_slice(&reference.qd);
        for (ei, (ri, qi)) in e
            .position
            .as_mut_slice()
            .iter_mut()
            .zip(reference.q.iter().zip(q))
        {
            *ei = ri - qi;
        }
        for (ei, (ri, qi)) in e
            .velocity
            .as_mut_slice()
            .iter_mut()
            .zip(reference.qd.iter().zip(qd))
        {
            *ei = ri - qi;
        }
    }

    /// Hand the prepared messages to DDS (RustDDS serializes and sends them).
    /// Failures are counted by each publisher, by reason.
    fn send(&mut self, monitor: bool) {
        self.io.command_pub.publish(self.command);
        if monitor {
            self.io.reference_pub.publish(self.reference_msg.clone());
            self.io.error_pub.publish(self.error_msg.clone());
        }
    }
}

/// What one wake of the loop did.
struct Iteration {
    /// A period was due: its messages are prepared.
    due: Option<Due>,
    /// Age of the latest state on the wall clock (`None` on sim time or without state).
    state_age: Option<Duration>,
}

/// A period whose messages are prepared.
struct Due {
    /// The law ran on a fresh state (it may have failed); else zero torque for want of one.
    stepped: bool,
    /// The monitor topics are due.
    monitor: bool,
    /// The stamp of the prepared messages \[ns\].
    stamp_ns: i64,
}

/// Everything the loop owns.
pub struct ControlLoop {
    cfg: Config,
    out: Outbox,
    diag_tx: SyncSender<DiagSnapshot>,
    farc: FarcLaw,
    pd: PdController,
    /// How well the FARC model predicts the measured acceleration (`/diagnostics`).
    prediction: PredictionMonitor,
    /// The control period: staleness, trajectory time, `dt`, zero torque, monitor cadence.
    core: ControlCore<i64>,
    /// Origin of the loop's wall clock: `Instant`s enter the core as ns since it.
    epoch: Instant,
    output: Output<StateSample>,
    counters: Arc<Counters>,
    snapshots_dropped: u64,
    last_status: StatusKind,
    diag_due: Instant,
    window_overruns_start: u64,
    window_dropped_start: u64,
    window_periods_start: u64,
    window_saturated_start: u64,
    /// Steps on states more than one period late (since start), and the largest lateness
    /// in the current diagnostics window \[s\].
    late_states: u64,
    window_state_late_max_s: f64,
    throttle: Throttle,
}

/// The control period's parameters from the node's.
fn period_params(cfg: &Config) -> PeriodParams {
    PeriodParams {
        trigger: if cfg.use_sim_time {
            CoreTrigger::SimClock
        } else {
            match cfg.trigger {
                Trigger::Timer => CoreTrigger::Timer,
                Trigger::State => CoreTrigger::State,
            }
        },
        rate_hz: f64::from(cfg.rate_hz),
        state_timeout_s: cfg.state_timeout_s,
        monitor_every: cfg.monitor_every,
    }
}

/// `t - epoch` \[ns\], negative before it.
fn ns_since(epoch: Instant, t: Instant) -> i64 {
    match t.checked_duration_since(epoch) {
        Some(d) => d.as_nanos() as i64,
        None => -(epoch.duration_since(t).as_nanos() as i64),
    }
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
    counters.state_gap_threshold_ns.store(
        (f64::from(STATE_GAP_PERIODS) * 1e9 / f64::from(cfg.rate_hz)).round() as i64,
        Ordering::Relaxed,
    );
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
    let Io {
        command_pub,
        reference_pub,
        error_pub,
        diagnostics_pub,
    } = io;
    let (diag_tx, diag_rx) = sync_channel::<DiagSnapshot>(4);
    let diag_counters = Arc::clone(&counters);
    let loop_io = LoopIo {
        command_pub,
        reference_pub,
        error_pub,
    };
    let loop_topics = loop_io.topics();
    let diag_handle = std::thread::Builder::new()
        .name("farc_diagnostics".into())
        .spawn(move || {
            diagnostics_thread(
                diag_rx,
                diagnostics_pub,
                diag_counters,
                hardware_id,
                loop_topics,
            )
        })?;
    let mut lp = ControlLoop::new(cfg, loop_io, output, counters, diag_tx)?;
    let handle = std::thread::Builder::new()
        .name("farc_control".into())
        .spawn(move || {
            ros_node::realtime::configure_control_thread();
            if lp.cfg.use_sim_time {
                lp.run_sim(wake_rx, changes, &store, &stop, &clock_ns)
            } else {
                match lp.cfg.trigger {
                    Trigger::Timer => lp.run_wall(changes, &store, &stop),
                    Trigger::State => lp.run_state_triggered(wake_rx, changes, &store, &stop),
                }
            }
        })?;
    let result = handle
        .join()
        .map_err(|_| anyhow::anyhow!("control thread panicked"))?;
    // The loop's sender is gone with the loop: the diagnostics thread ends.
    let _ = diag_handle.join();
    result
}

/// Formats and publishes the loop's diagnostics snapshots until the loop ends.
/// `loop_topics`: the topics of the snapshot's `write_failures`, in order.
fn diagnostics_thread(
    rx: Receiver<DiagSnapshot>,
    mut publisher: CountedPublisher<DiagnosticArray>,
    counters: Arc<Counters>,
    hardware_id: String,
    loop_topics: [String; 3],
) {
    while let Ok(snap) = rx.recv() {
        let own = publisher.failures();
        let total: u64 = snap
            .write_failures
            .iter()
            .map(WriteFailures::total)
            .sum::<u64>()
            + own.total();
        let mut msg = diagnostics_message(&snap, &counters, &hardware_id, total);
        let writes = loop_topics
            .iter()
            .map(String::as_str)
            .zip(snap.write_failures.iter())
            .chain(std::iter::once((publisher.topic(), &own)));
        let values = &mut msg.status[0].values;
        values.extend(
            ros_conventions::writes::key_values(writes)
                .into_iter()
                .map(|(k, v)| KeyValue::new(k, v)),
        );
        // The process's memory, measured here and not in the loop (mallinfo2 takes locks).
        values.extend(ros_conventions::memory::MemoryUse::now().keys());
        publisher.publish(msg);
    }
}

/// The controller's own diagnostics of one snapshot ([`ControlDiagnostics`] says what each
/// key is). `publish_failures`: failed writes since start over all the controller's topics.
pub fn control_diagnostics(
    snap: &DiagSnapshot,
    c: &Counters,
    publish_failures: u64,
) -> ControlDiagnostics {
    let stats = &snap.window;
    let (pe_mean, pe_std) = stats.period_error_mean_std();
    let (ex_mean, ex_std) = stats.exec_mean_std();
    let us = |s: f64| s * 1e6;
    let ns_us = |ns: f64| ns * 1e-3;
    let ins_us = |ns: i64| ns as f64 * 1e-3;
    let stalls = snap.run_stalls.as_ref();
    let stall = |cause: StallCause| stalls.map(|s| s.stalls(cause));
    let stall_ms = |cause: StallCause| stalls.map(|s| s.time(cause).as_secs_f64() * 1e3);
    let count = |a: &AtomicU64| a.load(Ordering::Relaxed);
    let m = &snap.farc_norms;
    let (pe, ex, wk) = (&snap.run_period_err, &snap.run_exec, &snap.run_wake);
    ControlDiagnostics {
        controller: snap.controller,
        gravity_mode: snap.gravity_mode,
        state: snap.last_status.into(),
        state_age_ms: snap.state_age.map(|a| a.as_secs_f64() * 1e3),
        rate_hz: snap.rate_hz,
        periods: snap.periods,
        period_error_mean_us: us(pe_mean),
        period_error_std_us: us(pe_std),
        period_error_min_us: us(stats.period_err_min),
        period_error_max_us: us(stats.period_err_max),
        exec_time_mean_us: us(ex_mean),
        exec_time_std_us: us(ex_std),
        exec_time_max_us: us(stats.exec_max),
        wake_latency_max_us: us(stats.wake_max),
        overruns: snap.overruns,
        run_period_samples: pe.count,
        run_period_error_mean_us: ns_us(pe.mean_ns),
        run_period_error_std_us: ns_us(pe.std_ns),
        run_period_error_min_us: ins_us(pe.min_ns),
        run_period_error_p50_us: ins_us(pe.p50_ns),
        run_period_error_p99_us: ins_us(pe.p99_ns),
        run_period_error_p999_us: ins_us(pe.p999_ns),
        run_period_error_max_us: ins_us(pe.max_ns),
        run_periods_outside_band: snap.run_outside_band,
        run_exec_time_samples: ex.count,
        run_exec_time_mean_us: ns_us(ex.mean_ns),
        run_exec_time_std_us: ns_us(ex.std_ns),
        run_exec_time_p50_us: ins_us(ex.p50_ns),
        run_exec_time_p99_us: ins_us(ex.p99_ns),
        run_exec_time_p999_us: ins_us(ex.p999_ns),
        run_exec_time_max_us: ins_us(ex.max_ns),
        run_wake_latency_p50_us: ins_us(wk.p50_ns),
        run_wake_latency_p99_us: ins_us(wk.p99_ns),
        run_wake_latency_p999_us: ins_us(wk.p999_ns),
        run_wake_latency_max_us: ins_us(wk.max_ns),
        stale_periods: snap.stale_periods,
        held_periods: snap.held_periods,
        states_superseded: snap.states_superseded,
        late_states: snap.late_states,
        state_late_max_ms: snap.window_state_late_max_s * 1e3,
        run_stalls: stalls.map(|s| s.count),
        run_stall_max_late_us: stalls.map(|s| s.max_late_ns as f64 * 1e-3),
        run_stalls_on_cpu: stall(StallCause::OnCpu),
        run_stall_on_cpu_ms: stall_ms(StallCause::OnCpu),
        run_stalls_runqueue: stall(StallCause::Runqueue),
        run_stall_runqueue_ms: stall_ms(StallCause::Runqueue),
        run_stalls_blocked: stall(StallCause::Blocked),
        run_stall_blocked_ms: stall_ms(StallCause::Blocked),
        run_stalls_unscheduled: stall(StallCause::Unscheduled),
        run_stall_unscheduled_ms: stall_ms(StallCause::Unscheduled),
        states_accepted: count(&c.accepted),
        dropped_inputs: c.dropped(),
        dropped_missing_joint: count(&c.missing_joint),
        dropped_bad_length: count(&c.bad_length),
        dropped_non_finite: count(&c.non_finite),
        dropped_no_velocity: count(&c.no_velocity),
        step_failures: snap.step_failures,
        diagnostics_snapshots_dropped: snap.snapshots_dropped,
        saturated_periods: snap.saturated_periods,
        farc_delta: snap.farc_delta,
        farc_adaptive_max: snap.farc_adaptive_max,
        saturated_fraction: if snap.window_periods == 0 {
            0.0
        } else {
            snap.window_saturated as f64 / snap.window_periods as f64
        },
        farc_theta_u_max: m.theta_u_max,
        farc_theta_w_max: m.theta_w_max,
        farc_theta_u_norm: m.theta_u_norm,
        farc_theta_w_norm: m.theta_w_norm,
        farc_eps_hat_max: m.eps_hat_max,
        prediction_error_rel_rms: snap.prediction_rel_rms,
        prediction_accel_rms_rad_s2: snap.prediction_accel_rms,
        prediction_window_s: snap.prediction_window_s,
        publish_failures,
    }
}

/// The `/diagnostics` message of one snapshot: level and message from the loop's state, the
/// controller's keys ([`control_diagnostics`]), then the input stream's totals (prefix
/// `state_`). The diagnostics thread appends the write failures by topic and the memory.
pub fn diagnostics_message(
    snap: &DiagSnapshot,
    c: &Counters,
    hardware_id: &str,
    publish_failures: u64,
) -> DiagnosticArray {
    let state_ok = snap.last_status.had_fresh_state();
    let (level, message) = if snap.step_failures > 0 && state_ok {
        (
            DiagnosticStatus::ERROR,
            format!("{} control step failures", snap.step_failures),
        )
    } else if !state_ok {
        (
            DiagnosticStatus::WARN,
            format!(
                "{}: publishing zero torque",
                InputState::from(snap.last_status).as_str()
            ),
        )
    } else if snap.new_overruns > 0 || snap.new_drops > 0 {
        (
            DiagnosticStatus::WARN,
            format!(
                "{} overruns, {} dropped inputs in the last window",
                snap.new_overruns, snap.new_drops
            ),
        )
    } else {
        (DiagnosticStatus::OK, "tracking".to_string())
    };
    let mut status = DiagnosticStatus::new(level, format!("{hardware_id}: control loop"), message);
    status.hardware_id = hardware_id.to_string();
    status.values = control_diagnostics(snap, c, publish_failures)
        .to_key_values()
        .into_iter()
        .map(|(k, v)| KeyValue::new(k, v))
        .collect();
    let stream = c.state_stream.lock().map(|t| *t).unwrap_or_default();
    status.values.extend(
        ros_conventions::stream::totals_key_values(
            "state",
            &stream,
            c.state_gap_threshold_ns.load(Ordering::Relaxed),
        )
        .into_iter()
        .map(|(k, v)| KeyValue::new(k, v)),
    );
    DiagnosticArray {
        header: Header::new(Time::from_nanos(snap.stamp_ns), ""),
        status: vec![status],
    }
}

impl ControlLoop {
    /// The loop's state, all buffers allocated here.
    pub fn new(
        cfg: Config,
        io: LoopIo,
        output: Output<StateSample>,
        counters: Arc<Counters>,
        diag_tx: SyncSender<DiagSnapshot>,
    ) -> Result<Self> {
        let n = cfg.joints.len();
        anyhow::ensure!(n <= MAX_JOINTS, "at most {MAX_JOINTS} joints");
        let names = msgs::fixed::SharedNames(cfg.joints.clone().into());
        let window = (cfg.prediction_window_s * f64::from(cfg.rate_hz))
            .round()
            .max(1.0) as usize;
        Ok(ControlLoop {
            farc: FarcLaw::new(cfg.farc.clone())?,
            pd: PdController::new(cfg.pd.clone())?,
            prediction: PredictionMonitor::new(n, cfg.prediction_bandwidth_rad_s, window),
            core: ControlCore::new(period_params(&cfg), cfg.trajectory.clone(), n)?,
            epoch: Instant::now(),
            output,
            counters,
            out: Outbox {
                io,
                command: CommandMsg::zeros(n),
                reference_msg: MonitorMsg::new(names.clone()),
                error_msg: MonitorMsg::new(names),
            },
            diag_tx,
            snapshots_dropped: 0,
            last_status: StatusKind::NoStateYet,
            diag_due: Instant::now(),
            window_overruns_start: 0,
            window_dropped_start: 0,
            window_periods_start: 0,
            window_saturated_start: 0,
            late_states: 0,
            window_state_late_max_s: 0.0,
            throttle: Throttle::new(Duration::from_secs(1)),
            cfg,
        })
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
                    // A change of the law's structure (farc <-> farc-learning, or the
                    // learning variant's partition after a trajectory change): the law
                    // restarts from its initial adaptive state, and says so.
                    match FarcLaw::new(cfg.farc.clone()) {
                        Ok(law) => {
                            log::warn!(
                                "FARC law rebuilt ({e}): its adaptive state restarts from the initial one"
                            );
                            self.farc = law;
                        }
                        Err(e2) => log::error!("FARC parameters not applied: {e}; {e2}"),
                    }
                }
                let mut pd = cfg.pd.clone();
                pd.gravity_compensation = cfg.gravity_mode == GravityMode::Ground;
                if let Err(e) = self.pd.set_params(pd) {
                    log::error!("PD parameters not applied: {e}");
                }
                if let Err(e) = self.core.set_params(period_params(&cfg)) {
                    log::error!("control period parameters not applied: {e}");
                }
                self.cfg = cfg;
            }
            // The validator accepted the change, so this cannot happen; keep running.
            Err(e) => log::error!("parameters rejected after acceptance: {e}"),
        }
    }

    /// One wake of the loop: the latest state and `wake` go to the control period; when
    /// a period is due its messages are prepared (stamped with the period's time on sim
    /// time, else with the wall clock) and the prediction monitor is fed. Allocates
    /// nothing.
    fn period(&mut self, wake: Wake<i64>) -> Iteration {
        let n = self.cfg.joints.len();
        let st = self.output.read();
        let state = (st.seq != 0).then(|| Sample {
            seq: st.seq,
            stamp: st.stamp_ns,
            received: ns_since(self.epoch, st.received),
            q: &st.q[..n],
            qd: &st.qd[..n],
        });
        let woke_ns = match wake {
            Wake::Timer { woke, .. } => Some(woke),
            Wake::State { now } => Some(now),
            Wake::SimClock { .. } => None,
        };
        let state_age = woke_ns
            .zip(state)
            .map(|(now, s)| Duration::from_nanos((now - s.received).max(0) as u64));
        let farc_active = self.cfg.controller != ControllerKind::Pd;
        let law: &mut dyn Law = if farc_active {
            &mut self.farc
        } else {
            &mut self.pd
        };
        let Some(p) = self.core.period(law, wake, state) else {
            return Iteration {
                due: None,
                state_age,
            };
        };
        if p.stepped {
            self.window_state_late_max_s = self.window_state_late_max_s.max(p.state_age_s);
            if p.state_age_s > 1.0 / f64::from(self.cfg.rate_hz) {
                self.late_states += 1;
            }
        }
        if p.status.is_law_torque() && farc_active {
            // The model's prediction with the torque actually sent (a held tick has no new
            // state: the next step's dt covers it).
            if p.stepped {
                let t = self.farc.terms();
                self.prediction
                    .update(p.qd, t.u_hat.as_slice(), &t.w_hat, p.tau, p.dt);
            }
        } else {
            // The arm gets zero torque or the PD's: the prediction restarts with the law.
            self.prediction.reset();
        }
        if let Status::StepFailed(e) = &p.status
            && let Some(s) = self.throttle.ready(Instant::now())
        {
            log::error!("control step failed, zero torque: {e} ({s} more suppressed)");
        }
        self.last_status = p.status.kind();
        let stamp_ns = if self.cfg.use_sim_time {
            p.at
        } else {
            wall_ns()
        };
        let monitor = p.monitor.map(|r| (r, p.q, p.qd));
        self.out.prepare(stamp_ns, p.tau, monitor);
        Iteration {
            due: Some(Due {
                stepped: self.last_status.had_fresh_state(),
                monitor: monitor.is_some(),
                stamp_ns,
            }),
            state_age,
        }
    }

    fn publish_zero_final(&mut self) {
        let tau = self.core.stop();
        self.out.prepare(0, tau, None);
        self.out.send(false);
        log::info!("stopped: published a final zero command");
    }

    /// Once per `diagnostics_period`: a snapshot of the loop's numbers for the diagnostics
    /// thread (allocation-free; one pass over each cumulative histogram). Starts a new
    /// statistics window.
    fn diagnostics(
        &mut self,
        stamp_ns: i64,
        stats: &mut LoopStats,
        hist: &LoopHistograms,
        overruns: u64,
        stalls: Option<&StallTotals>,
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
        let counts = *self.core.counts();
        let (periods, saturated_periods) = (counts.periods(), counts.of(StatusKind::Saturated));
        let window_periods = periods - self.window_periods_start;
        let window_saturated = saturated_periods - self.window_saturated_start;
        self.window_periods_start = periods;
        self.window_saturated_start = saturated_periods;
        let farc_active = self.cfg.controller != ControllerKind::Pd;
        let st = self.farc.state();
        let snap = DiagSnapshot {
            stamp_ns,
            controller: self.cfg.controller,
            gravity_mode: self.cfg.gravity_mode,
            last_status: self.last_status,
            state_age,
            rate_hz: self.cfg.rate_hz,
            periods,
            window: stats.clone(),
            run_period_err: hist.period_err.summary(),
            run_exec: hist.exec.summary(),
            run_wake: hist.wake.summary(),
            run_outside_band: hist.periods_outside_band(),
            run_stalls: stalls.copied(),
            overruns,
            new_overruns,
            new_drops,
            stale_periods: counts.without_state(),
            held_periods: counts.held(),
            states_superseded: counts.superseded(),
            late_states: self.late_states,
            window_state_late_max_s: std::mem::take(&mut self.window_state_late_max_s),
            step_failures: counts.of(StatusKind::StepFailed),
            write_failures: self.out.io.failures(),
            snapshots_dropped: self.snapshots_dropped,
            saturated_periods,
            window_periods,
            window_saturated,
            farc_delta: st.delta,
            farc_adaptive_max: st.max_abs(),
            farc_norms: st.norms(),
            prediction_rel_rms: self.prediction.relative_rms().filter(|_| farc_active),
            prediction_accel_rms: self.prediction.measured_rms().filter(|_| farc_active),
            prediction_window_s: self.prediction.window() as f64 / f64::from(self.cfg.rate_hz),
        };
        stats.reset();
        match self.diag_tx.try_send(snap) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => self.snapshots_dropped += 1,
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
        if let Err(e) = timer.attribute_stalls() {
            log::info!("overruns will not be attributed (no per-thread scheduler counters: {e})");
        }
        while let Some(tick) = timer.wait(|| stop.load(Ordering::SeqCst)) {
            let monitor = self.wall_compute(&tick, &mut timer, &mut changes, store);
            self.wall_send(monitor);
            timer.end_iteration(&tick);
        }
        self.publish_zero_final();
        Ok(())
    }

    /// One wall-clock iteration up to the DDS writes: parameter changes, then the tick and
    /// the latest state through the control period (the law, or zero torque when the state
    /// is stale), the outgoing messages, and the diagnostics snapshot when due. Returns
    /// whether the monitor topics are due. Allocates nothing unless a parameter changed.
    pub fn wall_compute(
        &mut self,
        tick: &Tick,
        timer: &mut LoopTimer,
        changes: &mut UnboundedReceiver<Changes>,
        store: &ParameterStore,
    ) -> bool {
        self.apply_changes(changes, store);
        let wake = Wake::Timer {
            deadline: ns_since(self.epoch, tick.deadline),
            woke: ns_since(self.epoch, tick.woke),
            skipped: tick.skipped,
        };
        let it = self.period(wake);
        let (monitor, stamp_ns) = it
            .due
            .map_or((false, wall_ns()), |d| (d.monitor, d.stamp_ns));
        let overruns = timer.overruns;
        let stalls = timer.attributes_stalls().then_some(timer.stalls);
        self.diagnostics(
            stamp_ns,
            &mut timer.stats,
            &timer.hist,
            overruns,
            stalls.as_ref(),
            it.state_age,
        );
        monitor
    }

    /// Send what [`ControlLoop::wall_compute`] prepared (the DDS part of an iteration).
    pub fn wall_send(&mut self, monitor: bool) {
        self.out.send(monitor);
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
        let mut hist = LoopHistograms::new(period);
        let mut last_wake: Option<Instant> = None;
        while !stop.load(Ordering::SeqCst) {
            let _ = wake.recv_timeout(period.min(Duration::from_millis(10)));
            self.apply_changes(&mut changes, store);
            let woke = Instant::now();
            let it = self.period(Wake::State {
                now: ns_since(self.epoch, woke),
            });
            if let Some(done) = it.due {
                if done.stepped {
                    if let Some(prev) = last_wake {
                        stats.add_period(woke - prev);
                        hist.add_period(woke - prev);
                    }
                    last_wake = Some(woke);
                }
                self.out.send(done.monitor);
                if done.stepped {
                    let exec = woke.elapsed();
                    stats.add_exec(exec);
                    hist.exec.add(exec.as_nanos() as i64);
                }
            }
            self.diagnostics(wall_ns(), &mut stats, &hist, 0, None, it.state_age);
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
        let period = Duration::from_nanos((1e9 / f64::from(self.cfg.rate_hz)).round() as u64);
        let mut stats = LoopStats::new(period);
        let mut hist = LoopHistograms::new(period);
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
            let it = self.period(Wake::SimClock {
                clock: (clock != i64::MIN).then_some(clock),
            });
            let Some(done) = it.due else { continue };
            self.out.send(done.monitor);
            if done.stepped {
                let exec = started.elapsed();
                stats.add_exec(exec);
                hist.exec.add(exec.as_nanos() as i64);
                self.diagnostics(done.stamp_ns, &mut stats, &hist, 0, None, None);
            } else {
                self.diagnostics(clock, &mut stats, &hist, 0, None, None);
            }
        }
        self.publish_zero_final();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    impl DiagSnapshot {
        /// A snapshot of a loop that has done nothing yet.
        fn for_test() -> Self {
            DiagSnapshot {
                stamp_ns: 0,
                controller: ControllerKind::FarcLearning,
                gravity_mode: GravityMode::Ground,
                last_status: StatusKind::NoStateYet,
                state_age: None,
                rate_hz: 1000,
                periods: 0,
                window: LoopStats::new(Duration::from_millis(1)),
                run_period_err: Summary::default(),
                run_exec: Summary::default(),
                run_wake: Summary::default(),
                run_outside_band: 0,
                run_stalls: None,
                overruns: 0,
                new_overruns: 0,
                new_drops: 0,
                stale_periods: 0,
                held_periods: 0,
                states_superseded: 0,
                late_states: 0,
                window_state_late_max_s: 0.0,
                step_failures: 0,
                write_failures: [WriteFailures::default(); 3],
                snapshots_dropped: 0,
                saturated_periods: 0,
                window_periods: 0,
                window_saturated: 0,
                farc_delta: 0.0,
                farc_adaptive_max: 0.0,
                farc_norms: AdaptiveNorms::default(),
                prediction_rel_rms: None,
                prediction_accel_rms: None,
                prediction_window_s: 2.0,
            }
        }
    }

    #[test]
    fn a_snapshot_publishes_every_documented_key_and_reads_back_strictly() {
        let snap = DiagSnapshot::for_test();
        let msg = diagnostics_message(&snap, &Counters::default(), "/c", 3);
        let values = &msg.status[0].values;
        let pairs = values.iter().map(|kv| (kv.key.as_str(), kv.value.as_str()));
        let d = ControlDiagnostics::from_key_values(pairs).expect("every key, well formed");
        assert_eq!(d.publish_failures, 3);
        assert_eq!(d.state, InputState::NoStateYet);
        assert_eq!(d.state_age_ms, None);
        assert_eq!(msg.status[0].level, DiagnosticStatus::WARN);
        // The input stream's totals follow the controller's keys.
        assert!(values.iter().any(|kv| kv.key.starts_with("state_")));
    }

    #[test]
    fn stall_keys_report_each_cause_or_na() {
        let keys = |stalls: Option<StallTotals>| -> Vec<(&'static str, String)> {
            let mut snap = DiagSnapshot::for_test();
            snap.run_stalls = stalls;
            control_diagnostics(&snap, &Counters::default(), 0)
                .to_key_values()
                .into_iter()
                .filter(|(k, _)| k.starts_with("run_stall"))
                .collect()
        };
        let na = keys(None);
        assert_eq!(na.len(), 10);
        assert!(na.iter().all(|(_, v)| v == "n/a"), "{na:?}");
        let totals = StallTotals {
            count: 5,
            by_cause: [1, 0, 3, 1],
            ns_by_part: [2_500_000, 0, 40_000_000, 1_234_567],
            max_late_ns: 12_345_678,
        };
        let got = keys(Some(totals));
        let get = |k: &str| got.iter().find(|(key, _)| *key == k).unwrap().1.as_str();
        assert_eq!(get("run_stalls"), "5");
        assert_eq!(get("run_stall_max_late_us"), "12345.7");
        assert_eq!(get("run_stalls_on_cpu"), "1");
        assert_eq!(get("run_stalls_runqueue"), "0");
        assert_eq!(get("run_stalls_blocked"), "3");
        assert_eq!(get("run_stalls_unscheduled"), "1");
        assert_eq!(get("run_stall_on_cpu_ms"), "2.500");
        assert_eq!(get("run_stall_blocked_ms"), "40.000");
        assert_eq!(get("run_stall_unscheduled_ms"), "1.235");
    }
}
