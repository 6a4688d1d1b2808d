//! The control-path benchmark of BENCHMARKS.md ("DDS loop"): the real-time controller over
//! DDS on loopback, in phases run one after the other in the same invocation, so that their
//! figures compare as ratios under the same machine load.
//!
//! - `closed`: `plant_sim` and `farc_controller` (FARC, Table 2 circle, ground, timer
//!   trigger at `--rate`). Loop periodicity and execution time from the controller's
//!   cumulative histograms (`run_*` keys of its `/diagnostics`, since its start), overruns,
//!   CPU use of each node over the run (utime + stime from `/proc`) and resident memory
//!   (`VmRSS`) sampled every `--rss-every` seconds.
//!   Overruns are decomposed by the controller (`run_stall*` keys, `ros_conventions::sched`: on
//!   CPU, run queue, blocked, unscheduled), and the host's steal time over the run is read
//!   from `/proc/stat`.
//! - `bare`: the same loop timer in a thread of the bench, no DDS and no work: what the
//!   machine alone does to the loop (same decomposition; the controller's real-time
//!   environment variables apply to it).
//! - `timer`, `state`: state-to-command latency. The bench plays the plant: it publishes
//!   `/joint_states` at `--rate` Hz, each state `k` tagged by `q = k * 1e-7 rad`; the
//!   controller runs the PD law with a zero reference and no gravity term, so the command
//!   `tau = -kp q` decodes back to `k` (the PD law costs 0.04 µs against FARC's ~1 µs,
//!   docs/benchmarks/2026-12-13-offline-core.md). Latency of `k` = arrival of the first command computed
//!   from `k` (timestamped in the bench's receiving task, as `plant_sim` receives commands)
//!   minus the instant just before state `k` was published. "Late" > 20 % of the period,
//!   "too late" > one period (iRobot ros2-performance's definitions). `timer`: the
//!   controller's fixed-rate loop (the wait for its unsynchronized tick is included);
//!   `state`: `trigger:=state`, a step as soon as a state arrives.
//! - `rclpy`: the same round trip as `state` between two rclpy nodes (Fast DDS), by
//!   `bench/python/rclpy_round_trip.py` (needs `source launch_scripts/python_env.sh`).
//!
//! ```text
//! export CARGO_TARGET_DIR=/work/target-bench
//! cargo build --release -p plant_sim -p farc_controller -p system_tests
//! source launch_scripts/python_env.sh
//! FARC_BIN_DIR=$CARGO_TARGET_DIR/release tests/netns.sh \
//!     $CARGO_TARGET_DIR/release/loop_bench --seconds 60 --phases closed,timer,state,rclpy
//! ```
//! Options: `--rate HZ` (1000), `--seconds S` (60, per phase, after a 3 s warm-up),
//! `--phases LIST`, `--rss-every S` (10), `--ctrl ARG` (an extra controller `-p` argument,
//! repeatable, e.g. `--ctrl spin_margin_us:=0`), `--label TEXT` (printed with the results).
//! Environment variables of the controller (e.g. `FARC_RT_PRIORITY`) are passed through.

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use farc_controller::diagnostics::ControlDiagnostics;
use futures::StreamExt;
use msgs::topics::{self, Topic};
use system_tests::{NodeProcess, context, domain_id};

const STEP: f64 = 1e-7;
const KP: f64 = 250.0;
const WARMUP_S: f64 = 3.0;

/// utime + stime of `pid` \[s\].
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // `rest` starts at field 3 (state): utime is field 14, stime 15.
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    (ticks(11) + ticks(12)) / hz
}

/// Resident set size of `pid` \[KiB\].
fn rss_kib(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

/// Time stolen from this virtual machine by its host, over all CPUs \[s\] (`steal` of the
/// `cpu` line of `/proc/stat`, in USER_HZ ticks: 10 ms resolution).
fn steal_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    let ticks = stat
        .lines()
        .find(|l| l.starts_with("cpu "))
        .and_then(|l| l.split_whitespace().nth(8)?.parse::<f64>().ok())
        .unwrap_or(f64::NAN);
    // SAFETY: sysconf has no preconditions.
    ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}

fn print_steal(s0: f64, wall: f64) {
    let stolen = steal_seconds() - s0;
    println!(
        "  steal time (host took the virtual CPUs, /proc/stat, both CPUs): {:.0} ms in {wall:.0} s ({:.3} % of the CPU time)",
        stolen * 1e3,
        100.0 * stolen
            / (wall * std::thread::available_parallelism().map_or(1, |n| n.get()) as f64)
    );
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .unwrap_or_default()
        .split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

/// Collects the controller's latest `/diagnostics` key-values in the background.
fn watch_diagnostics(node: &mut ros2_client::Node) -> Arc<Mutex<HashMap<String, String>>> {
    let sub = ros_node_sub::<topics::DiagnosticsTopic>(node, topics::DIAGNOSTICS);
    let latest = Arc::new(Mutex::new(HashMap::new()));
    let l = Arc::clone(&latest);
    std::thread::spawn(move || {
        futures::executor::block_on(async move {
            let mut stream = std::pin::pin!(sub.async_stream());
            while let Some(item) = stream.next().await {
                let Ok((msg, _)) = item else { continue };
                for st in &msg.status {
                    // The controller's keys as they are, the plant's prefixed `plant/`.
                    let prefix = if st.name.ends_with("control loop") {
                        ""
                    } else if st.name.ends_with("simulation") {
                        "plant/"
                    } else {
                        continue;
                    };
                    let mut map = l.lock().unwrap();
                    for kv in &st.values {
                        map.insert(format!("{prefix}{}", kv.key), kv.value.clone());
                    }
                }
            }
        })
    });
    latest
}

fn ros_node_sub<T: Topic>(
    node: &mut ros2_client::Node,
    name: &str,
) -> ros2_client::Subscription<T::Msg>
where
    T::Msg: ros2_client::Message + 'static,
{
    let topic = node
        .create_topic(
            &ros2_client::Name::parse(name).unwrap(),
            msgs::ros2::message_type_name::<T::Msg>(),
            &T::READER_QOS.into(),
        )
        .unwrap();
    node.create_subscription::<T::Msg>(&topic, Some(T::READER_QOS.into()))
        .unwrap()
}

/// The controller's keys of the latest `/diagnostics` (the plant's are prefixed `plant/`).
fn controller_diagnostics(d: &HashMap<String, String>) -> Result<ControlDiagnostics, String> {
    ControlDiagnostics::from_key_values(d.iter().map(|(k, v)| (k.as_str(), v.as_str())))
        .map_err(|e| format!("no readable controller /diagnostics yet: {e}"))
}

/// An optional value, or `n/a` (the stall decomposition without a wall-clock timer).
fn or_na<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or_else(|| "n/a".to_string(), |v| v.to_string())
}

fn print_loop_stats(d: &HashMap<String, String>) {
    let c = match controller_diagnostics(d) {
        Ok(c) => c,
        Err(e) => {
            println!("  loop: {e}");
            return;
        }
    };
    println!(
        "  loop (controller's run_* histograms since its start, {} periods): period error median {:.1} us, p99 {:.1} us, p99.9 {:.1} us, min {:.1} us, max {:.1} us, std {:.1} us; overruns {}; outside [0.65, 1.6) x period: {}",
        c.run_period_samples,
        c.run_period_error_p50_us,
        c.run_period_error_p99_us,
        c.run_period_error_p999_us,
        c.run_period_error_min_us,
        c.run_period_error_max_us,
        c.run_period_error_std_us,
        c.overruns,
        c.run_periods_outside_band,
    );
    println!(
        "  execution time: mean {:.1} us, std {:.1} us, median {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us; wake-up latency median {:.1} us, p99 {:.1} us, max {:.1} us",
        c.run_exec_time_mean_us,
        c.run_exec_time_std_us,
        c.run_exec_time_p50_us,
        c.run_exec_time_p99_us,
        c.run_exec_time_p999_us,
        c.run_exec_time_max_us,
        c.run_wake_latency_p50_us,
        c.run_wake_latency_p99_us,
        c.run_wake_latency_max_us,
    );
    let ms = |v: Option<f64>| or_na(v.map(|v| format!("{v:.3}")));
    println!(
        "  stalls (intervals that caused overruns, ros_conventions::sched): {}, latest end {} us past a deadline; by largest part: on CPU {}, run queue {}, blocked {}, unscheduled {}; time summed over them: on CPU {} ms, run queue {} ms, blocked {} ms, unscheduled {} ms",
        or_na(c.run_stalls),
        or_na(c.run_stall_max_late_us.map(|v| format!("{v:.1}"))),
        or_na(c.run_stalls_on_cpu),
        or_na(c.run_stalls_runqueue),
        or_na(c.run_stalls_blocked),
        or_na(c.run_stalls_unscheduled),
        ms(c.run_stall_on_cpu_ms),
        ms(c.run_stall_runqueue_ms),
        ms(c.run_stall_blocked_ms),
        ms(c.run_stall_unscheduled_ms),
    );
}

/// `bare`: the controller's loop timer (`ros_conventions::timing::LoopTimer`, the default 50 µs
/// spin margin, stall attribution on) in a thread of this process, with no DDS and no work:
/// what the machine alone does to a 1 kHz loop, for comparison with `closed`. The
/// controller's real-time environment variables apply to the bare loop too.
fn phase_bare(opts: &Opts) {
    use ros_conventions::sched::{StallCause, ThreadSched};
    use ros_conventions::timing::LoopTimer;
    let period = Duration::from_secs_f64(1.0 / opts.rate);
    let seconds = opts.seconds;
    let s0 = steal_seconds();
    let t0 = Instant::now();
    let (timer, cost_ns) = std::thread::spawn(move || {
        // The controller's real-time settings (FARC_RT_PRIORITY, FARC_CPU, FARC_LOCK_MEMORY).
        ros_node::realtime::configure_control_thread();
        let (mut policy, mut param) = (0, libc::sched_param { sched_priority: 0 });
        // SAFETY: pthread_self is valid; both out-parameters are valid.
        unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
        if policy == libc::SCHED_FIFO {
            println!("  (bare loop: SCHED_FIFO {})", param.sched_priority);
        }
        // What one sample of the counters costs (median of 10 000).
        let mut sched = ThreadSched::open().expect("per-thread scheduler counters");
        let mut costs: Vec<u64> = (0..10_000)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(sched.sample());
                t.elapsed().as_nanos() as u64
            })
            .collect();
        costs.sort_unstable();
        let mut timer = LoopTimer::new(period, Duration::from_micros(50));
        timer
            .attribute_stalls()
            .expect("per-thread scheduler counters");
        let start = Instant::now();
        let warm = Duration::from_secs_f64(WARMUP_S);
        let mut warmed = false;
        while let Some(tick) = timer.wait(|| start.elapsed().as_secs_f64() > WARMUP_S + seconds) {
            if !warmed && start.elapsed() > warm {
                // Start the statistics after the warm-up, as the others' measured window.
                timer.set_period(period); // also clears the histograms and the stalls
                warmed = true;
                continue;
            }
            timer.end_iteration(&tick);
        }
        (timer, costs[costs.len() / 2])
    })
    .join()
    .expect("bare loop thread");
    let wall = t0.elapsed().as_secs_f64() - WARMUP_S;
    let pe = timer.hist.period_err.summary();
    let wake = timer.hist.wake.summary();
    let us = |ns: i64| ns as f64 * 1e-3;
    let st = &timer.stalls;
    println!(
        "bare: the loop timer alone (no DDS, no work), {} Hz, {seconds} s after {WARMUP_S} s warm-up:",
        opts.rate
    );
    println!(
        "  {} periods: period error median {:.0} us, p99 {:.0} us, p99.9 {:.0} us, max {:.0} us; overruns {}; outside [0.65, 1.6) x period: {}; wake-up latency median {:.1} us, p99 {:.1} us",
        pe.count,
        us(pe.p50_ns),
        us(pe.p99_ns),
        us(pe.p999_ns),
        us(pe.max_ns),
        timer.overruns,
        timer.hist.periods_outside_band(),
        us(wake.p50_ns),
        us(wake.p99_ns),
    );
    let ms = |c: StallCause| st.time(c).as_secs_f64() * 1e3;
    println!(
        "  stalls: {}, latest end {:.0} us past a deadline; by largest part: on CPU {}, run queue {}, blocked {}, unscheduled {}; time summed over them: on CPU {:.3} ms, run queue {:.3} ms, blocked {:.3} ms, unscheduled {:.3} ms; one sample of the counters costs {cost_ns} ns (median)",
        st.count,
        st.max_late_ns as f64 * 1e-3,
        st.stalls(StallCause::OnCpu),
        st.stalls(StallCause::Runqueue),
        st.stalls(StallCause::Blocked),
        st.stalls(StallCause::Unscheduled),
        ms(StallCause::OnCpu),
        ms(StallCause::Runqueue),
        ms(StallCause::Blocked),
        ms(StallCause::Unscheduled),
    );
    print_steal(s0, wall + WARMUP_S);
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

struct Opts {
    seconds: f64,
    rate: f64,
    rss_every: f64,
    ctrl: Vec<String>,
}

fn ctrl_args(base: &[&str], opts: &Opts) -> Vec<String> {
    let mut v: Vec<String> = base.iter().map(|s| s.to_string()).collect();
    v.push("-p".into());
    v.push(format!("rate_hz:={}", opts.rate as i64));
    for c in &opts.ctrl {
        v.push("-p".into());
        v.push(c.clone());
    }
    v
}

fn phase_closed(opts: &Opts) {
    let domain = domain_id();
    let ctx = context(domain);
    let mut node = ctx
        .new_node(
            ros2_client::NodeName::new("/", "loop_bench").unwrap(),
            ros2_client::NodeOptions::new(),
        )
        .unwrap();
    let diag = watch_diagnostics(&mut node);
    let rate = format!("rate_hz:={}", opts.rate as i64);
    let mut plant = start_node(
        "plant_sim",
        domain,
        &[
            "-p".into(),
            rate,
            "-p".into(),
            "gravity_mode:=ground".into(),
        ],
    );
    let mut ctrl = start_node("farc_controller", domain, &ctrl_args(&[], opts));
    std::thread::sleep(Duration::from_secs_f64(WARMUP_S));
    let t0 = Instant::now();
    let s0 = steal_seconds();
    let (c0, p0) = (cpu_seconds(ctrl.pid()), cpu_seconds(plant.pid()));
    // Heap bytes in use, as each node's allocator counts them (its last /diagnostics).
    let heap = || {
        let d = diag.lock().unwrap();
        let g = |k: &str| d.get(k).cloned().unwrap_or_else(|| "?".into());
        (g("heap_in_use_kib"), g("plant/heap_in_use_kib"))
    };
    let mut rss = vec![(0.0, rss_kib(ctrl.pid()), rss_kib(plant.pid()))];
    let mut heaps = vec![heap()];
    while t0.elapsed().as_secs_f64() < opts.seconds {
        let left = opts.seconds - t0.elapsed().as_secs_f64();
        std::thread::sleep(Duration::from_secs_f64(left.min(opts.rss_every)));
        rss.push((
            t0.elapsed().as_secs_f64(),
            rss_kib(ctrl.pid()),
            rss_kib(plant.pid()),
        ));
        heaps.push(heap());
    }
    let wall = t0.elapsed().as_secs_f64();
    let (c1, p1) = (cpu_seconds(ctrl.pid()), cpu_seconds(plant.pid()));
    // The last diagnostics (1 s period) are at most a second old.
    std::thread::sleep(Duration::from_millis(1100));
    let d = diag.lock().unwrap().clone();
    stop_node(&mut ctrl);
    stop_node(&mut plant);
    println!(
        "closed: plant_sim + farc_controller (FARC, circle, ground), {} Hz, {:.0} s after {WARMUP_S} s warm-up:",
        opts.rate, wall
    );
    print_loop_stats(&d);
    println!(
        "  CPU over the run (utime + stime / wall, 100 % = one core): farc_controller {:.1} %, plant_sim {:.1} %",
        100.0 * (c1 - c0) / wall,
        100.0 * (p1 - p0) / wall
    );
    print_steal(s0, wall);
    let first = rss[0];
    let last = *rss.last().unwrap();
    let max_c = rss.iter().map(|r| r.1).max().unwrap();
    let max_p = rss.iter().map(|r| r.2).max().unwrap();
    println!(
        "  RSS [KiB] at warm-up end / end / max: farc_controller {} / {} / {}, plant_sim {} / {} / {}",
        first.1, last.1, max_c, first.2, last.2, max_p
    );
    println!(
        "  RSS series (s: controller, plant): {}",
        rss.iter()
            .map(|(t, c, p)| format!("{t:.0}: {c}, {p}"))
            .collect::<Vec<_>>()
            .join("; ")
    );
    println!(
        "  heap in use [KiB] (mallinfo2, from /diagnostics, same instants; controller, plant): {}",
        rss.iter()
            .zip(&heaps)
            .map(|((t, _, _), (c, p))| format!("{t:.0}: {c}, {p}"))
            .collect::<Vec<_>>()
            .join("; ")
    );
}

fn phase_latency(opts: &Opts, trigger: &str) {
    let domain = domain_id();
    let ctx = context(domain);
    let mut node = ctx
        .new_node(
            ros2_client::NodeName::new("/", "loop_bench").unwrap(),
            ros2_client::NodeOptions::new(),
        )
        .unwrap();
    let diag = watch_diagnostics(&mut node);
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
    // The plant's command reader: best effort, depth 1, as plant_sim's.
    let cmd_sub = ros_node_sub::<topics::EffortCommandsTopic>(&mut node, topics::EFFORT_COMMANDS);
    let warmup = (WARMUP_S * opts.rate) as usize;
    let total = (opts.seconds * opts.rate) as usize + warmup;
    let start = Instant::now();
    // Nanoseconds since `start` (0 = none), written by the two threads.
    let sent: Arc<Vec<AtomicU64>> = Arc::new((0..total).map(|_| AtomicU64::new(0)).collect());
    let arrived: Arc<Vec<AtomicU64>> = Arc::new((0..total).map(|_| AtomicU64::new(0)).collect());
    {
        let arrived = Arc::clone(&arrived);
        std::thread::spawn(move || {
            futures::executor::block_on(async move {
                let mut stream = std::pin::pin!(cmd_sub.async_stream());
                while let Some(item) = stream.next().await {
                    let t = start.elapsed().as_nanos() as u64;
                    let Ok((cmd, _)) = item else { continue };
                    if cmd.data.len() != 2 {
                        continue;
                    }
                    let j = (-cmd.data[0] / (KP * STEP)).round();
                    if j >= 1.0 && (j as usize) < arrived.len() {
                        let _ = arrived[j as usize].compare_exchange(
                            0,
                            t,
                            Ordering::Relaxed,
                            Ordering::Relaxed,
                        );
                    }
                }
            })
        });
    }
    let trigger_arg = format!("trigger:={trigger}");
    let mut ctrl = start_node(
        "farc_controller",
        domain,
        &ctrl_args(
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
                &trigger_arg,
            ],
            opts,
        ),
    );
    let period = Duration::from_secs_f64(1.0 / opts.rate);
    let mut next = Instant::now();
    let mut c0 = None;
    let mut t_measure = None;
    let mut msg = msgs::JointState {
        header: msgs::Header::new(msgs::Time::from_nanos(0), ""),
        name: vec!["joint1".into(), "joint2".into()],
        position: vec![0.0; 2],
        velocity: vec![0.0; 2],
        effort: vec![],
    };
    for k in 0..total {
        if k == warmup {
            c0 = Some(cpu_seconds(ctrl.pid()));
            t_measure = Some(Instant::now());
        }
        let now = Instant::now();
        if now < next {
            std::thread::sleep(next - now);
        }
        next += period;
        msg.header.stamp = msgs::Time::from_nanos(start.elapsed().as_nanos() as i64);
        msg.position.fill(k as f64 * STEP);
        sent[k].store(start.elapsed().as_nanos() as u64, Ordering::Relaxed);
        let _ = state_pub.publish(msg.clone());
    }
    let wall = t_measure.unwrap().elapsed().as_secs_f64();
    let cpu = cpu_seconds(ctrl.pid()) - c0.unwrap();
    std::thread::sleep(Duration::from_millis(1100));
    let d = diag.lock().unwrap().clone();
    stop_node(&mut ctrl);
    let mut lat: Vec<f64> = (warmup..total)
        .filter_map(|j| {
            let (s, a) = (
                sent[j].load(Ordering::Relaxed),
                arrived[j].load(Ordering::Relaxed),
            );
            (a > s && s > 0).then(|| (a - s) as f64 * 1e-9)
        })
        .collect();
    lat.sort_by(f64::total_cmp);
    let n = lat.len();
    let p = period.as_secs_f64();
    let late = lat.iter().filter(|&&l| l > 0.2 * p).count();
    let too_late = lat.iter().filter(|&&l| l > p).count();
    println!(
        "{trigger}: state-to-command latency, bench as plant <-> farc_controller (PD, trigger = {trigger}), {} Hz, {} s after {WARMUP_S} s warm-up:",
        opts.rate, opts.seconds
    );
    println!(
        "  states sent {}, commands decoded {n} ({} superseded before a controller tick or lost)",
        total - warmup,
        total - warmup - n
    );
    println!(
        "  latency median {:.0} us, p90 {:.0} us, p99 {:.0} us, p99.9 {:.0} us, max {:.0} us; late (> 20 % of the period) {:.1} %, too late (> one period) {:.2} %",
        percentile(&lat, 0.5) * 1e6,
        percentile(&lat, 0.9) * 1e6,
        percentile(&lat, 0.99) * 1e6,
        percentile(&lat, 0.999) * 1e6,
        lat.last().copied().unwrap_or(f64::NAN) * 1e6,
        100.0 * late as f64 / n.max(1) as f64,
        100.0 * too_late as f64 / n.max(1) as f64
    );
    println!(
        "  farc_controller CPU {:.1} % of a core",
        100.0 * cpu / wall
    );
    if trigger == "timer" {
        print_loop_stats(&d);
    } else {
        match controller_diagnostics(&d) {
            Ok(c) => println!(
                "  execution time (state-triggered steps): mean {:.1} us, std {:.1} us, p99 {:.1} us, max {:.1} us",
                c.run_exec_time_mean_us,
                c.run_exec_time_std_us,
                c.run_exec_time_p99_us,
                c.run_exec_time_max_us
            ),
            Err(e) => println!("  execution time: {e}"),
        }
    }
}

fn phase_rclpy(opts: &Opts) {
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../bench/python/rclpy_round_trip.py");
    let domain = domain_id();
    let out = Command::new("python")
        .arg(&script)
        .args(["both", "--seconds", &opts.seconds.to_string()])
        .args(["--rate", &opts.rate.to_string()])
        .args(["--warmup", &WARMUP_S.to_string()])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stderr(Stdio::inherit())
        .output();
    match out {
        Ok(o) => {
            let text = String::from_utf8_lossy(&o.stdout);
            println!(
                "rclpy: rclpy ping <-> rclpy pong (Fast DDS, state-triggered), {} Hz, {} s after {WARMUP_S} s warm-up:",
                opts.rate, opts.seconds
            );
            println!("  {}", text.trim());
        }
        Err(e) => {
            println!("rclpy: could not run python ({e}); source launch_scripts/python_env.sh first")
        }
    }
}

fn main() {
    let mut opts = Opts {
        seconds: 60.0,
        rate: 1000.0,
        rss_every: 10.0,
        ctrl: vec![],
    };
    let mut phases = "closed,timer,state,rclpy".to_string();
    let mut label = String::new();
    const USAGE: &str = "usage: loop_bench [--seconds S] [--rate HZ] [--phases bare,closed,timer,state,rclpy] [--rss-every S] [--ctrl name:=value]... [--label TEXT]";
    let usage_error = |msg: String| -> ! {
        eprintln!("loop_bench: {msg}\n{USAGE}");
        std::process::exit(2)
    };
    let args: Vec<String> = std::env::args().collect();
    let mut i = 1;
    while i < args.len() {
        if matches!(args[i].as_str(), "-h" | "--help") {
            println!("{USAGE}");
            return;
        }
        let Some(v) = args.get(i + 1).cloned() else {
            usage_error(format!("{} needs a value", args[i]))
        };
        let number = |name: &str| -> f64 {
            match v.parse::<f64>() {
                Ok(x) if x.is_finite() && x > 0.0 => x,
                _ => usage_error(format!("{name} {v:?}: expected a positive number")),
            }
        };
        match args[i].as_str() {
            "--seconds" => opts.seconds = number("--seconds"),
            "--rate" => opts.rate = number("--rate"),
            "--rss-every" => opts.rss_every = number("--rss-every"),
            "--ctrl" => opts.ctrl.push(v),
            "--phases" => phases = v,
            "--label" => label = v,
            other => usage_error(format!("unknown argument {other}")),
        }
        i += 2;
    }
    if let Some(bad) = phases
        .split(',')
        .find(|p| !matches!(*p, "bare" | "closed" | "timer" | "state" | "rclpy"))
    {
        usage_error(format!("unknown phase {bad:?}"));
    }
    println!(
        "loop_bench {label} rate {} Hz, {} s per phase, phases {phases}, controller extra {:?}; load average at start {}",
        opts.rate,
        opts.seconds,
        opts.ctrl,
        loadavg()
    );
    for phase in phases.split(',') {
        match phase {
            "closed" => phase_closed(&opts),
            "bare" => phase_bare(&opts),
            "timer" | "state" => phase_latency(&opts, phase),
            "rclpy" => phase_rclpy(&opts),
            other => unreachable!("phase {other} was checked above"),
        }
        println!("  (load average now {})", loadavg());
    }
}

fn start_node(binary: &str, domain: u16, args: &[String]) -> NodeProcess {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    NodeProcess::start(binary, domain, &args)
}

fn stop_node(node: &mut NodeProcess) {
    if node.stop(Duration::from_secs(5)).is_none() {
        eprintln!("a node had to be killed; its log:\n{}", node.log());
    }
}
