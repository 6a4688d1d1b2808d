//! The offline runner on a three-link arm (`plant_sim/config/three_link_arm.toml`): the
//! default FARC, sized for three joints by `Named::spec_for` (`FarcParams::paper(3)`, 729
//! rules), tracks the joint-space reference `cases::trajectory_for(3)` on the ground and in
//! orbit with one parameter set: no divergence, bounded tracking error, finite torque
//! within the limit, and it does better in orbit than on the ground (no gravity to fight),
//! as on two links.

use closed_loop::cases::{Named, for_joints, trajectory_for};
use closed_loop::runner::{ControllerSpec, Scenario, Schedule, run_with};
use closed_loop::{Metrics, MetricsAcc};
use farc_controller::{FarcParams, TrajectoryConfig};
use plant_sim::ArmParams;

fn three_link_arm() -> ArmParams {
    let text = include_str!("../../plant_sim/config/three_link_arm.toml");
    ArmParams::from_toml_str(text).expect("the example arm file is valid")
}

/// Runs 10 s on `schedule` with a 200 N m limit; returns the summary and the metrics over
/// [2, 10] s, checking every row's torque on the way.
fn run_three_link(schedule: Schedule) -> (closed_loop::RunSummary, Metrics) {
    let mut sc = Scenario::paper(schedule);
    sc.arm = three_link_arm();
    sc.trajectory = trajectory_for(3);
    sc.initial_error = vec![0.0; 3];
    let spec = Named::Farc.spec_for(Some(200.0), &sc.arm);
    let mut acc = MetricsAcc::new(3, 2.0, 10.0);
    let mut rows = 0;
    let s = run_with(&sc, &spec, |r| {
        assert_eq!(r.tau.len(), 3);
        assert!(
            r.tau.iter().all(|t| t.is_finite() && t.abs() <= 200.0),
            "t = {}: tau {:?}",
            r.t,
            r.tau
        );
        acc.add(r);
        rows += 1;
    })
    .expect("the three-link run starts");
    assert_eq!(rows, 10_000, "{:?}", s.diverged);
    (s, acc.finish())
}

#[test]
fn default_farc_tracks_a_three_link_arm_on_the_ground_and_in_orbit() {
    let (g, mg) = run_three_link(Schedule::Ground);
    let (o, mo) = run_three_link(Schedule::Space);
    // Bounds about 1.4x what was measured (ground: task RMS 5.93 mm, max 8.54 mm, joint
    // max errors 3.18 / 1.58 / 0.20 mrad, peak torques 110 / 51 / 10 N m; orbit: 0.365 mm,
    // 0.774 mm, 0.23 / 0.25 / 0.15 mrad, 5.2 / 4.6 / 0.9 N m). Two links on the study's
    // figure-eight: 2.2 mm and 0.12 mm (docs/results.md section 12).
    let bounds = [
        ("ground", 8e-3, 12e-3, 4.5e-3),
        ("orbit", 0.6e-3, 1.2e-3, 0.4e-3),
    ];
    for ((name, rms, max, joint), (s, m)) in bounds.into_iter().zip([(&g, &mg), (&o, &mo)]) {
        assert!(s.diverged.is_none(), "{name}: {:?}", s.diverged);
        assert_eq!(s.n, 3);
        assert!(m.task_rms < rms, "{name}: task RMS {} m", m.task_rms);
        assert!(m.task_max < max, "{name}: task max {} m", m.task_max);
        for (i, e) in m.joint_max.iter().enumerate() {
            assert!(*e < joint, "{name}: joint {} max error {e} rad", i + 1);
        }
        // It does work against gravity and inertia: no joint is left idle.
        assert!(
            s.tau_peak.iter().all(|t| *t > 0.1),
            "{name}: {:?}",
            s.tau_peak
        );
    }
    // Gravity is what is hard: orbit tracks better than the ground.
    assert!(
        mo.task_rms < mg.task_rms,
        "{} vs {}",
        mo.task_rms,
        mg.task_rms
    );
}

/// The sizing rule: the two-joint default, sized for three joints, is exactly
/// `FarcParams::paper(3)` (Table 2 on all six inputs, 729 rules) with the limit; the PD
/// baseline gets three gains and the arm's three gravity links.
#[test]
fn named_controllers_are_sized_for_the_arms_joints() {
    let arm = three_link_arm();
    let ControllerSpec::Farc(p) = Named::Farc.spec_for(Some(200.0), &arm) else {
        panic!("FARC spec")
    };
    let mut expected = FarcParams::paper(3);
    expected.torque_limit = vec![200.0; 3];
    assert_eq!(*p, expected);
    assert_eq!(p.fuzzy_u.rules(), 729);
    let ControllerSpec::Pd(pd) = Named::Pd.spec_for(None, &arm) else {
        panic!("PD spec")
    };
    assert_eq!(pd.kp, vec![250.0; 3]);
    assert_eq!(pd.gravity_model.links.len(), 3);
    assert_eq!(pd.gravity_model.links[2].mass, 1.5);
    // Every named controller builds for three joints (computed torque runs in the runner).
    for named in Named::ALL {
        let spec = named.spec_for(None, &arm);
        if !matches!(spec, ControllerSpec::ComputedTorque(_)) {
            assert_eq!(spec.build().unwrap().n(), 3, "{named:?}");
        }
    }
    // Two joints stay as they were.
    assert_eq!(
        for_joints(Named::Farc.spec(None), 2),
        Named::Farc.spec(None)
    );
    assert_eq!(trajectory_for(2), TrajectoryConfig::default());
}
