//! The write path keeps nothing per message: 100 000 `/diagnostics` messages of ~2 KiB
//! through our diagnostics writer (reliable, keep last 10) to a matched reliable reader,
//! over real DDS on 127.0.0.1 (domain 81, alone in this test binary so that the heap
//! figures are its own).
//!
//! Why: heaptrack attributed a growing share of the controller's live heap to the CDR
//! serialization of `/diagnostics` (docs/benchmarks/2026-12-16-memory-after-the-fixes.md). That was the
//! writer's history of 10 messages, whose buffers had grown by doubling; this test bounds
//! what a message can leave behind: after a warm-up, the heap in use may grow by less than
//! 8 bytes per message written. A leak of even the smallest heap block per message would be
//! 32 (glibc's minimum chunk). The heap also toggles by ~256 KiB (a RustDDS buffer that
//! comes and goes, seen for several rounds at a time): up to 3.3 B per message here, hence
//! the margin, and the lower of two rounds at each end.

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use common::{heap_in_use, node};
use msgs::topics::{self, DiagnosticsTopic, Topic};
use msgs::{DiagnosticArray, KeyValue};
use ros_node::topic::{publisher, subscription};

const DOMAIN: u16 = 81;
/// Messages per round; rounds after the warm-up are measured.
const PER_ROUND: usize = 20_000;
const WARMUP_ROUNDS: usize = 1;
const MEASURED_ROUNDS: usize = 6;

/// ~2 KiB: 30 key/value pairs, values of changing length (as counters grow digits).
fn message(seq: usize) -> DiagnosticArray {
    common::diagnostics(
        "write_heap: test",
        (0..30)
            .map(|i| {
                KeyValue::new(
                    format!("key_{i:02}_with_some_length"),
                    (seq * i).to_string(),
                )
            })
            .collect(),
    )
}

#[test]
fn writing_leaves_nothing_per_message_in_the_heap() {
    let (ctx_w, ctx_r) = (common::context(DOMAIN), common::context(DOMAIN));
    let mut writer_node = node(&ctx_w, "write_heap_writer");
    let mut reader_node = node(&ctx_r, "write_heap_reader");
    let name = DiagnosticsTopic::NAME;
    let pub_ = publisher::<DiagnosticsTopic>(&mut writer_node, name, false).unwrap();
    let sub = subscription::<DiagnosticsTopic>(&mut reader_node, name, topics::ROS_DEFAULT_READER)
        .unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let received = Arc::new(AtomicUsize::new(0));
    let reader = {
        let (stop, received) = (stop.clone(), received.clone());
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                match sub.take() {
                    Ok(Some(_)) => {
                        received.fetch_add(1, Ordering::Relaxed);
                    }
                    _ => std::thread::sleep(Duration::from_micros(200)),
                }
            }
        })
    };
    let matched_by = Instant::now() + Duration::from_secs(20);
    while received.load(Ordering::Relaxed) == 0 {
        assert!(
            Instant::now() < matched_by,
            "reader did not match within 20 s"
        );
        pub_.publish(message(0)).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }

    let mut heap = Vec::new();
    let mut seq = 0;
    for _ in 0..WARMUP_ROUNDS + MEASURED_ROUNDS {
        for _ in 0..PER_ROUND {
            seq += 1;
            // A full send window (reliable, the reader behind) is not an error here.
            let _ = pub_.publish(message(seq));
            if seq % 100 == 0 {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        // Past a HEARTBEAT/ACKNACK round (100 ms) and the cache-cleaning point.
        std::thread::sleep(Duration::from_millis(500));
        heap.push(heap_in_use());
    }
    stop.store(true, Ordering::Relaxed);
    reader.join().unwrap();

    // The lower of the first two measured rounds against the lower of the last two: about
    // four rounds of messages between them.
    let m = &heap[WARMUP_ROUNDS..];
    let (start, end) = (m[0].min(m[1]), m[m.len() - 2].min(m[m.len() - 1]));
    let between = (MEASURED_ROUNDS - 2) * PER_ROUND;
    let grown = end - start;
    let per_message = grown as f64 / between as f64;
    eprintln!(
        "heap in use after each round of {PER_ROUND}: {:?} KiB; {grown:+} B over {} messages \
         ({per_message:+.3} B per message); the reader received {}",
        heap.iter().map(|h| h / 1024).collect::<Vec<_>>(),
        between,
        received.load(Ordering::Relaxed)
    );
    assert!(
        received.load(Ordering::Relaxed) > PER_ROUND,
        "the reader kept up with too little to be a test"
    );
    assert!(
        per_message < 8.0,
        "the heap grew by {per_message:.2} B per message written ({grown} B over {between} messages)"
    );
}
