//! The simulation thread: integrates the arm, applies each command as soon as it arrives,
//! publishes the state at a fixed rate (or in lockstep).
//!
//! The held torque, the command timeout, the sub-steps and the divergence stop are the
//! library's `plant_sim::stepper::Stepper` (shared with the offline runner); the loops here
//! map the wall clock (or the lockstep period) to plant time, and publish.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::time::{Duration, Instant};

use anyhow::Result;
use futures::StreamExt;
use msgs::{
    Clock, DiagnosticArray, DiagnosticStatus, Float64MultiArray, Header, JointState, KeyValue,
    Odometry, Point, PointStamped, Quaternion, Time,
};
use plant_sim::stepper::{Divergence, OnDivergence, Stepper, StepperParams};
use plant_sim::{Mode, Plant};
use ros_conventions::joints::{RejectionKind, Throttle, check_command};
use ros_conventions::params::{Changes, ParameterStore};
use ros_conventions::stream::{StreamMonitor, StreamTotals};
use ros_node::topic::CountedPublisher;
use ros2_client::{Gid, Subscription};
use tokio::sync::mpsc::UnboundedReceiver;

use crate::config::{ArmFile, Config};

/// Most joints (fixed-size command buffers).
pub const MAX_JOINTS: usize = 16;

/// A validated command, as the subscriber hands it over.
#[derive(Clone, Copy, Debug)]
pub struct Command {
    pub tau: [f64; MAX_JOINTS],
}

/// The publishers, owned by the simulation thread.
pub struct Io {
    pub state_pub: CountedPublisher<JointState>,
    pub clock_pub: Option<CountedPublisher<Clock>>,
    pub odometry_pub: CountedPublisher<Odometry>,
    pub end_effector_pub: CountedPublisher<PointStamped>,
    pub diagnostics_pub: CountedPublisher<DiagnosticArray>,
}

impl Io {
    /// `write_failures/<topic>` keys of every publisher, `write_failure_reasons`, and their
    /// total as `publish_failures`.
    fn failure_keys(&self) -> Vec<KeyValue> {
        let mut pubs = vec![(self.state_pub.topic(), self.state_pub.failures())];
        if let Some(c) = &self.clock_pub {
            pubs.push((c.topic(), c.failures()));
        }
        pubs.push((self.odometry_pub.topic(), self.odometry_pub.failures()));
        pubs.push((
            self.end_effector_pub.topic(),
            self.end_effector_pub.failures(),
        ));
        pubs.push((
            self.diagnostics_pub.topic(),
            self.diagnostics_pub.failures(),
        ));
        let total: u64 = pubs.iter().map(|(_, f)| f.total()).sum();
        let mut keys = vec![KeyValue::new("publish_failures", total.to_string())];
        keys.extend(
            ros_conventions::writes::key_values(pubs.iter().map(|(t, f)| (*t, f)))
                .into_iter()
                .map(|(k, v)| KeyValue::new(k, v)),
        );
        keys
    }
}

/// Command counters.
#[derive(Default, Debug)]
pub struct Counters {
    pub accepted: AtomicU64,
    pub bad_length: AtomicU64,
    pub non_finite: AtomicU64,
    pub receive_errors: AtomicU64,
    pub overflow: AtomicU64,
    /// Continuity of the command stream (lost samples, gaps in time).
    pub command_stream: std::sync::Mutex<StreamTotals>,
}

/// A pause in the command stream longer than this many periods (of the plant's
/// `rate_hz`) is a gap, counted and reported with its time (`command_gap_*`).
pub const COMMAND_GAP_PERIODS: u32 = 5;

/// [`COMMAND_GAP_PERIODS`] periods at `rate_hz` \[ns\].
pub fn command_gap_threshold_ns(rate_hz: u32) -> i64 {
    (f64::from(COMMAND_GAP_PERIODS) * 1e9 / f64::from(rate_hz)).round() as i64
}

/// Receives commands, checks them (forward_command_controller's rules: wrong length or a
/// non-finite value is dropped with a throttled warning) and hands them to the simulation.
/// `gap_threshold_ns`: see [`COMMAND_GAP_PERIODS`].
pub async fn command_task(
    sub: Subscription<Float64MultiArray>,
    n: usize,
    tx: SyncSender<Command>,
    counters: Arc<Counters>,
    gap_threshold_ns: i64,
) {
    let mut throttle = Throttle::new(Duration::from_secs(1));
    let mut continuity = StreamMonitor::<Gid>::new(gap_threshold_ns);
    let started = Instant::now();
    let mut stream = std::pin::pin!(sub.async_stream());
    while let Some(item) = stream.next().await {
        let msg = match item {
            Ok((m, info)) => {
                let wall = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_nanos() as i64);
                continuity.observe(
                    info.publisher_gid(),
                    info.sequence_number(),
                    info.source_timestamp().map(|t| t.to_nanos()),
                    started.elapsed().as_nanos() as i64,
                    wall,
                );
                if let Ok(mut t) = counters.command_stream.lock() {
                    *t = continuity.totals();
                }
                m
            }
            Err(e) => {
                counters.receive_errors.fetch_add(1, Ordering::Relaxed);
                if let Some(s) = throttle.ready(Instant::now()) {
                    log::warn!("command receive error: {e:?} ({s} more suppressed)");
                }
                continue;
            }
        };
        match check_command(&msg, n) {
            Ok(data) => {
                let mut cmd = Command {
                    tau: [0.0; MAX_JOINTS],
                };
                cmd.tau[..n].copy_from_slice(data);
                counters.accepted.fetch_add(1, Ordering::Relaxed);
                if tx.try_send(cmd).is_err() {
                    counters.overflow.fetch_add(1, Ordering::Relaxed);
                }
            }
            Err(rej) => {
                // A command is rejected for its length or a non-finite value only.
                let c = match rej.kind() {
                    RejectionKind::BadLength => &counters.bad_length,
                    _ => &counters.non_finite,
                };
                c.fetch_add(1, Ordering::Relaxed);
                if let Some(s) = throttle.ready(Instant::now()) {
                    log::warn!("dropped a command: {rej} ({s} more suppressed)");
                }
            }
        }
    }
}

/// The stepper's parameters from the node's (the node stops the arm on a divergence).
fn stepper_params(cfg: &Config) -> StepperParams {
    StepperParams {
        max_substep_s: cfg.max_substep_s,
        command_timeout_s: cfg.command_timeout_s,
        max_joint_velocity: cfg.max_joint_velocity,
        on_divergence: OnDivergence::StopArm,
    }
}

/// The simulation and its bookkeeping.
pub struct Sim {
    pub cfg: Config,
    /// The arm file as read at start-up (`Config::build` on a parameter change).
    arm_file: Arc<ArmFile>,
    pub io: Io,
    /// The arm, its held torque, the command timeout and the divergence stop.
    pub stepper: Stepper,
    pub counters: Arc<Counters>,
    pub hardware_id: String,
    published: u64,
    overruns: u64,
    diag_due: Instant,
    mode_switches: u64,
    error_log: Throttle,
}

fn quat_z(theta: f64) -> Quaternion {
    let (s, c) = (0.5 * theta).sin_cos();
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

impl Sim {
    pub fn new(
        cfg: Config,
        arm_file: Arc<ArmFile>,
        io: Io,
        counters: Arc<Counters>,
        hardware_id: String,
    ) -> Result<Self> {
        let mut plant = Plant::new(cfg.arm.clone(), cfg.gravity_mode)?;
        plant.reset(&cfg.initial_positions, &cfg.initial_velocities)?;
        Ok(Sim {
            stepper: Stepper::new(plant, stepper_params(&cfg)),
            cfg,
            arm_file,
            io,
            counters,
            hardware_id,
            published: 0,
            overruns: 0,
            diag_due: Instant::now(),
            mode_switches: 0,
            error_log: Throttle::new(Duration::from_secs(1)),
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
        match Config::build(store, &[], &self.arm_file) {
            Ok(cfg) => {
                if cfg.gravity_mode != self.stepper.plant().mode() {
                    log::info!(
                        "switching the model: {} -> {}",
                        self.stepper.plant().mode(),
                        cfg.gravity_mode
                    );
                    self.stepper.plant_mut().set_mode(cfg.gravity_mode);
                    self.mode_switches += 1;
                }
                self.stepper.set_params(stepper_params(&cfg));
                self.cfg = cfg;
            }
            Err(e) => log::error!("parameters rejected after acceptance: {e}"),
        }
    }

    /// Log a divergence of the closed loop (the stepper has stopped the arm).
    fn diverged(&mut self, result: Result<(), Divergence>) {
        if let Err(e) = result
            && let Some(s) = self.error_log.ready(Instant::now())
        {
            log::error!(
                "the closed loop diverged at t = {:.4} s ({e}): arm stopped ({s} more suppressed)",
                self.stepper.plant().t()
            );
        }
    }

    fn stamp(&self) -> Time {
        Time::from_nanos((self.stepper.plant().t() * 1e9).round() as i64)
    }

    fn publish_state(&mut self) {
        let stamp = self.stamp();
        let header = Header::new(stamp, "");
        let js = JointState {
            header: header.clone(),
            name: self.cfg.joints.clone(),
            position: self.stepper.plant().q().to_vec(),
            velocity: self.stepper.plant().qd().to_vec(),
            effort: self.stepper.tau().to_vec(),
        };
        self.io.state_pub.publish(js);
        if let Some(clock) = &mut self.io.clock_pub {
            clock.publish(Clock { clock: stamp });
        }
        self.published += 1;
        if !self.published.is_multiple_of(u64::from(self.cfg.aux_every)) {
            return;
        }
        if self.cfg.publish_odometry && self.stepper.plant().mode() == Mode::Space {
            let [x, y, th] = self.stepper.plant().base_pose();
            let [vx, vy, w] = self.stepper.plant().base_twist();
            let (s, c) = th.sin_cos();
            let mut odom = Odometry {
                header: Header::new(stamp, "orbit"),
                child_frame_id: "base".into(),
                ..Default::default()
            };
            odom.pose.pose.position = Point { x, y, z: 0.0 };
            odom.pose.pose.orientation = quat_z(th);
            // Twist in the child (base) frame, as nav_msgs/Odometry specifies.
            odom.twist.twist.linear.x = c * vx + s * vy;
            odom.twist.twist.linear.y = -s * vx + c * vy;
            odom.twist.twist.angular.z = w;
            self.io.odometry_pub.publish(odom);
        }
        if self.cfg.publish_end_effector {
            let [x, y] = self.stepper.plant().end_effector_in_base();
            let ee = PointStamped {
                header: Header::new(stamp, "arm_base"),
                point: Point { x, y, z: 0.0 },
            };
            self.io.end_effector_pub.publish(ee);
        }
    }

    fn diagnostics(&mut self) {
        let now = Instant::now();
        if now < self.diag_due {
            return;
        }
        self.diag_due = now + Duration::from_secs_f64(self.cfg.diagnostics_period_s);
        let c = &self.counters;
        let dropped = c.bad_length.load(Ordering::Relaxed) + c.non_finite.load(Ordering::Relaxed);
        let counts = *self.stepper.counts();
        let (level, message) = if counts.integration_failures > 0 {
            (
                DiagnosticStatus::ERROR,
                format!("{} integration failures", counts.integration_failures),
            )
        } else if self.stepper.holding_zero() {
            (
                DiagnosticStatus::WARN,
                "no recent command: applying zero torque".to_string(),
            )
        } else {
            (
                DiagnosticStatus::OK,
                format!("simulating ({})", self.stepper.plant().mode()),
            )
        };
        let mut status =
            DiagnosticStatus::new(level, format!("{}: simulation", self.hardware_id), message);
        status.hardware_id = self.hardware_id.clone();
        status.values = vec![
            KeyValue::new("gravity_mode", self.stepper.plant().mode().as_str()),
            KeyValue::new("sim_time_s", format!("{:.6}", self.stepper.plant().t())),
            KeyValue::new("states_published", self.published.to_string()),
            KeyValue::new(
                "commands_accepted",
                c.accepted.load(Ordering::Relaxed).to_string(),
            ),
            KeyValue::new("dropped_commands", dropped.to_string()),
            KeyValue::new(
                "dropped_bad_length",
                c.bad_length.load(Ordering::Relaxed).to_string(),
            ),
            KeyValue::new(
                "dropped_non_finite",
                c.non_finite.load(Ordering::Relaxed).to_string(),
            ),
            KeyValue::new("command_timeouts", counts.timeouts.to_string()),
            KeyValue::new(
                "applying_zero_torque",
                self.stepper.holding_zero().to_string(),
            ),
            KeyValue::new(
                "integration_failures",
                counts.integration_failures.to_string(),
            ),
            KeyValue::new("overruns", self.overruns.to_string()),
            KeyValue::new("mode_switches", self.mode_switches.to_string()),
        ];
        status.values.extend(self.io.failure_keys());
        let stream = c.command_stream.lock().map(|t| *t).unwrap_or_default();
        status.values.extend(
            ros_conventions::stream::totals_key_values(
                "command",
                &stream,
                self.command_gap_threshold_ns(),
            )
            .into_iter()
            .map(|(k, v)| KeyValue::new(k, v)),
        );
        status
            .values
            .extend(ros_conventions::memory::MemoryUse::now().keys());
        let msg = DiagnosticArray {
            header: Header::new(self.stamp(), ""),
            status: vec![status],
        };
        self.io.diagnostics_pub.publish(msg);
    }

    /// The command stream's gap threshold \[ns\].
    pub fn command_gap_threshold_ns(&self) -> i64 {
        command_gap_threshold_ns(self.cfg.rate_hz)
    }

    /// Real time: the simulated time follows the wall clock from the start.
    pub fn run_wall(
        &mut self,
        commands: Receiver<Command>,
        mut changes: UnboundedReceiver<Changes>,
        store: &ParameterStore,
        stop: &AtomicBool,
    ) -> Result<()> {
        let period = Duration::from_secs_f64(1.0 / f64::from(self.cfg.rate_hz));
        // With `wait_for_first_command` the arm is held (time frozen) until a controller
        // speaks, like brakes released at start-up; otherwise it runs from the start.
        let mut start: Option<Instant> = (!self.cfg.wait_for_first_command)
            .then(|| Instant::now() - Duration::from_secs_f64(self.stepper.plant().t()));
        let mut next_pub = Instant::now();
        while !stop.load(Ordering::SeqCst) {
            let now = Instant::now();
            let wait = next_pub
                .saturating_duration_since(now)
                .min(Duration::from_millis(10));
            match commands.recv_timeout(wait) {
                Ok(cmd) => {
                    let now = Instant::now();
                    let t0 = *start.get_or_insert_with(|| {
                        now - Duration::from_secs_f64(self.stepper.plant().t())
                    });
                    let n = self.stepper.plant().n();
                    let moved = self
                        .stepper
                        .command((now - t0).as_secs_f64(), &cmd.tau[..n]);
                    self.diverged(moved);
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => std::thread::sleep(wait),
            }
            self.apply_changes(&mut changes, store);
            let now = Instant::now();
            if let Some(t0) = start {
                match self.stepper.check_timeout((now - t0).as_secs_f64()) {
                    Ok(false) => {}
                    timed_out => {
                        log::warn!(
                            "no command for {:.3} s: applying zero torque",
                            self.cfg.command_timeout_s
                        );
                        self.diverged(timed_out.map(|_| ()));
                    }
                }
            }
            if now >= next_pub {
                if let Some(t0) = start {
                    let moved = self
                        .stepper
                        .advance_to((next_pub.max(t0) - t0).as_secs_f64());
                    self.diverged(moved);
                }
                self.publish_state();
                next_pub += period;
                if Instant::now() > next_pub {
                    let late = (Instant::now() - next_pub).as_nanos();
                    let k = late.div_ceil(period.as_nanos()) as u32;
                    self.overruns += u64::from(k);
                    next_pub += period * k;
                }
                self.diagnostics();
            }
        }
        Ok(())
    }

    /// Lockstep: publish /clock and the state, wait for one command, advance one period.
    /// If no command comes for a second, the state is published again (a controller that
    /// joined late, or a lost sample).
    pub fn run_lockstep(
        &mut self,
        commands: Receiver<Command>,
        mut changes: UnboundedReceiver<Changes>,
        store: &ParameterStore,
        stop: &AtomicBool,
    ) -> Result<()> {
        let dt = 1.0 / f64::from(self.cfg.rate_hz);
        self.publish_state();
        let mut waited = Instant::now();
        while !stop.load(Ordering::SeqCst) {
            match commands.recv_timeout(Duration::from_millis(20)) {
                Ok(cmd) => {
                    self.apply_changes(&mut changes, store);
                    let (t, n) = (self.stepper.plant().t(), self.stepper.plant().n());
                    self.stepper.hold(t, &cmd.tau[..n]);
                    let moved = self.stepper.advance_by(dt);
                    self.diverged(moved);
                    self.publish_state();
                    waited = Instant::now();
                }
                Err(_) => {
                    self.apply_changes(&mut changes, store);
                    if waited.elapsed() > Duration::from_secs(1) {
                        self.publish_state();
                        waited = Instant::now();
                    }
                }
            }
            self.diagnostics();
        }
        Ok(())
    }
}
