//! The default FARC variant is bounded by construction and recovers from what the live
//! loop meets (issue 14; the argument is in `docs/paper-notes.md`, "Bounded by
//! construction", Eqs. B1–B9).
//!
//! Invariants checked, on the offline closed loop (Table 1 arm, Table 2 circle, 1 kHz,
//! the study's measurement noise σ_q = 1e-4 rad, σ_q̇ = 1e-3 rad/s, 200 N·m limit):
//! - every adaptive state stays in the compact set of Eq. (B9): each `theta_u` component
//!   in `[-theta_u_box, theta_u_box]`, each `theta_w` component in `[-theta_w_box,
//!   theta_w_box]`, every `eps_hat` in `[0, eps_hat_max]`, `delta` in `[delta_min, delta0]`;
//! - nothing ratchets: the adaptive norms of the last ten minutes are no larger than those
//!   of an earlier ten minutes of the same model, and `delta` stays far above its floor;
//! - after a disturbance (a 50 ms gap in the state stream, a burst of wildly wrong
//!   states, a controller restart, a start onto a moving arm) the torque is off its limit
//!   within 2 s and the tracking error is back to that of the undisturbed run.
//!
//! Cost (release, this 2-core machine under the other session's load, measured 2026-12-17):
//! the whole file ~30 s wall, ~60 s CPU — the hour-long runs ~20 s of CPU each (three
//! parallel threads), the ratchet contrast ~5 s, the recovery cases ~10 s together, the
//! moving-start contrast < 1 s.

use std::thread;

use closed_loop::cases::{DisturbanceCase, Named};
use closed_loop::runner::{RunSummary, Scenario, Schedule};
use farc_controller::{AdaptiveNorms, FarcParams};

mod common;
use common::{LIMIT, Window, noise, run_spec_windows};

fn run_windows(sc: &Scenario, named: Named, windows: &[(f64, f64)]) -> (RunSummary, Vec<Window>) {
    run_spec_windows(sc, &named.spec(Some(LIMIT)), windows)
}

/// The compact set of Eq. (B9) for the default parameters.
fn assert_in_compact_set(label: &str, p: &AdaptiveNorms) {
    let f = FarcParams::paper(2);
    let rb = &f.robustness;
    assert!(p.theta_u_max <= rb.theta_u_box, "{label}: theta_u {p:?}");
    assert!(p.theta_w_max <= rb.theta_w_box, "{label}: theta_w {p:?}");
    assert!(p.eps_hat_max <= rb.eps_hat_max, "{label}: eps_hat {p:?}");
    assert!(
        p.delta >= rb.delta_min && p.delta <= f.delta0,
        "{label}: delta {p:?}"
    );
}

/// Invariant: one simulated hour with the study's noise — ground, orbit, and ground ↔
/// orbit every 10 minutes, one seed each — never diverges, never reaches the torque limit
/// (peak < 200 N·m), keeps every adaptive state in the compact set of Eq. (B9), and does
/// not ratchet: the peaks of ‖θ_u‖, ‖θ_w‖ and ε̂ over the last 10 minutes are at most 10 %
/// (plus 1 % of the set's bound) above those over minutes 10–20 (the same model: for the alternating run both windows
/// are orbit phases), δ stays above half of δ0, and the last 10 minutes track as the
/// paper's case does (RMS < 2 mm ground, < 0.3 mm orbit).
#[test]
fn default_farc_stays_bounded_for_an_hour_under_noise_without_ratchet() {
    let cases = [
        (
            Schedule::Ground,
            11u64,
            (600.0, 1200.0),
            (3000.0, 3600.0),
            2e-3,
        ),
        (
            Schedule::Space,
            12,
            (600.0, 1200.0),
            (3000.0, 3600.0),
            0.3e-3,
        ),
        // Alternating: [0,10) ground, [10,20) orbit, ... [50,60) orbit min. Each ground
        // phase starts from a different base attitude (the base turns in orbit and is
        // clamped where it is), so its estimates differ from phase to phase; what must
        // not happen is that they pile up: the last ground phase's peaks against the last
        // 10 s of the following orbit phase (checked below: what ground taught has leaked
        // away, so nothing carries over).
        (
            Schedule::Alternating { period: 600.0 },
            13,
            (2400.0, 3000.0),
            (3590.0, 3600.0),
            0.3e-3,
        ),
    ];
    let handles: Vec<_> = cases
        .into_iter()
        .map(|(schedule, seed, early, late, rms_max)| {
            thread::spawn(move || {
                let mut sc = Scenario::paper(schedule);
                sc.duration = 3600.0;
                sc.noise = noise(seed, 1.0);
                let (s, w) = run_windows(&sc, Named::Farc, &[(0.0, 3600.0), early, late]);
                (schedule, seed, rms_max, s, w)
            })
        })
        .collect();
    for h in handles {
        let (schedule, seed, rms_max, s, w) = h.join().unwrap();
        let label = format!("{} seed {seed}", schedule.name());
        assert!(s.diverged.is_none(), "{label}: {:?}", s.diverged);
        assert_eq!(s.periods, 3_600_000, "{label}");
        assert!(
            s.tau_peak.iter().all(|t| *t < LIMIT),
            "{label}: {:?}",
            s.tau_peak
        );
        assert_in_compact_set(&label, &s.adaptive_peak);
        let (early, late) = (&w[1].peak, &w[2].peak);
        // Slack: 10 % plus 1 % of the set's smallest bound (eps_hat_max = 1, theta_w_box =
        // 10): in orbit eps_hat is ~1e-6 (the dead zone is rarely left), and its noise is
        // no ratchet.
        let rb = FarcParams::paper(2).robustness;
        let alternating = matches!(schedule, Schedule::Alternating { .. });
        // Alternating: of theta_u and eps_hat (gravity's share) less than 10 % of the
        // ground phase's peak is left at the end of the orbit phase; theta_w (adapted on
        // both models) does not grow (+ slack).
        let forget = if alternating { 0.1 } else { 1.1 };
        for (name, a, b, slack, growth) in [
            (
                "theta_u",
                early.theta_u_norm,
                late.theta_u_norm,
                0.01 * rb.theta_w_box,
                forget,
            ),
            (
                "theta_w",
                early.theta_w_norm,
                late.theta_w_norm,
                0.01 * rb.theta_w_box,
                1.1,
            ),
            (
                "eps_hat",
                early.eps_hat_max,
                late.eps_hat_max,
                0.01 * rb.eps_hat_max,
                forget,
            ),
        ] {
            assert!(
                b <= growth * a + slack,
                "{label}: {name} grows: {a} in window {:?}, {b} in {:?}",
                (w[1].from, w[1].to),
                (w[2].from, w[2].to),
            );
        }
        assert!(late.delta > 0.5, "{label}: delta fell to {}", late.delta);
        assert!(
            w[2].task_rms() < rms_max,
            "{label}: last 10 min task RMS {}",
            w[2].task_rms()
        );
    }
}

/// Contrast (the invariant above can fail): the variant bounded only by clips (the
/// default before issue 14) ratchets under the same noise within 15 simulated minutes:
/// δ sits on its floor and ‖θ_u‖ keeps growing (its peak over the last minute is more
/// than 1.5× that of minute 5).
#[test]
fn clipped_variant_ratchets_under_the_same_noise() {
    let mut sc = Scenario::paper(Schedule::Ground);
    sc.duration = 900.0;
    sc.noise = noise(11, 1.0);
    let (s, w) = run_windows(&sc, Named::FarcClipped, &[(240.0, 300.0), (840.0, 900.0)]);
    assert!(s.diverged.is_none());
    assert!(w[1].peak.delta <= 1e-3 + 1e-12, "{:?}", w[1].peak);
    assert!(
        w[1].peak.theta_u_norm > 1.5 * w[0].peak.theta_u_norm,
        "{:?} vs {:?}",
        w[0].peak,
        w[1].peak
    );
}

/// One disturbance case: the run with it and the same run without, compared over the
/// window [t_d + 2, t_d + 6] s.
fn recovery(schedule: Schedule, seed: u64, what: DisturbanceCase) {
    let t_d = 21.3; // not a multiple of the circle's 4 s period
    let mut sc = Scenario::paper(schedule);
    sc.duration = t_d + 6.0;
    sc.noise = noise(seed, 1.0);
    let undisturbed = sc.clone();
    let from = what.apply(&mut sc, t_d);
    let label = format!("{}, {} seed {seed}", what.name(), schedule.name());
    let after = (from + 2.0, from + 6.0);
    let (s, w) = run_windows(&sc, Named::Farc, &[after, (from, from + 2.0)]);
    let (s0, w0) = run_windows(&undisturbed, Named::Farc, &[after, (from, from + 2.0)]);
    assert!(s.diverged.is_none() && s0.diverged.is_none(), "{label}");
    // The disturbance did hit: the torque reached its limit right after it, or (a gap,
    // which the control period holds rather than re-stepping against a moving reference:
    // docs/paper-notes.md L11) the tracking error rose.
    assert!(
        w[1].saturated > 0 || w[1].task_rms() > 1.05 * w0[1].task_rms(),
        "{label}: the disturbance had no effect"
    );
    assert_eq!(
        w[0].saturated, 0,
        "{label}: torque still at its limit after 2 s"
    );
    let (rms, rms0) = (w[0].task_rms(), w0[0].task_rms());
    // Tolerance: 20 % plus 0.05 mm, half the tip's measurement noise (σ_q = 1e-4 rad on
    // ~1 m links): differences below it are not resolvable by the sensor. (In orbit the
    // undisturbed RMS is ~0.04 mm, so the absolute part dominates there.)
    assert!(
        rms <= 1.2 * rms0 + 0.05e-3,
        "{label}: task RMS {rms} after 2 s, undisturbed {rms0}"
    );
    assert_in_compact_set(&label, &s.adaptive_peak);
    // No ratchet: delta is back far above its floor, the robust gains far below their
    // bound, in the window after recovery.
    let f = FarcParams::paper(2);
    assert!(w[0].peak.delta > 0.5 * f.delta0, "{label}: {:?}", w[0].peak);
    assert!(
        w[0].peak.eps_hat_max < 0.5 * f.robustness.eps_hat_max,
        "{label}: {:?}",
        w[0].peak
    );
}

/// Invariant: after each disturbance of the live loop, on both models and two seeds,
/// within 2 s the torque is never at its limit again, tracking is within 20 % (+ 0.05 mm,
/// half the tip's measurement noise) of the undisturbed run's RMS over [2, 6] s after the
/// disturbance, δ is above half of δ0 and the ε̂ below half of their bound.
#[test]
fn default_farc_recovers_within_two_seconds_from_live_loop_disturbances() {
    let mut handles = Vec::new();
    for what in DisturbanceCase::ALL {
        handles.push(thread::spawn(move || {
            for schedule in [Schedule::Ground, Schedule::Space] {
                for seed in [1, 2] {
                    recovery(schedule, seed, what);
                }
            }
        }));
    }
    for h in handles {
        h.join().unwrap();
    }
}

/// Contrast (the recovery invariant can fail): the variant bounded only by clips, started
/// onto the same moving arm, ends with δ on its floor and ε̂ on their clip and chatters at
/// the torque limit in most periods of [2, 6] s (measured: ~93 % ground, ~99 % orbit).
#[test]
fn clipped_variant_stays_at_the_torque_limit_after_a_moving_start() {
    for schedule in [Schedule::Ground, Schedule::Space] {
        let mut sc = Scenario::paper(schedule);
        sc.duration = 6.0;
        sc.noise = noise(1, 1.0);
        sc.initial_state = Some((vec![0.0, 1.0], vec![2.0, -2.0]));
        let (s, w) = run_windows(&sc, Named::FarcClipped, &[(2.0, 6.0)]);
        assert!(s.diverged.is_none());
        let frac = w[0].saturated as f64 / w[0].samples as f64;
        assert!(frac > 0.5, "{schedule:?}: at the limit {frac}");
        assert!(w[0].peak.delta <= 1e-3 + 1e-12, "{:?}", w[0].peak);
    }
}

/// Invariant on trajectories the parameters were not chosen for (docs/results.md §12): a
/// joint-space figure-eight and a waypoint spline sweeping q1 over 1.8 rad, with the study's
/// noise and the 200 N·m limit, two seeds: the default never diverges, stays in its compact
/// set and tracks (< 3 mm RMS ground, < 0.3 mm orbit, over [2, 10] s).
#[test]
fn default_farc_stays_bounded_and_tracks_other_trajectories() {
    let (eight, waypoints) = (
        closed_loop::cases::figure_eight(),
        closed_loop::cases::waypoints(),
    );
    for (name, tr) in [("figure-eight", eight), ("waypoints", waypoints)] {
        for (schedule, bound) in [(Schedule::Ground, 3e-3), (Schedule::Space, 0.3e-3)] {
            for seed in [1, 2] {
                let mut sc = Scenario::paper(schedule);
                sc.trajectory = tr.clone();
                sc.noise = noise(seed, 1.0);
                let (s, w) = run_windows(&sc, Named::Farc, &[(2.0, 10.0)]);
                let label = format!("{name} {} seed {seed}", schedule.name());
                assert!(s.diverged.is_none(), "{label}: {:?}", s.diverged);
                assert_in_compact_set(&label, &s.adaptive_peak);
                assert!(w[0].task_rms() < bound, "{label}: {}", w[0].task_rms());
            }
        }
    }
}
