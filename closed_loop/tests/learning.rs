//! The learning variant `farc-learning` (issue 14 B; `docs/paper-notes.md`, "The learning
//! variant", Eqs. L1–L9): its fuzzy model learns the arm's acceleration, the model (not
//! the feedback) carries the tracking, with a tenth of Table 2's stiffness; it survives a
//! 5 ms delay and ten times the study's noise, stays bounded for an hour, and recovers
//! from what the live loop meets.
//!
//! "Prediction error" is measured against the truth the plant knows: the RMS over a
//! window of `|U_hat(x) + W_hat(x) tau - qdd|` over that of `|qdd|`, with `qdd = U + W tau`
//! of Eq. (8) at the plant's true state and the torque applied (`Row::analysis`).
//!
//! Cost (release, 2 cores, 2026-12-18, `time cargo test --release -p closed_loop --test
//! learning`): 1 min 56 s CPU, 70 s of test time.

use std::thread;

use closed_loop::cases::{DisturbanceCase, Named};
use closed_loop::runner::{ControllerSpec, Disturbance, Scenario, Schedule};
use farc_controller::law::LEARNING_W_MAX;
use farc_controller::{FarcParams, PdParams};

mod common;
use common::{LIMIT, Window, noise, run_spec_windows, windows_every};

fn learning() -> ControllerSpec {
    Named::FarcLearning.spec(Some(LIMIT))
}

fn scenario(schedule: Schedule, duration: f64, noise_scale: f64, seed: u64) -> Scenario {
    let mut sc = Scenario::paper(schedule);
    sc.duration = duration;
    sc.analyze_approximation = true;
    if noise_scale > 0.0 {
        sc.noise = noise(seed, noise_scale);
    }
    sc
}

/// Invariant (issue 14 C, learning): on the paper's circle, every 2 s window from 60 s of
/// learning on to 180 s has a relative prediction error <= 0.2: on the ground, in orbit,
/// and after a ground → orbit switch at 60 s (from 120 s on, measured against the orbit's
/// U, W). The untrained model (the first 2 s, and the 2 s after the switch) is at least
/// 3× worse: the test can fail.
#[test]
fn learning_variant_predicts_qdd_within_20_percent_from_60_s_on() {
    let cases = [
        ("ground", Schedule::Ground),
        ("orbit", Schedule::Space),
        ("switch", Schedule::GroundThenSpace { switch_at: 60.0 }),
    ];
    let handles: Vec<_> = cases
        .into_iter()
        .map(|(name, schedule)| {
            thread::spawn(move || {
                let sc = scenario(schedule, 180.0, 0.0, 0);
                let (first, learned) = match schedule {
                    Schedule::GroundThenSpace { switch_at } => {
                        ((switch_at, switch_at + 2.0), switch_at + 60.0)
                    }
                    _ => ((0.0, 2.0), 60.0),
                };
                let mut wins = vec![first];
                wins.extend(windows_every(learned, 180.0, 2.0));
                let (s, w) = run_spec_windows(&sc, &learning(), &wins);
                assert!(s.diverged.is_none(), "{name}: {:?}", s.diverged);
                let first = w[0].prediction_rel();
                let worst = w[1..]
                    .iter()
                    .map(Window::prediction_rel)
                    .fold(0.0, f64::max);
                eprintln!("{name}: first 2 s {first:.3}, worst 2 s window after 60 s {worst:.3}");
                assert!(
                    first > 3.0 * worst,
                    "{name}: the untrained model predicts ({first})"
                );
                assert!(worst <= 0.2, "{name}: prediction error {worst} after 60 s");
            })
        })
        .collect();
    for h in handles {
        h.join().unwrap();
    }
}

/// Invariant (issue 14 C, the model carries the tracking), with the study's noise: frozen
/// at 60 s, the learned model alone tracks over [80, 120] s within 20 % of the run that
/// keeps learning (the bar), while the same law with no learned model (frozen at
/// 0 s: `U_hat = 0`, `W_hat = w_init I`, the same feedback and integral action) is at least
/// 2.5× worse, and a PD with the same stiffness and damping (kp = beta Lambda = 2000
/// N·m/rad, kd = beta = 80 N·m·s/rad) at least 20× worse. Measured (seed 3, 2026-12-22):
/// ground 0.079 / 0.080 / 0.53 / 15.6 mm, orbit 0.019 / 0.019 / 0.060 / 0.58 mm.
#[test]
fn frozen_learned_model_tracks_within_20_percent_of_the_learning_one_and_no_model_does_not() {
    for schedule in [Schedule::Ground, Schedule::Space] {
        let sc = scenario(schedule, 120.0, 1.0, 3);
        let frozen_at = |at: f64| {
            let mut f = sc.clone();
            f.disturbances.push(Disturbance::FreezeAdaptation { at });
            f
        };
        let win = [(80.0, 120.0)];
        let (s, w) = run_spec_windows(&sc, &learning(), &win);
        let (sf, wf) = run_spec_windows(&frozen_at(60.0), &learning(), &win);
        let (s0, w0) = run_spec_windows(&frozen_at(0.0), &learning(), &win);
        let p = FarcParams::learning(2);
        let mut pd = PdParams::plain(p.beta * p.lambda[0], p.beta, 2);
        pd.torque_limit = vec![LIMIT; 2];
        let (sp, wp) = run_spec_windows(&sc, &ControllerSpec::Pd(pd), &win);
        for run in [&s, &sf, &s0, &sp] {
            assert!(run.diverged.is_none(), "{schedule:?}");
        }
        let (a, f) = (w[0].task_rms(), wf[0].task_rms());
        let (none, d) = (w0[0].task_rms(), wp[0].task_rms());
        eprintln!(
            "{schedule:?}: learning {a:.6} m, frozen {f:.6} m, no model {none:.6} m, PD {d:.6} m"
        );
        assert!(f <= 1.2 * a, "{schedule:?}: frozen {f} vs learning {a}");
        assert!(
            none >= 2.5 * f,
            "{schedule:?}: no model {none} vs frozen {f}"
        );
        assert!(d >= 20.0 * f, "{schedule:?}: PD {d} vs frozen {f}");
    }
}

/// Invariant (issue 14 C, lower gain): with the 200 N·m limit and the study's noise,
/// ground for 120 s then orbit: the effective stiffness never exceeds 2500 N·m/rad (10×
/// below Table 2's 25 000), the ground RMS over [60, 120] s is <= 1.3 mm and the orbit RMS
/// over [180, 240] s <= 0.1 mm; two seeds.
#[test]
fn learning_variant_tracks_with_a_tenth_of_the_stiffness_through_a_ground_to_orbit_switch() {
    let handles: Vec<_> = [1u64, 2]
        .into_iter()
        .map(|seed| {
            thread::spawn(move || {
                let sc = scenario(
                    Schedule::GroundThenSpace { switch_at: 120.0 },
                    240.0,
                    1.0,
                    seed,
                );
                let (s, w) = run_spec_windows(
                    &sc,
                    &learning(),
                    &[(0.0, 240.0), (60.0, 120.0), (180.0, 240.0)],
                );
                assert!(s.diverged.is_none(), "seed {seed}: {:?}", s.diverged);
                let (ground, orbit) = (w[1].task_rms(), w[2].task_rms());
                eprintln!(
                    "seed {seed}: stiffness max {:.0}, ground {ground:.6} m, orbit {orbit:.6} m",
                    w[0].stiffness_max
                );
                assert!(
                    w[0].stiffness_max <= 2500.0,
                    "seed {seed}: {}",
                    w[0].stiffness_max
                );
                assert!(w[0].stiffness_max >= 1900.0, "stiffness measured");
                assert!(ground <= 1.3e-3, "seed {seed}: ground {ground}");
                assert!(orbit <= 0.1e-3, "seed {seed}: orbit {orbit}");
            })
        })
        .collect();
    for h in handles {
        h.join().unwrap();
    }
}

/// Invariant (issue 14 C, margins): a 5 ms transport delay (5 periods) on both models,
/// and ten times the study's noise, are survived: no divergence, the torque off its limit
/// after the first 10 s, tracking bounded (the delay alone costs q̇·5 ms ≈ 2.5 mm of
/// lag on the circle: bound 4 mm; 10× noise: 1.3 mm ground, 0.3 mm orbit).
#[test]
fn learning_variant_survives_a_5_ms_delay_and_ten_times_the_noise_on_both_models() {
    let mut handles = Vec::new();
    for (schedule, bound_noise) in [(Schedule::Ground, 1.3e-3), (Schedule::Space, 0.3e-3)] {
        for (delay, noise_scale, bound) in [(5usize, 1.0, 4e-3), (0, 10.0, bound_noise)] {
            handles.push(thread::spawn(move || {
                let mut sc = scenario(schedule, 60.0, noise_scale, 4);
                sc.delay_periods = delay;
                let (s, w) = run_spec_windows(&sc, &learning(), &[(10.0, 60.0), (30.0, 60.0)]);
                let label = format!("{schedule:?} delay {delay} noise ×{noise_scale}");
                assert!(s.diverged.is_none(), "{label}: {:?}", s.diverged);
                assert_eq!(w[0].saturated, 0, "{label}: at the limit");
                eprintln!(
                    "{label}: {:.6} m, peak {:.1} N·m",
                    w[1].task_rms(),
                    w[0].tau_peak
                );
                assert!(w[1].task_rms() <= bound, "{label}: {}", w[1].task_rms());
            }));
        }
    }
    for h in handles {
        h.join().unwrap();
    }
}

/// Invariant (issue 14 C, boundedness): one simulated hour with the study's noise —
/// ground, orbit, and ground ↔ orbit every 10 minutes — never diverges, never reaches the
/// torque limit after the first minute, keeps `W_hat`'s rules inside their eigenvalue
/// bounds (so `theta_w` stays within `w_max` per entry) and `theta_u` inside its box,
/// does not ratchet (the last 10 minutes' peaks of ‖θ‖ and ε̂ at most 10 % above those of
/// minutes 30–40 of the same model), and tracks in the last 10 minutes (< 1.3 mm ground,
/// < 0.1 mm orbit, < 0.3 mm for the alternating run's orbit phase).
#[test]
fn learning_variant_stays_bounded_for_an_hour_under_noise_without_ratchet() {
    let cases = [
        (Schedule::Ground, 1.3e-3),
        (Schedule::Space, 0.1e-3),
        // Windows [30, 40) and [50, 60) min are both orbit phases; each opens with the
        // re-learning after a switch (bound on its RMS: 0.3 mm).
        (Schedule::Alternating { period: 600.0 }, 0.3e-3),
    ];
    let handles: Vec<_> = cases
        .into_iter()
        .map(|(schedule, bound)| {
            thread::spawn(move || {
                let mut sc = scenario(schedule, 3600.0, 1.0, 5);
                sc.analyze_approximation = false;
                let (s, w) = run_spec_windows(
                    &sc,
                    &learning(),
                    &[(60.0, 3600.0), (1800.0, 2400.0), (3000.0, 3600.0)],
                );
                let label = schedule.name();
                assert!(s.diverged.is_none(), "{label}: {:?}", s.diverged);
                assert_eq!(w[0].saturated, 0, "{label}: at the limit");
                let p = s.adaptive_peak;
                let box_u = FarcParams::learning(2).robustness.theta_u_box;
                assert!(p.theta_u_max <= box_u, "{label}: {p:?}");
                assert!(p.theta_w_max <= LEARNING_W_MAX, "{label}: {p:?}");
                let (mid, last) = (w[1].peak, w[2].peak);
                for (what, a, b) in [
                    ("theta_u", mid.theta_u_norm, last.theta_u_norm),
                    ("theta_w", mid.theta_w_norm, last.theta_w_norm),
                    ("eps_hat", mid.eps_hat_max, last.eps_hat_max),
                ] {
                    assert!(b <= 1.1 * a + 1e-3, "{label}: {what} grew from {a} to {b}");
                }
                eprintln!("{label}: last 10 min {:.6} m, peaks {p:?}", w[2].task_rms());
                assert!(w[2].task_rms() < bound, "{label}: {}", w[2].task_rms());
            })
        })
        .collect();
    for h in handles {
        h.join().unwrap();
    }
}

/// Invariant (issue 14 C, recovery), after 60 s of learning: a 50 ms gap in the state
/// stream, a burst of wild states, or a controller restart; on both models. Within 2 s the
/// torque is off its limit, and over [2, 10] s after it the tracking is within 20 %
/// (+ 0.05 mm, half the tip's measurement noise) of the undisturbed run — except after a
/// restart, which forgets the learned model: it is then compared with a fresh start (the
/// first 10 s of a run), which it must match as well.
#[test]
fn learning_variant_recovers_from_live_loop_disturbances_within_two_seconds() {
    let mut handles = Vec::new();
    for what in [
        DisturbanceCase::Gap,
        DisturbanceCase::Garbage,
        DisturbanceCase::Restart,
    ] {
        for schedule in [Schedule::Ground, Schedule::Space] {
            handles.push(thread::spawn(move || {
                let t_d = 61.3;
                let mut sc = scenario(schedule, t_d + 10.0, 1.0, 6);
                sc.analyze_approximation = false;
                let undisturbed = sc.clone();
                let from = what.apply(&mut sc, t_d);
                let label = format!("{} {}", what.name(), schedule.name());
                let after = (from + 2.0, from + 10.0);
                let (s, w) = run_spec_windows(&sc, &learning(), &[after, (from, from + 2.0)]);
                let reference = if what == DisturbanceCase::Restart {
                    // A fresh start over the same stretch of its own life: [2, 10] s.
                    (2.0, 10.0)
                } else {
                    after
                };
                let (s0, w0) = run_spec_windows(&undisturbed, &learning(), &[reference]);
                assert!(s.diverged.is_none() && s0.diverged.is_none(), "{label}");
                assert_eq!(w[0].saturated, 0, "{label}: at the limit after 2 s");
                let (r, r0) = (w[0].task_rms(), w0[0].task_rms());
                eprintln!(
                    "{label}: {r:.6} m after, reference {r0:.6} m, peak in the first 2 s {:.1}",
                    w[1].tau_peak
                );
                assert!(r <= 1.2 * r0 + 0.05e-3, "{label}: {r} vs {r0}");
            }));
        }
    }
    for h in handles {
        h.join().unwrap();
    }
}

/// Invariant: a start onto a moving arm (far off the circle, fast): the torque is off its
/// limit after 2 s; both runs are then still learning, so the tracking is compared with a
/// start on the reference over the same stretch of their lives: over [2, 10] s within
/// 3× (+ 0.05 mm, half the tip's noise) — the transient teaches the model the wrong
/// region for a while — and over [30, 60] s within 20 % + 0.05 mm, on both models.
#[test]
fn learning_variant_recovers_from_a_start_onto_a_moving_arm() {
    for schedule in [Schedule::Ground, Schedule::Space] {
        let mut sc = scenario(schedule, 60.0, 1.0, 7);
        sc.analyze_approximation = false;
        let on_reference = sc.clone();
        DisturbanceCase::MovingStart.apply(&mut sc, 0.0);
        let wins = [(2.0, 10.0), (0.0, 2.0), (30.0, 60.0)];
        let (s, w) = run_spec_windows(&sc, &learning(), &wins);
        let (_, w0) = run_spec_windows(&on_reference, &learning(), &wins);
        assert!(s.diverged.is_none(), "{schedule:?}");
        assert!(
            w[1].saturated > 0,
            "{schedule:?}: the start did hit the limit"
        );
        assert_eq!(w[0].saturated, 0, "{schedule:?}: at the limit after 2 s");
        let (r, r0) = (w[0].task_rms(), w0[0].task_rms());
        let (l, l0) = (w[2].task_rms(), w0[2].task_rms());
        eprintln!("{schedule:?}: moving start {r:.6} / {l:.6} m, on reference {r0:.6} / {l0:.6} m");
        assert!(
            r <= 3.0 * r0 + 0.05e-3,
            "{schedule:?}: [2, 10] s {r} vs {r0}"
        );
        assert!(
            l <= 1.2 * l0 + 0.05e-3,
            "{schedule:?}: [30, 60] s {l} vs {l0}"
        );
    }
}
