//! What our reliable writers keep in memory while a reliable and a best-effort reader both
//! read them, over real DDS on 127.0.0.1 (domain 80, alone in this test binary so that its
//! heap figures are its own).
//!
//! That mix is the normal case here: our own readers are best effort
//! (`msgs::topics::LATEST_READER`, `MONITOR_READER`) and rclpy's default readers and
//! `ros2 topic echo` are reliable. RustDDS 0.15.1 counted the best-effort reader, which never
//! acknowledges, in its writer's "acknowledged by all" point, so the writer kept every sample
//! up to 8192 (32 MB of `/diagnostics`, 2.3 hours at 1 Hz). `vendor/rustdds` fixes it (see
//! `vendor/README.md`); this test fails without the fix: about 2000 samples of 4 KiB stay in
//! the heap instead of the History depth of 10.

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use common::{heap_in_use, node};
use msgs::topics::{self, DiagnosticsTopic, Reliability, Topic};
use msgs::{DiagnosticArray, KeyValue};
use ros_node::topic::{publisher, subscription};

const DOMAIN: u16 = 80;
/// Samples written after both readers matched.
const SAMPLES: usize = 2000;

/// A `/diagnostics` message of about 4 KiB (60 key/value pairs), like the controller's.
fn message(seq: usize) -> DiagnosticArray {
    common::diagnostics(
        "retention: test",
        (0..60)
            .map(|i| KeyValue::new(format!("key_{i:02}_with_some_length"), format!("{seq:>40}")))
            .collect(),
    )
}

/// Takes samples from `sub` on a thread until `stop`; counts them and remembers whether the
/// last one written (`seq == SAMPLES`) arrived.
fn reader(
    sub: ros2_client::Subscription<DiagnosticArray>,
    stop: Arc<AtomicBool>,
) -> (
    Arc<AtomicUsize>,
    Arc<AtomicBool>,
    std::thread::JoinHandle<()>,
) {
    let count = Arc::new(AtomicUsize::new(0));
    let got_last = Arc::new(AtomicBool::new(false));
    let (c, l) = (count.clone(), got_last.clone());
    let h = std::thread::spawn(move || {
        while !stop.load(Ordering::Relaxed) {
            match sub.take() {
                Ok(Some((m, _))) => {
                    c.fetch_add(1, Ordering::Relaxed);
                    let seq: usize = m.status[0].values[0].value.trim().parse().unwrap();
                    if seq == SAMPLES {
                        l.store(true, Ordering::Relaxed);
                    }
                }
                _ => std::thread::sleep(Duration::from_micros(200)),
            }
        }
    });
    (count, got_last, h)
}

#[test]
fn reliable_writer_keeps_its_depth_with_a_reliable_and_a_best_effort_reader() {
    let (ctx_w, ctx_r, ctx_b) = (
        common::context(DOMAIN),
        common::context(DOMAIN),
        common::context(DOMAIN),
    );
    let mut writer_node = node(&ctx_w, "retention_writer");
    let mut reliable_node = node(&ctx_r, "retention_reliable");
    let mut best_effort_node = node(&ctx_b, "retention_best_effort");
    let name = DiagnosticsTopic::NAME;
    // Our diagnostics writer's QoS: reliable, volatile, keep last 10.
    let pub_ = publisher::<DiagnosticsTopic>(&mut writer_node, name, false).unwrap();
    let rel =
        subscription::<DiagnosticsTopic>(&mut reliable_node, name, topics::ROS_DEFAULT_READER)
            .unwrap();
    let be =
        subscription::<DiagnosticsTopic>(&mut best_effort_node, name, DiagnosticsTopic::READER_QOS)
            .unwrap();
    assert_eq!(
        DiagnosticsTopic::READER_QOS.reliability,
        Reliability::BestEffort
    );

    let stop = Arc::new(AtomicBool::new(false));
    let (rel_count, rel_last, rel_thread) = reader(rel, stop.clone());
    let (be_count, _, be_thread) = reader(be, stop.clone());

    // Until both readers have matched and received something.
    let matched_by = Instant::now() + Duration::from_secs(20);
    while rel_count.load(Ordering::Relaxed) == 0 || be_count.load(Ordering::Relaxed) == 0 {
        assert!(
            Instant::now() < matched_by,
            "readers did not match within 20 s"
        );
        pub_.publish(message(0)).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    // Let discovery and the first acknowledgements settle before the baseline.
    std::thread::sleep(Duration::from_millis(500));
    let before = heap_in_use();

    for seq in 1..=SAMPLES {
        pub_.publish(message(seq)).unwrap();
        std::thread::sleep(Duration::from_micros(500));
    }
    // Time for the last HEARTBEAT/ACKNACK rounds (heartbeat period 100 ms).
    let acked_by = Instant::now() + Duration::from_secs(10);
    while !rel_last.load(Ordering::Relaxed) && Instant::now() < acked_by {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1000));
    let after = heap_in_use();
    stop.store(true, Ordering::Relaxed);
    rel_thread.join().unwrap();
    be_thread.join().unwrap();

    let grown_kib = (after - before) / 1024;
    let (r, b) = (
        rel_count.load(Ordering::Relaxed),
        be_count.load(Ordering::Relaxed),
    );
    eprintln!(
        "heap in use {} -> {} KiB ({grown_kib:+} KiB) over {SAMPLES} samples of ~4 KiB; \
         received: reliable {r}, best effort {b}",
        before / 1024,
        after / 1024
    );
    assert!(
        rel_last.load(Ordering::Relaxed),
        "the reliable reader got the last sample"
    );
    assert!(b > 0);
    // Kept: the writer's 10 + each reader's cache (at most 64 samples) ≈ 0.6 MiB. The fault
    // kept all 2000 (≈ 8 MiB and more).
    assert!(
        grown_kib < 2048,
        "heap grew by {grown_kib} KiB over {SAMPLES} samples: the writer keeps acknowledged samples"
    );
}
