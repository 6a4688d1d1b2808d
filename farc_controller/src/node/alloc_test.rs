//! Invariant: one iteration of the controller's real-time loop (`trigger = timer`) makes no
//! heap allocation on our side. `ControlLoop::wall_compute` (parameter changes, the latest
//! state from the triple buffer, the FARC law and the reference, the outgoing messages,
//! and every `diagnostics_period` the diagnostics snapshot handed to the diagnostics
//! thread) makes zero calls to the global allocator over 2000 iterations with fresh state,
//! diagnostics due every 10 ms and the monitor topics every 10th period.
//!
//! The DDS part, `ControlLoop::wall_send` (ros2-client's `Publisher::publish` into RustDDS:
//! serialization into a fresh byte buffer, the writer's history cache, the send to a
//! matched reader), is not ours; it is counted too, and asserted to be one allocation per
//! published message (the payload, with `vendor/rustdds`'s exact-size serialization), not
//! growing over the run. `cargo test -p farc_controller --bin
//! farc_controller alloc -- --nocapture` prints the counts (BENCHMARKS.md "Allocations").
//! Creates a DDS participant: run inside `tests/netns.sh` (as `ci/test.sh` does).

use std::sync::Arc;
use std::sync::mpsc::sync_channel;
use std::time::{Duration, Instant};

use alloc_counter::{CountingAlloc, allocations_in};
use msgs::topics::{self, Topic};
use ros_conventions::params::Value as V;
use ros_conventions::params::{ParameterStore, accept_all};
use ros_conventions::timing::{LoopTimer, Tick};
use ros_node::discovery::{DiscoveryConfig, DiscoveryRange, build_context};
use triple_buffer::triple_buffer;

use crate::config::{Config, declarations, names};
use crate::control::{
    CommandMsg, ControlLoop, Counters, LoopIo, MonitorMsg, StateSample, diagnostics_message,
};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

const WARMUP: usize = 200;
const ITERATIONS: usize = 2000;

#[test]
fn one_loop_iteration_allocates_nothing_on_our_side() {
    let store = ParameterStore::new(
        declarations(),
        vec![
            (names::diagnostics_period.into(), V::Double(0.01)),
            (names::monitor_every.into(), V::Integer(10)),
        ],
        &accept_all(),
    )
    .unwrap();
    let cfg = Config::from_source(&store).unwrap();
    let domain = 200 + (std::process::id() % 30) as u16;
    let ctx = build_context(&DiscoveryConfig {
        domain_id: domain,
        range: DiscoveryRange::Localhost,
        static_peers: vec![],
    })
    .unwrap();
    let mut node = ctx
        .new_node(
            ros2_client::NodeName::new("/", "alloc_test").unwrap(),
            ros2_client::NodeOptions::new(),
        )
        .unwrap();
    let io =
        LoopIo {
            command_pub: ros_node::topic::counted_publisher_as::<
                topics::EffortCommandsTopic,
                CommandMsg,
            >(&mut node, topics::EFFORT_COMMANDS, true)
            .unwrap(),
            reference_pub: ros_node::topic::counted_publisher_as::<
                topics::ReferenceTopic,
                MonitorMsg,
            >(&mut node, topics::REFERENCE, true)
            .unwrap(),
            error_pub: ros_node::topic::counted_publisher_as::<
                topics::TrackingErrorTopic,
                MonitorMsg,
            >(&mut node, topics::TRACKING_ERROR, true)
            .unwrap(),
        };
    // A matched reader of the commands in the same participant, as a plant would be.
    let _reader = ros_node::topic::subscription::<topics::EffortCommandsTopic>(
        &mut node,
        topics::EFFORT_COMMANDS,
        topics::EffortCommandsTopic::READER_QOS,
    )
    .unwrap();
    let (mut input, output) = triple_buffer(&StateSample::empty());
    let counters = Arc::new(Counters::default());
    let (diag_tx, diag_rx) = sync_channel(4);
    let diag_counters = Arc::clone(&counters);
    let diag = std::thread::spawn(move || {
        let mut n = 0u32;
        while let Ok(snap) = diag_rx.recv() {
            let _ = diagnostics_message(&snap, &diag_counters, "/alloc_test", 0);
            n += 1;
        }
        n
    });
    let mut lp = ControlLoop::new(cfg, io, output, counters, diag_tx).unwrap();
    let (_changes_tx, mut changes) = tokio::sync::mpsc::unbounded_channel();
    let period = Duration::from_millis(1);
    let mut timer = LoopTimer::new(period, Duration::ZERO);
    let start = Instant::now();

    let mut ours = 0u64;
    let mut dds_cmd: Vec<u64> = Vec::with_capacity(ITERATIONS);
    let mut dds_monitor: Vec<u64> = Vec::with_capacity(ITERATIONS);
    for k in 0..WARMUP + ITERATIONS {
        // The subscriber's side: a fresh state near the circle's start.
        let buf = input.input_buffer_mut();
        buf.seq = k as u64 + 1;
        buf.received = Instant::now();
        buf.stamp_ns = k as i64 * 1_000_000;
        buf.q[..2].copy_from_slice(&[0.3 + 1e-4 * k as f64, 1.2]);
        buf.qd[..2].copy_from_slice(&[0.01, -0.02]);
        input.publish();
        let now = Instant::now();
        let tick = Tick {
            deadline: now,
            woke: now,
            skipped: 0,
        };
        let mut monitor = false;
        let a = allocations_in(|| {
            monitor = lp.wall_compute(&tick, &mut timer, &mut changes, &store);
        });
        let b = allocations_in(|| lp.wall_send(monitor));
        timer.end_iteration(&tick);
        if k >= WARMUP {
            ours += a;
            if monitor {
                dds_monitor.push(b);
            } else {
                dds_cmd.push(b);
            }
        }
        // ~100 us per iteration, so diagnostics (every 10 ms) fall due about 20 times.
        while start.elapsed() < Duration::from_micros(100 * (k as u64 + 1)) {
            std::hint::spin_loop();
        }
    }
    drop(lp);
    let snapshots = diag.join().unwrap();
    assert!(
        snapshots >= 5,
        "diagnostics due during the run: {snapshots}"
    );
    assert_eq!(
        ours, 0,
        "our side of {ITERATIONS} loop iterations allocated {ours} times"
    );
    // The DDS part: report, and check it is a per-message constant, not growing.
    let stats = |v: &[u64]| {
        let min = *v.iter().min().unwrap();
        let max = *v.iter().max().unwrap();
        let mean = v.iter().sum::<u64>() as f64 / v.len() as f64;
        (min, mean, max)
    };
    let (cmin, cmean, cmax) = stats(&dds_cmd);
    let (mmin, mmean, mmax) = stats(&dds_monitor);
    println!(
        "allocations per iteration over {ITERATIONS}: ours 0; DDS write path (RustDDS): command only min/mean/max {cmin}/{cmean:.2}/{cmax} ({} iterations), command + reference + tracking error {mmin}/{mmean:.2}/{mmax} ({} iterations)",
        dds_cmd.len(),
        dds_monitor.len()
    );
    let half = dds_cmd.len() / 2;
    let (_, first, _) = stats(&dds_cmd[..half]);
    let (_, second, _) = stats(&dds_cmd[half..]);
    assert!(
        second <= first + 0.5,
        "DDS allocations per publish grow: {first:.2} then {second:.2}"
    );
    assert!(
        cmax <= 64,
        "unexpectedly many DDS allocations per publish: {cmax}"
    );
    // vendor/rustdds serializes into a buffer of the exact size: one allocation per message
    // (RustDDS 0.15.1 made two: a guessed-size buffer, then a shared header for `Bytes`).
    // The occasional extra one is the history's map.
    assert!(
        cmin == 1 && cmean < 1.5,
        "DDS allocations per command publish min/mean {cmin}/{cmean:.2}: expected 1 (the payload)"
    );
    assert!(
        mmin == 3 && mmean < 3.5,
        "DDS allocations for 3 messages min/mean {mmin}/{mmean:.2}: expected 3 (one payload each)"
    );
}

/// The loop's wait with stall attribution on (the controller's default): sampling the
/// scheduler counters at every wait and decomposing overruns allocates nothing.
#[test]
fn the_wait_and_its_stall_attribution_allocate_nothing() {
    let period = Duration::from_micros(200);
    let mut timer = LoopTimer::new(period, Duration::from_micros(50));
    timer.attribute_stalls().expect("Linux with /proc");
    let mut total = 0;
    for k in 0..300 {
        total += allocations_in(|| {
            let tick = timer.wait(|| false).unwrap();
            timer.end_iteration(&tick);
        });
        if k % 20 == 0 {
            // A late iteration: the next wait decomposes a stall.
            let t = Instant::now();
            while t.elapsed() < Duration::from_micros(700) {
                std::hint::spin_loop();
            }
        }
    }
    assert!(timer.stalls.count >= 10, "{:?}", timer.stalls);
    assert_eq!(
        total, 0,
        "300 waits with {} stalls allocated {total} times",
        timer.stalls.count
    );
}
