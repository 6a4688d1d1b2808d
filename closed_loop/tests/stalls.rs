//! The live loop's stalls, offline: the whole control loop is not scheduled for 5–30 ms
//! (a busy 2-core machine, a paused virtual machine), at random times about twice a
//! second, while the plant moves on under the last torque (`Disturbance::Stall`). What the
//! live loop measured (issue 16): joint-state gaps of 5–26 ms, and after each the torque
//! at its 200 N m limit for up to 0.5 s, tracking 3–50× worse than offline.
//!
//! Invariant (docs/paper-notes.md L11): with the control period's rule that a state is
//! stepped once and compared with the reference at its own time (`ControlCore`, timer
//! trigger), the default FARC rides through such stalls: no period at the torque limit
//! beyond what the run without stalls has, and tracking within 1.5 mm of it (the arm runs
//! open loop through each stall), on the ground, in orbit and through the switch, for
//! three seeds. With the rule it replaced (re-stepping the last state at each tick's time)
//! the same runs spend 58-145 periods at the limit: measured in L11, so the test can fail.
//!
//! Cost (release, 2026-12-20): ~10 s of test time on 2 cores.

use std::thread;

use closed_loop::cases::Named;
use closed_loop::runner::{Disturbance, Scenario, Schedule};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod common;
use common::{LIMIT, run_spec_windows};

/// Stalls from 1 s to `end`: gaps exponential with mean 0.5 s, lengths uniform in
/// [5, 30] ms (seeded).
fn random_stalls(seed: u64, end: f64) -> Vec<Disturbance> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    let mut t = 1.0;
    loop {
        t += -0.5 * (1.0 - rng.random::<f64>()).ln();
        let duration = rng.random_range(0.005..=0.030);
        if t + duration >= end {
            return out;
        }
        out.push(Disturbance::Stall { from: t, duration });
        t += duration;
    }
}

/// (task RMS [m], periods at the limit) over [1, duration) of the default FARC.
fn measure(schedule: Schedule, duration: f64, stalls: Vec<Disturbance>) -> (f64, usize) {
    let mut sc = Scenario::paper(schedule);
    sc.duration = duration;
    sc.disturbances = stalls;
    let (_, w) = run_spec_windows(&sc, &Named::Farc.spec(Some(LIMIT)), &[(1.0, duration)]);
    (w[0].task_rms(), w[0].saturated)
}

#[test]
fn farc_rides_through_random_loop_stalls_without_saturating_on_ground_in_orbit_and_through_the_switch()
 {
    let duration = 20.0;
    let cases = [
        ("ground", Schedule::Ground),
        ("orbit", Schedule::Space),
        ("switch", Schedule::GroundThenSpace { switch_at: 10.0 }),
    ];
    let handles: Vec<_> = cases
        .into_iter()
        .flat_map(|(name, schedule)| {
            (1..=3u64).map(move |seed| {
                thread::spawn(move || {
                    let stalls = random_stalls(seed, duration);
                    let n = stalls.len();
                    let calm = measure(schedule, duration, Vec::new());
                    let stalled = measure(schedule, duration, stalls);
                    (name, seed, n, calm, stalled)
                })
            })
        })
        .collect();
    let mut failures = Vec::new();
    for h in handles {
        let (name, seed, n, calm, stalled) = h.join().unwrap();
        let line = format!(
            "{name} seed {seed} ({n} stalls): task RMS {:.3} mm (calm {:.3} mm), {} periods at the limit (calm {})",
            stalled.0 * 1e3,
            calm.0 * 1e3,
            stalled.1,
            calm.1
        );
        println!("{line}");
        // The arm runs open loop through each stall (up to 30 ms under the last torque):
        // that costs ~0.5-1 mm of tracking whatever the law does, hence the absolute part.
        if stalled.1 > calm.1 || stalled.0 > calm.0 + 1.5e-3 {
            failures.push(line);
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
