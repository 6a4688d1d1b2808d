//! State-to-command latency of the real-time controller over DDS, measured end to end.
//!
//! The probe plays the plant: it publishes `/joint_states` at `--rate` Hz and listens to
//! `/effort_controller/commands`. The controller runs the PD law with no gravity term and a
//! constant zero reference, so its torque is `tau = -kp q` for a state at rest: each state
//! `k` carries a unique `q = k * 1e-7 rad`, and the command computed from it decodes back
//! to `k`. Latency of `k` = arrival of the first command from state `k` minus the instant
//! state `k` was published. It includes everything a plant sees: DDS both ways, the
//! controller's wait for its next tick (the loops are not synchronized), its compute.
//!
//! ```text
//! cargo build --release -p plant_sim -p farc_controller -p system_tests
//! tests/netns.sh target/release/latency_probe --seconds 20 --trigger timer   # or state
//! ```
//! The controller is started by the probe (from `FARC_BIN_DIR`, default target/release).

use std::time::{Duration, Instant};

use msgs::topics::{self, Topic};
use system_tests::{NodeProcess, context, domain_id};

const STEP: f64 = 1e-7;
const KP: f64 = 250.0;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

fn main() {
    let mut seconds = 10.0f64;
    let mut rate = 1000.0f64;
    let mut trigger = "timer".to_string();
    let args: Vec<String> = std::env::args().collect();
    let mut i = 1;
    while i < args.len() {
        match args[i].as_str() {
            "--seconds" => seconds = args[i + 1].parse().expect("--seconds S"),
            "--rate" => rate = args[i + 1].parse().expect("--rate HZ"),
            "--trigger" => trigger = args[i + 1].clone(),
            other => {
                panic!("unknown argument {other} (use --seconds S --rate HZ --trigger timer|state)")
            }
        }
        i += 2;
    }
    let domain = domain_id();
    let ctx = context(domain);
    let mut node = ctx
        .new_node(
            ros2_client::NodeName::new("/", "latency_probe").unwrap(),
            ros2_client::NodeOptions::new(),
        )
        .unwrap();
    let state_topic = node
        .create_topic(
            &ros2_client::Name::parse(topics::JOINT_STATES).unwrap(),
            msgs::ros2::message_type_name::<msgs::JointState>(),
            &topics::JointStatesTopic::WRITER_QOS.into(),
        )
        .unwrap();
    let state_pub = node
        .create_publisher::<msgs::JointState>(
            &state_topic,
            Some(topics::JointStatesTopic::WRITER_QOS.into()),
        )
        .unwrap();
    let cmd_topic = node
        .create_topic(
            &ros2_client::Name::parse(topics::EFFORT_COMMANDS).unwrap(),
            msgs::ros2::message_type_name::<msgs::Float64MultiArray>(),
            &topics::LOCKSTEP_READER.into(),
        )
        .unwrap();
    let cmd_sub = node
        .create_subscription::<msgs::Float64MultiArray>(
            &cmd_topic,
            Some(topics::LOCKSTEP_READER.into()),
        )
        .unwrap();
    let rate_arg = format!("rate_hz:={}", rate as i64);
    let trigger_arg = format!("trigger:={trigger}");
    let mut ctrl = NodeProcess::start(
        "farc_controller",
        domain,
        &[
            "-p",
            "controller:=pd",
            "-p",
            "gravity_mode:=space",
            "-p",
            "trajectory.kind:=hold",
            "-p",
            "trajectory.hold_q:=[0.0, 0.0]",
            "-p",
            &rate_arg,
            "-p",
            &trigger_arg,
        ],
    );
    let period = Duration::from_secs_f64(1.0 / rate);
    let total = (seconds * rate) as usize;
    let warmup = (2.0 * rate) as usize; // discovery and first samples
    let mut sent: Vec<Option<Instant>> = vec![None; total + warmup];
    let mut latency: Vec<Option<f64>> = vec![None; total + warmup];
    let start = Instant::now();
    let mut next = start;
    let mut k = 0usize;
    while k < total + warmup {
        // Drain commands.
        while let Ok(Some((cmd, _))) = cmd_sub.take() {
            if cmd.data.len() == 2 {
                let j = (-cmd.data[0] / (KP * STEP)).round();
                if j >= 1.0 && (j as usize) < k {
                    let j = j as usize;
                    if latency[j].is_none()
                        && let Some(t) = sent[j]
                    {
                        latency[j] = Some(t.elapsed().as_secs_f64());
                    }
                }
            }
        }
        let now = Instant::now();
        if now >= next {
            let msg = msgs::JointState {
                header: msgs::Header::new(
                    msgs::Time::from_nanos((now - start).as_nanos() as i64),
                    "",
                ),
                name: vec!["joint1".into(), "joint2".into()],
                position: vec![k as f64 * STEP; 2],
                velocity: vec![0.0; 2],
                effort: vec![],
            };
            sent[k] = Some(Instant::now());
            let _ = state_pub.publish(msg);
            k += 1;
            next += period;
        } else {
            std::thread::sleep(Duration::from_micros(20));
        }
    }
    std::thread::sleep(Duration::from_millis(50));
    while let Ok(Some((cmd, _))) = cmd_sub.take() {
        let j = (-cmd.data[0] / (KP * STEP)).round() as usize;
        if j < latency.len() && latency[j].is_none() && sent[j].is_some() {
            latency[j] = Some(sent[j].unwrap().elapsed().as_secs_f64());
        }
    }
    let _ = ctrl.stop(Duration::from_secs(5));
    let measured: Vec<f64> = latency[warmup..].iter().flatten().copied().collect();
    let mut sorted = measured.clone();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let p = 1.0 / rate;
    let late = sorted.iter().filter(|&&l| l > 0.2 * p).count();
    let too_late = sorted.iter().filter(|&&l| l > p).count();
    println!(
        "state-to-command latency over DDS (loopback), controller trigger = {trigger}, {rate} Hz, {seconds} s after a 2 s warm-up:"
    );
    println!(
        "  states sent {total}, commands decoded {n} ({} states superseded before the controller's tick)",
        total - n
    );
    println!(
        "  median {:.0} us, p90 {:.0} us, p99 {:.0} us, max {:.0} us",
        percentile(&sorted, 0.5) * 1e6,
        percentile(&sorted, 0.9) * 1e6,
        percentile(&sorted, 0.99) * 1e6,
        sorted.last().copied().unwrap_or(f64::NAN) * 1e6
    );
    println!(
        "  late (> 20 % of the period): {:.1} %, too late (> one period): {:.2} %",
        100.0 * late as f64 / n.max(1) as f64,
        100.0 * too_late as f64 / n.max(1) as f64
    );
}
