//! Closed-loop claims of the paper (Section 5) and of the project, on the pure crates.
//!
//! Each test states the claim it checks. Unless stated: the 10 s paper scenario (Table 1
//! arm, Table 2 circle, 1 kHz ZOH control, RK4 at 1 ms), starting on the reference,
//! metrics over t in [2, 10] s. The figures these bounds come from are in
//! `docs/results.md` (`farc_offline study`).

use closed_loop::cases::Named;
use closed_loop::runner::{ControllerSpec, Noise, Scenario, Schedule, run};
use closed_loop::{delay_margin, measure};
use farc_controller::trajectory::{JointSinusoid, RefSample, Trajectory};
use farc_controller::{FarcParams, PdController, PdParams, TrajectoryConfig};
use plant_sim::{ArmParams, LinkParams};

fn task_rms(schedule: Schedule, named: Named) -> f64 {
    let (s, m) = measure(
        &Scenario::paper(schedule),
        &named.spec(None),
        &[(2.0, 10.0)],
    )
    .unwrap();
    assert!(
        s.diverged.is_none(),
        "{named:?} {schedule:?}: {:?}",
        s.diverged
    );
    m[0].task_rms
}

/// Claim: one FARC parameter set tracks on the ground (< 2 mm RMS) and in orbit
/// (< 0.5 mm RMS) without any change — for the default variant and for the law exactly
/// as printed with Table 2.
#[test]
fn farc_tracks_on_ground_and_in_orbit_with_one_parameter_set() {
    for named in [Named::Farc, Named::FarcPrinted] {
        let g = task_rms(Schedule::Ground, named);
        let s = task_rms(Schedule::Space, named);
        assert!(g < 2e-3, "{named:?} ground {g}");
        assert!(s < 0.5e-3, "{named:?} space {s}");
    }
}

/// Claim: the PD with the ground gravity term tracks on the ground (< 10 mm RMS) and fails
/// in orbit (> 50 mm RMS), because its gravity term has nothing to cancel there.
#[test]
fn pd_with_gravity_term_fails_in_orbit() {
    let g = task_rms(Schedule::Ground, Named::Pd);
    let s = task_rms(Schedule::Space, Named::Pd);
    assert!(g < 10e-3, "ground {g}");
    assert!(s > 50e-3, "space {s}");
    // Without the gravity term the same gains do track in orbit: the term is the cause.
    let mut p = PdParams::paper();
    p.gravity_compensation = false;
    let (_, m) = measure(
        &Scenario::paper(Schedule::Space),
        &ControllerSpec::Pd(p),
        &[(2.0, 10.0)],
    )
    .unwrap();
    assert!(
        m[0].task_rms < 10e-3,
        "PD without G in orbit {}",
        m[0].task_rms
    );
}

/// Claim: FARC stays below 2 mm RMS after a ground-to-orbit switch at t = 5 s; the base is
/// clamped before the switch and free afterwards.
#[test]
fn farc_through_the_switch() {
    let sc = Scenario::paper(Schedule::GroundThenSpace { switch_at: 5.0 });
    for named in [Named::Farc, Named::FarcPrinted] {
        let (s, rows) = run(&sc, &named.spec(None)).unwrap();
        assert!(s.diverged.is_none());
        let after = closed_loop::metrics(&rows, 5.0, 10.0);
        assert!(
            after.task_rms < 2e-3,
            "{named:?} after switch {}",
            after.task_rms
        );
        let before = rows.iter().filter(|r| r.t < 5.0);
        assert!(
            before
                .clone()
                .all(|r| r.base == [0.0; 3] && r.mode == plant_sim::Mode::Ground)
        );
        let last = rows.last().unwrap();
        assert_eq!(last.mode, plant_sim::Mode::Space);
        assert!(
            last.base.iter().any(|v| v.abs() > 1e-3),
            "base moved in orbit: {:?}",
            last.base
        );
    }
}

/// Claim: from 0.1 rad off the reference on each joint, the default FARC converges (RMS
/// over [2, 10] s < 3 mm) with a 200 N m torque limit that it actually hits.
#[test]
fn farc_converges_from_initial_error_under_torque_limit() {
    for schedule in [Schedule::Ground, Schedule::Space] {
        let mut sc = Scenario::paper(schedule);
        sc.initial_error = vec![0.1, 0.1];
        let (s, m) = measure(&sc, &Named::Farc.spec(Some(200.0)), &[(2.0, 10.0)]).unwrap();
        assert!(s.diverged.is_none());
        assert!(m[0].task_rms < 3e-3, "{schedule:?}: {}", m[0].task_rms);
        assert!(
            s.tau_peak.iter().any(|t| (*t - 200.0).abs() < 1e-9),
            "limit reached: {:?}",
            s.tau_peak
        );
        assert!(s.tau_peak.iter().all(|t| *t <= 200.0));
    }
}

/// Claim: with measurement noise (1e-4 rad on q, 1e-3 rad/s on qd) over 60 s the default
/// FARC never diverges, tracks (< 2 mm RMS) and keeps its adaptive estimates bounded, for
/// several seeds and both models. The printed law does not: with the same noise at least
/// one seed on the ground diverges or needs absurd torques (> 1 kN m).
#[test]
fn default_farc_survives_measurement_noise_and_printed_law_does_not() {
    let mut printed_failed = false;
    for seed in 0..3 {
        for schedule in [Schedule::Ground, Schedule::Space] {
            let mut sc = Scenario::paper(schedule);
            sc.duration = 60.0;
            sc.noise = Some(Noise {
                q_std: 1e-4,
                qd_std: 1e-3,
                seed,
            });
            let (s, m) = measure(&sc, &Named::Farc.spec(None), &[(2.0, 60.0)]).unwrap();
            assert!(
                s.diverged.is_none(),
                "seed {seed} {schedule:?}: {:?}",
                s.diverged
            );
            assert!(
                m[0].task_rms < 2e-3,
                "seed {seed} {schedule:?}: {}",
                m[0].task_rms
            );
            assert!(
                s.adaptive_max < 100.0,
                "estimates bounded: {}",
                s.adaptive_max
            );
            assert!(s.tau_peak.iter().all(|t| *t < 200.0), "{:?}", s.tau_peak);
            if schedule == Schedule::Ground {
                let (p, _) = measure(&sc, &Named::FarcPrinted.spec(None), &[(2.0, 60.0)]).unwrap();
                printed_failed |= p.diverged.is_some() || p.tau_peak.iter().any(|t| *t > 1e3);
            }
        }
    }
    assert!(
        printed_failed,
        "the printed law was expected to fail under noise (docs/results.md section 3)"
    );
}

/// Claim: over a 15-minute ground run the default FARC keeps delta positive and every
/// adaptive estimate bounded. The printed law lets delta fall through zero (Eq. 34 only
/// decreases it), after which its robust term produces torque bursts.
#[test]
fn fifteen_minute_ground_run_keeps_delta_positive() {
    let mut sc = Scenario::paper(Schedule::Ground);
    sc.duration = 900.0;
    let (s, m) = measure(&sc, &Named::Farc.spec(None), &[(2.0, 900.0)]).unwrap();
    assert!(s.diverged.is_none());
    assert!(
        s.delta_min > 0.0 && s.delta_nonpositive_at.is_none(),
        "delta_min {}",
        s.delta_min
    );
    assert!(s.adaptive_max < 100.0, "{}", s.adaptive_max);
    assert!(m[0].task_max < 3e-3, "{}", m[0].task_max);
    let (p, _) = measure(&sc, &Named::FarcPrinted.spec(None), &[]).unwrap();
    let crossed = p
        .delta_nonpositive_at
        .expect("printed law's delta crosses zero");
    assert!(crossed > 60.0, "not immediately: {crossed}");
    assert!(
        p.tau_peak.iter().any(|t| *t > 1e3),
        "bursts after the crossing: {:?}",
        p.tau_peak
    );
}

/// Claim: the default FARC survives a transport delay of at least 2 control periods
/// (2 ms) on both models; the printed law diverges on the ground at 2 ms but not at 1 ms
/// (as in the reference simulation).
#[test]
fn delay_margins() {
    for schedule in [Schedule::Ground, Schedule::Space] {
        let (d, _) = delay_margin(Named::Farc, schedule, 3).unwrap();
        assert!(d.is_some_and(|d| d >= 2), "{schedule:?}: {d:?}");
    }
    let (d, _) = delay_margin(Named::FarcPrinted, Schedule::Ground, 3).unwrap();
    assert_eq!(d, Some(1));
}

/// Claim (what carries the tracking): with Table 2, FARC behaves like a plain PD with its
/// effective gains kp = beta Lambda = 25000, kd = beta = 500 (task RMS within 1 %), and the
/// fuzzy estimates explain almost nothing of the true U(x), W(x) (relative error > 0.9).
#[test]
fn farc_is_effectively_a_high_gain_pd_and_the_approximator_learns_little() {
    for schedule in [Schedule::Ground, Schedule::Space] {
        let f = task_rms(schedule, Named::FarcPrinted);
        let p = task_rms(schedule, Named::PdEffective);
        assert!((f - p).abs() / p < 0.01, "{schedule:?}: FARC {f} vs PD {p}");
        let mut sc = Scenario::paper(schedule);
        sc.analyze_approximation = true;
        for named in [Named::Farc, Named::FarcPrinted] {
            let (s, _) = measure(&sc, &named.spec(None), &[]).unwrap();
            let a = s.approx.unwrap();
            assert!(
                a.u_err_rms / a.u_rms > 0.9 && a.w_err_rms / a.w_rms > 0.9,
                "{named:?} {schedule:?}: {a:?}"
            );
        }
    }
}

/// Claim: with a delay of d periods the controller acts on the state measured d periods
/// earlier (and on the initial state before that): each row's torque equals a fresh PD's
/// output for the row d back and the reference now.
#[test]
fn delay_line_feeds_the_state_from_d_periods_back() {
    let d = 3;
    let mut sc = Scenario::paper(Schedule::Ground);
    sc.duration = 0.2;
    sc.delay_periods = d;
    let pd = PdParams::paper();
    let (_, rows) = run(&sc, &ControllerSpec::Pd(pd.clone())).unwrap();
    let mut check = PdController::new(pd).unwrap();
    let mut reference = RefSample::zeros(2);
    for k in 0..rows.len() {
        let seen = &rows[k.saturating_sub(d)];
        sc.trajectory.sample(rows[k].t, &mut reference);
        let t = check.step(&seen.q, &seen.qd, &reference).unwrap();
        assert_eq!(t.tau, rows[k].tau, "row {k}");
    }
}

/// Claim: nothing is specific to two links — a 3-link arm (729-rule FARC, joint-space
/// sinusoid) tracks on the ground and in orbit with the same law.
#[test]
fn three_link_arm_tracks() {
    let mut arm = ArmParams::paper();
    arm.links.push(LinkParams {
        a: 0.3,
        b: 0.3,
        mass: 1.5,
        inertia: 0.05,
    });
    let trajectory = TrajectoryConfig::Sinusoid(JointSinusoid {
        offset: vec![-0.5, 1.2, 0.6],
        amplitude: vec![0.3, 0.2, 0.2],
        omega: vec![1.0, 1.5, 2.0],
        phase: vec![0.0, 0.5, 1.0],
    });
    assert_eq!(trajectory.n(), 3);
    for schedule in [Schedule::Ground, Schedule::Space] {
        let mut sc = Scenario::paper(schedule);
        sc.arm = arm.clone();
        sc.trajectory = trajectory.clone();
        sc.initial_error = vec![0.0; 3];
        sc.duration = 5.0;
        let spec = ControllerSpec::Farc(Box::new(FarcParams::paper(3)));
        let (s, m) = measure(&sc, &spec, &[(2.0, 5.0)]).unwrap();
        assert!(s.diverged.is_none(), "{schedule:?}");
        assert!(
            m[0].joint_max.iter().all(|e| *e < 5e-3),
            "{schedule:?}: {:?}",
            m[0].joint_max
        );
    }
}

/// Claim: the plant node's default initial state is the start of the Table 2 circle, so a
/// default run starts on the reference.
#[test]
fn plant_default_start_is_the_circle_start() {
    let mut r = RefSample::zeros(2);
    TrajectoryConfig::default().sample(0.0, &mut r);
    for i in 0..2 {
        assert!((r.q[i] - plant_sim::PAPER_CIRCLE_START_Q[i]).abs() < 1e-12);
        assert!((r.qd[i] - plant_sim::PAPER_CIRCLE_START_QD[i]).abs() < 1e-12);
    }
}

/// Claim: the paper's PD compensates the gravity of the arm it runs on. For Table 1's arm
/// its model is exactly the paper's (9.81 m/s^2); on the Moon (1.62) and Mars (3.71) with
/// the arm's gravity it tracks as on Earth (< 10 mm RMS on the ground), while the Earth
/// gravity term there is a constant error (> 50 mm).
#[test]
fn pd_gravity_term_uses_the_arms_configured_gravity() {
    assert_eq!(
        closed_loop::cases::pd_gravity_model(&ArmParams::paper()),
        farc_controller::GravityModel::paper()
    );
    for g in [1.62, 3.71] {
        let mut sc = Scenario::paper(Schedule::Ground);
        sc.arm.gravity = [0.0, -g];
        let (_, right) = measure(&sc, &Named::Pd.spec_for(None, &sc.arm), &[(2.0, 10.0)]).unwrap();
        let (_, earth) = measure(&sc, &Named::Pd.spec(None), &[(2.0, 10.0)]).unwrap();
        assert!(right[0].task_rms < 10e-3, "g = {g}: {}", right[0].task_rms);
        assert!(earth[0].task_rms > 50e-3, "g = {g}: {}", earth[0].task_rms);
    }
}

/// Claim: computed torque with the plant's true model (the ideal bound a learning law
/// approaches) leaves only the zero-order-hold error: < 0.01 mm RMS on both models, more
/// than 100 times below the default FARC.
#[test]
fn computed_torque_with_the_true_model_is_the_ideal_bound() {
    for schedule in [Schedule::Ground, Schedule::Space] {
        let ct = task_rms(schedule, Named::ComputedTorque);
        let farc = task_rms(schedule, Named::Farc);
        assert!(ct < 0.01e-3, "{schedule:?}: {ct}");
        assert!(ct * 100.0 < farc, "{schedule:?}: {ct} vs FARC {farc}");
    }
    // It reads the plant: the runner runs it, nothing else builds it.
    assert!(Named::ComputedTorque.spec(None).build().is_err());
}
