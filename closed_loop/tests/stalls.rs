//! The live loop's stalls, offline: the whole control loop is not scheduled for 5–30 ms
//! (a busy 2-core machine, a paused virtual machine), at random times about twice a
//! second, while the plant moves on under the last torque (`Disturbance::Stall`). What the
//! live loop measured (issue 16): joint-state gaps of 5–26 ms, and after each the torque
//! at its 200 N m limit for up to 0.5 s, tracking 3–50× worse than offline.
//!
//! Invariant (docs/paper-notes.md L11): with the control period's rule that a state is
//! stepped once and compared with the reference at its own time (`ControlCore`, timer
//! trigger), the default FARC rides through such stalls: no period at the torque limit
//! beyond what the run without stalls has, and tracking within 3 mm of it (the arm runs
//! open loop through each stall), over 30 s with four seeds each on the paper's circle
//! (ground, orbit, through the switch), the figure-eight on the ground and the 3-link arm
//! in orbit. With the rule it replaced (re-stepping the last state at each tick's time) the
//! same runs spend 111-405 periods at the limit on the 2-link arm and ~80 % of the run on
//! the 3-link one: measured in L11, so the test can fail. Not covered, because it fails:
//! the 3-link arm on the ground (L11).
//!
//! Late delivery (`Disturbance::Late`): the loop runs on while the states arrive 2-15 ms
//! late in bursts of 5-50 ms (the live trace saw states 5-16 ms old at receipt). With the
//! control period's stamp-age rule (`farc_controller::period::StampAge`, L11) the default
//! FARC compares each late state with the reference at its stamp's time and rides through
//! on the same cases; with the stamps hidden (the receipt-time rule it replaced) the same
//! bursts put it at the limit for 528-1083 periods per 30 s on the 2-link arm, which the
//! test checks too, so it can fail both ways.
//!
//! Cost (release, 2026-12-20): ~10 s of test time on 2 cores (under load), ~20 s more for
//! the late-delivery test.

use std::thread;

use closed_loop::cases::{Named, figure_eight, trajectory_for};
use closed_loop::runner::{ControllerSpec, Disturbance, Scenario, Schedule};
use plant_sim::ArmParams;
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

/// Bursts of late delivery from 1 s to `end`, at the times of [`random_stalls`]'s draws
/// (gaps exponential with mean 0.5 s): for 5-50 ms each, every state arrives 2-15 ms late
/// (seeded). The live trace of 2026-12-20 saw states 5-16 ms old at receipt.
fn random_late(seed: u64, end: f64) -> Vec<Disturbance> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    let mut t = 1.0;
    loop {
        t += -0.5 * (1.0 - rng.random::<f64>()).ln();
        let duration = rng.random_range(0.005..=0.050);
        let latency = rng.random_range(0.002..=0.015);
        if t + duration >= end {
            return out;
        }
        out.push(Disturbance::Late {
            from: t,
            duration,
            latency,
        });
        t += duration;
    }
}

/// A case: its scenario (without stalls) and the default FARC sized for its arm.
fn case(name: &str, duration: f64) -> (Scenario, ControllerSpec) {
    let mut sc = match name {
        "circle, ground" | "figure-eight, ground" | "3-link, ground" => {
            Scenario::paper(Schedule::Ground)
        }
        "circle, orbit" | "3-link, orbit" => Scenario::paper(Schedule::Space),
        "circle, switch" => Scenario::paper(Schedule::GroundThenSpace {
            switch_at: duration / 2.0,
        }),
        other => unreachable!("no case {other}"),
    };
    sc.duration = duration;
    if name.starts_with("figure-eight") {
        sc.trajectory = figure_eight();
    }
    if name.starts_with("3-link") {
        sc.arm =
            ArmParams::from_toml_str(include_str!("../../plant_sim/config/three_link_arm.toml"))
                .expect("the example arm file is valid");
        sc.trajectory = trajectory_for(3);
        sc.initial_error = vec![0.0; 3];
    }
    let spec = Named::Farc.spec_for(Some(LIMIT), &sc.arm);
    (sc, spec)
}

/// (task RMS \[m\], periods at the limit) over [1, duration) of the default FARC.
fn measure(sc: &Scenario, spec: &ControllerSpec, stalls: Vec<Disturbance>) -> (f64, usize) {
    let mut sc = sc.clone();
    sc.disturbances = stalls;
    let (_, w) = run_spec_windows(&sc, spec, &[(1.0, sc.duration)]);
    (w[0].task_rms(), w[0].saturated)
}

/// The cases both tests cover. "3-link, ground" is not here: after stalls 2 of the 4 seeds
/// chatter at the limit for 21-26 % of the run, after late bursts 3 of 4 (docs/paper-notes.md
/// L11, an open problem).
const CASES: [&str; 5] = [
    "circle, ground",
    "circle, orbit",
    "circle, switch",
    "figure-eight, ground",
    "3-link, orbit",
];

/// `run(scenario, spec, seed)` for seeds 1-4 of every case in [`CASES`], one thread per
/// case, with the case's run without disturbances: `(name, seed, calm, result)`.
fn over_cases_and_seeds<R: Send + 'static>(
    duration: f64,
    run: fn(&Scenario, &ControllerSpec, u64) -> R,
) -> Vec<(&'static str, u64, (f64, usize), R)> {
    let handles: Vec<_> = CASES
        .into_iter()
        .map(|name| {
            thread::spawn(move || {
                let (sc, spec) = case(name, duration);
                let calm = measure(&sc, &spec, Vec::new());
                (1..=4u64)
                    .map(|seed| (name, seed, calm, run(&sc, &spec, seed)))
                    .collect::<Vec<_>>()
            })
        })
        .collect();
    handles
        .into_iter()
        .flat_map(|h| h.join().expect("a run panicked"))
        .collect()
}

#[test]
fn farc_rides_through_random_loop_stalls_without_saturating_on_two_trajectories_and_two_arms() {
    let duration = 30.0;
    let runs = over_cases_and_seeds(duration, |sc, spec, seed| {
        let stalls = random_stalls(seed, sc.duration);
        (stalls.len(), measure(sc, spec, stalls))
    });
    let mut failures = Vec::new();
    for (name, seed, calm, (n, stalled)) in runs {
        let line = format!(
            "{name} seed {seed} ({n} stalls): task RMS {:.3} mm (calm {:.3} mm), {} periods at the limit (calm {})",
            stalled.0 * 1e3,
            calm.0 * 1e3,
            stalled.1,
            calm.1
        );
        println!("{line}");
        // The arm runs open loop through each stall (up to 30 ms under the last torque):
        // that costs 0.3-1 mm of tracking on the 2-link arm, 2.1-2.4 mm on the 3-link one in
        // orbit, whatever the law does; more than 3 mm would be a loop that did not recover.
        if stalled.1 > calm.1 || stalled.0 > calm.0 + 3e-3 {
            failures.push(line);
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn farc_rides_through_bursts_of_late_states_by_their_stamps_and_saturates_without_them() {
    let duration = 30.0;
    let runs = over_cases_and_seeds(duration, |sc, spec, seed| {
        let late = random_late(seed, sc.duration);
        let stamped = measure(sc, spec, late.clone());
        let mut unstamped_sc = sc.clone();
        unstamped_sc.stamped_states = false;
        (stamped, measure(&unstamped_sc, spec, late))
    });
    let mut failures = Vec::new();
    for (name, seed, calm, (stamped, unstamped)) in runs {
        let line = format!(
            "{name} seed {seed}: task RMS {:.3} mm (calm {:.3} mm, stamps hidden {:.3} mm), {} periods at the limit (calm {}, stamps hidden {})",
            stamped.0 * 1e3,
            calm.0 * 1e3,
            unstamped.0 * 1e3,
            stamped.1,
            calm.1,
            unstamped.1
        );
        println!("{line}");
        // Each late state is compared with the reference at its stamp's time; what remains
        // is the feedback acting on older states (measured: +0.2-1.8 mm).
        if stamped.1 > calm.1 || stamped.0 > calm.0 + 3e-3 {
            failures.push(line.clone());
        }
        // The bursts are what the test says: with the stamps hidden (the receipt-time
        // rule) the same late states saturate the default law (measured: 528-1083 periods
        // per run on the 2-link arm, ~75 % of the run on the 3-link one).
        if unstamped.1 < 100 {
            failures.push(format!("{line}: the bursts did not reach the law"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
