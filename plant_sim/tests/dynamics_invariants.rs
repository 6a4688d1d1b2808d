//! Physical invariants of the planar arm models (Eq. 1 fixed base, Eq. 5 free-floating).
//!
//! Each test states the invariant it checks in its doc comment. They run at n = 2 (the
//! paper's arm, Table 1) and n = 3 (a made-up arm), so nothing is specific to two links.

use nalgebra::{DMatrix, DVector};
use plant_sim::{ArmModel, ArmParams, BASE_DOF, LinkParams, Mode, Plant, PlantState};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn three_link() -> ArmParams {
    let mut p = ArmParams::paper();
    p.links = vec![
        LinkParams {
            a: 0.4,
            b: 0.3,
            mass: 5.0,
            inertia: 0.4,
        },
        LinkParams {
            a: 0.35,
            b: 0.35,
            mass: 3.0,
            inertia: 0.2,
        },
        LinkParams {
            a: 0.2,
            b: 0.25,
            mass: 1.5,
            inertia: 0.05,
        },
    ];
    p
}

fn arms() -> Vec<ArmParams> {
    vec![ArmParams::paper(), three_link()]
}

fn random_vec(rng: &mut ChaCha8Rng, len: usize, scale: f64) -> Vec<f64> {
    (0..len).map(|_| rng.random_range(-scale..scale)).collect()
}

/// Invariant: M_s(q_s) is symmetric and positive definite for every configuration, and so
/// is its arm block M(q) (the fixed-base inertia of Eq. 1).
#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for params in arms() {
        let model = ArmModel::new(params);
        let dof = model.dof();
        for _ in 0..500 {
            let qs = random_vec(&mut rng, dof, 10.0);
            let m = model.mass_matrix(&qs);
            assert!((&m - m.transpose()).abs().max() < 1e-12 * m.abs().max());
            let eig = m.clone().symmetric_eigen().eigenvalues;
            assert!(eig.min() > 0.0, "M_s not PD at {qs:?}: {eig}");
            let arm = m
                .view((BASE_DOF, BASE_DOF), (model.n(), model.n()))
                .into_owned();
            assert!(arm.symmetric_eigen().eigenvalues.min() > 0.0);
        }
    }
}

/// Invariant: the paper arm's fixed-base M(q) and G(q) equal the textbook two-link
/// closed form (l1 = a1 + b1):
/// M11 = I1 + I2 + m1 a1^2 + m2 (l1^2 + a2^2 + 2 l1 a2 cos q2), M12 = I2 + m2 (a2^2 + l1 a2 cos q2),
/// M22 = I2 + m2 a2^2; G1 = g (m1 a1 c1 + m2 (l1 c1 + a2 c12)), G2 = g m2 a2 c12.
#[test]
fn two_link_matches_closed_form() {
    let p = ArmParams::paper();
    let model = ArmModel::new(p.clone());
    let (l1, a1, a2) = (p.links[0].length(), p.links[0].a, p.links[1].a);
    let (m1, m2, i1, i2) = (4.0, 3.0, 0.333, 0.250);
    let g = 9.81;
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for _ in 0..100 {
        let (q1, q2) = (rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0));
        let qs = [0.0, 0.0, 0.0, q1, q2];
        let m = model.mass_matrix(&qs);
        let m11 = i1 + i2 + m1 * a1 * a1 + m2 * (l1 * l1 + a2 * a2 + 2.0 * l1 * a2 * q2.cos());
        let m12 = i2 + m2 * (a2 * a2 + l1 * a2 * q2.cos());
        let m22 = i2 + m2 * a2 * a2;
        assert!((m[(3, 3)] - m11).abs() < 1e-12);
        assert!((m[(3, 4)] - m12).abs() < 1e-12);
        assert!((m[(4, 4)] - m22).abs() < 1e-12);
        let gv = model.gravity_force(&qs);
        let (c1, c12) = (q1.cos(), (q1 + q2).cos());
        assert!((gv[3] - g * (m1 * a1 * c1 + m2 * (l1 * c1 + a2 * c12))).abs() < 1e-10);
        assert!((gv[4] - g * m2 * a2 * c12).abs() < 1e-10);
    }
}

/// Invariant: the analytic dM/dq_k equals a central finite difference of M (checks the
/// derivative used by the Christoffel C).
#[test]
fn mass_matrix_derivative_matches_finite_difference() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for params in arms() {
        let model = ArmModel::new(params);
        let dof = model.dof();
        for _ in 0..50 {
            let qs = random_vec(&mut rng, dof, 4.0);
            let dm = model.mass_matrix_derivatives(&qs);
            for (k, dmk) in dm.iter().enumerate() {
                let h = 1e-6;
                let mut qp = qs.clone();
                let mut qm = qs.clone();
                qp[k] += h;
                qm[k] -= h;
                let fd = (model.mass_matrix(&qp) - model.mass_matrix(&qm)) / (2.0 * h);
                assert!((dmk - &fd).abs().max() < 1e-6, "dM/dq{k}: {dmk} vs {fd}");
            }
        }
    }
}

/// Invariant: Mdot - 2 C is skew-symmetric (C the Christoffel Coriolis matrix), and C v
/// equals the bias force h that the simulator uses (computed by a different route).
#[test]
fn mdot_minus_2c_is_skew_and_c_matches_bias() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for params in arms() {
        let model = ArmModel::new(params);
        let dof = model.dof();
        for _ in 0..200 {
            let qs = random_vec(&mut rng, dof, 4.0);
            let vs = random_vec(&mut rng, dof, 3.0);
            let dm = model.mass_matrix_derivatives(&qs);
            let mdot = dm
                .iter()
                .zip(&vs)
                .fold(DMatrix::zeros(dof, dof), |acc, (d, v)| acc + d * *v);
            let c = model.coriolis_matrix(&qs, &vs);
            let s = &mdot - 2.0 * &c;
            let scale = mdot.abs().max().max(1.0);
            assert!((&s + s.transpose()).abs().max() < 1e-10 * scale);
            let cv = &c * DVector::from_column_slice(&vs);
            let h = model.bias_force(&qs, &vs);
            assert!((&cv - &h).abs().max() < 1e-10 * scale, "{cv} vs {h}");
        }
    }
}

/// Invariant: G is the gradient of the potential energy V = -sum m_b g . r_b.
#[test]
fn gravity_is_gradient_of_potential() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for mut params in arms() {
        params.gravity = [0.3, -3.71];
        let model = ArmModel::new(params);
        let mut ws = model.workspace();
        let dof = model.dof();
        for _ in 0..50 {
            let qs = random_vec(&mut rng, dof, 4.0);
            let g = model.gravity_force(&qs);
            for k in 0..dof {
                let h = 1e-6;
                let mut qp = qs.clone();
                let mut qm = qs.clone();
                qp[k] += h;
                qm[k] -= h;
                let fd = (model.potential_energy(&mut ws, &qp)
                    - model.potential_energy(&mut ws, &qm))
                    / (2.0 * h);
                assert!((fd - g[k]).abs() < 1e-6, "dV/dq{k} = {fd}, G = {}", g[k]);
            }
        }
    }
}

/// Invariant: forward and inverse dynamics are inverses, on the ground (tau -> qdd -> tau)
/// and in orbit (where inverse dynamics of the forward accelerations gives back [0,0,0,tau]:
/// no force on the base).
#[test]
fn forward_and_inverse_dynamics_agree() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    for params in arms() {
        let model = ArmModel::new(params);
        let mut ws = model.workspace();
        let (n, dof) = (model.n(), model.dof());
        for _ in 0..200 {
            let qs = random_vec(&mut rng, dof, 4.0);
            let vs = random_vec(&mut rng, dof, 2.0);
            let tau = random_vec(&mut rng, n, 50.0);
            let mut acc = vec![0.0; dof];
            model
                .forward_dynamics_ground(&mut ws, &qs, &vs, &tau, &mut acc)
                .unwrap();
            let mut tau_back = vec![0.0; n];
            model.inverse_dynamics_ground(&mut ws, &qs, &vs, &acc[BASE_DOF..], &mut tau_back);
            for (a, b) in tau.iter().zip(&tau_back) {
                assert!((a - b).abs() < 1e-9, "ground: {tau:?} vs {tau_back:?}");
            }
            model
                .forward_dynamics_free(&mut ws, &qs, &vs, &tau, &mut acc)
                .unwrap();
            let mut force = vec![0.0; dof];
            model.inverse_dynamics_free(&mut ws, &qs, &vs, &acc, &mut force);
            for c in 0..dof {
                let expect = if c < BASE_DOF { 0.0 } else { tau[c - BASE_DOF] };
                assert!(
                    (force[c] - expect).abs() < 1e-9,
                    "free: {force:?} vs {tau:?}"
                );
            }
        }
    }
}

/// Invariant: with tau = 0 the total energy (kinetic + gravitational on the ground,
/// kinetic in orbit) is conserved; RK4 at 1 ms keeps the relative drift below 1e-8 over 10 s.
/// The reference for "relative" is the energy's range over the swing, max(T) (the zero of V
/// is arbitrary), so the bound is a bound on integration error, not on a chosen offset.
#[test]
fn energy_is_conserved_without_torque() {
    for params in arms() {
        for mode in [Mode::Ground, Mode::Space] {
            let mut plant = Plant::new(params.clone(), mode).unwrap();
            let n = plant.n();
            let q0: Vec<f64> = (0..n).map(|i| 0.3 + 0.2 * i as f64).collect();
            let qd0: Vec<f64> = (0..n).map(|i| 0.5 - 0.4 * i as f64).collect();
            plant.reset(&q0, &qd0).unwrap();
            let e0 = plant.energy();
            let tau = vec![0.0; n];
            let (mut max_drift, mut t_max) = (0.0f64, 0.0f64);
            for _ in 0..10_000 {
                plant.step(&tau, 1e-3, 1).unwrap();
                max_drift = max_drift.max((plant.energy() - e0).abs());
                let st = plant.state().clone();
                let mut ws = plant.model().workspace();
                t_max = t_max.max(plant.model().kinetic_energy(
                    &mut ws,
                    st.qs.as_slice(),
                    st.vs.as_slice(),
                ));
            }
            let rel = max_drift / t_max;
            assert!(
                rel < 1e-8,
                "n={n} {mode}: relative energy drift {rel:e} (T_max {t_max})"
            );
        }
    }
}

/// Invariant: in the free-floating model no external force acts, so the linear momentum
/// and the angular momentum about the system centre of mass stay constant under any joint
/// torques. RK4 does not conserve them exactly: its truncation error grows like
/// (omega h)^4, so the bound is stated for working speeds (joint rates of a few rad/s,
/// the paper moves below 1 rad/s): drift below 1e-9 (kg m/s, kg m^2/s) over 10 s at 1 ms. Torques that spin
/// the arm up to tens of rad/s need sub-steps (`Plant::step`'s `substeps`) for the same bound.
#[test]
fn free_floating_momentum_is_conserved_under_joint_torques() {
    // (torque amplitude N m, sub-steps, bound)
    for (amp, sub, bound) in [(0.5, 1, 1e-9)] {
        for params in arms() {
            let mut plant = Plant::new(params, Mode::Space).unwrap();
            let n = plant.n();
            let qd0: Vec<f64> = (0..n).map(|i| 0.4 - 0.3 * i as f64).collect();
            plant.reset(&vec![0.5; n], &qd0).unwrap();
            let (p0, l0) = plant.momentum();
            assert!(
                l0.abs() > 0.1,
                "start with nonzero momentum so the test means something"
            );
            let mut tau = vec![0.0; n];
            let (mut dp, mut dl, mut vmax) = (0.0f64, 0.0f64, 0.0f64);
            for k in 0..10_000 {
                let t = k as f64 * 1e-3;
                for (i, ti) in tau.iter_mut().enumerate() {
                    let square = if (k / 500) % 2 == 0 { 0.4 } else { -0.3 };
                    *ti = amp * ((1.3 * t + i as f64).sin() + square);
                }
                plant.step(&tau, 1e-3, sub).unwrap();
                let (p, l) = plant.momentum();
                dp = dp.max((p[0] - p0[0]).hypot(p[1] - p0[1]));
                dl = dl.max((l - l0).abs());
                vmax = plant.qd().iter().fold(vmax, |m, v| m.max(v.abs()));
            }
            assert!(
                dp < bound && dl < bound,
                "n={n} amp={amp}: momentum drift linear {dp:e}, angular {dl:e} (max rate {vmax})"
            );
            // The base really moved: the test is not vacuous.
            let pose = plant.base_pose();
            assert!(pose[2].abs() > 1e-3, "base attitude {pose:?}");
        }
    }
}

/// Invariant: a free-floating arm on a very heavy base behaves like the fixed-base arm
/// without gravity; the difference shrinks as the base mass grows.
#[test]
fn heavy_base_approaches_fixed_base_without_gravity() {
    let run = |mode: Mode, base_scale: f64| -> Vec<f64> {
        let mut p = ArmParams::paper();
        p.gravity = [0.0, 0.0];
        p.base.mass *= base_scale;
        p.base.inertia *= base_scale;
        let mut plant = Plant::new(p, mode).unwrap();
        plant.reset(&[0.3, 1.2], &[0.2, -0.1]).unwrap();
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            plant
                .step(&[5.0 * t.sin(), -2.0 * (2.0 * t).cos()], 1e-3, 1)
                .unwrap();
        }
        plant.q().to_vec()
    };
    let fixed = run(Mode::Ground, 1.0);
    let dist = |s: f64| {
        let q = run(Mode::Space, s);
        q.iter()
            .zip(&fixed)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    let (d1, d3, d6) = (dist(1.0), dist(1e3), dist(1e6));
    assert!(d1 > 1e-2, "the light base must differ noticeably ({d1})");
    assert!(d3 < d1 / 100.0 && d6 < d3 / 100.0, "{d1} {d3} {d6}");
    assert!(d6 < 1e-5, "{d6}");
}

/// Invariant: switching ground -> space keeps q and qd and releases the base at rest at its
/// clamped pose; space -> ground clamps the base in place.
#[test]
fn mode_switch_carries_joint_state_and_starts_base_at_rest() {
    let mut plant = Plant::new(ArmParams::paper(), Mode::Ground).unwrap();
    plant.reset(&[0.5, 1.5], &[0.0, 0.0]).unwrap();
    for _ in 0..300 {
        plant.step(&[10.0, 2.0], 1e-3, 1).unwrap();
    }
    let (q, qd) = (plant.q().to_vec(), plant.qd().to_vec());
    assert_eq!(plant.base_pose(), [0.0; 3]);
    plant.set_mode(Mode::Space);
    assert_eq!(plant.q(), &q[..]);
    assert_eq!(plant.qd(), &qd[..]);
    assert_eq!(plant.base_twist(), [0.0; 3]);
    for _ in 0..300 {
        plant.step(&[10.0, 2.0], 1e-3, 1).unwrap();
    }
    let pose = plant.base_pose();
    assert!(
        pose.iter().any(|x| x.abs() > 1e-4),
        "base must move in orbit: {pose:?}"
    );
    plant.set_mode(Mode::Ground);
    assert_eq!(plant.base_twist(), [0.0; 3]);
    for _ in 0..100 {
        plant.step(&[10.0, 2.0], 1e-3, 1).unwrap();
    }
    assert_eq!(plant.base_pose(), pose, "clamped in place");
}

/// Invariant: the step rejects bad input before touching the state.
#[test]
fn step_rejects_bad_input_without_changing_state() {
    let mut plant = Plant::new(ArmParams::paper(), Mode::Space).unwrap();
    plant.reset(&[0.5, 1.5], &[0.1, 0.0]).unwrap();
    let before: PlantState = plant.state().clone();
    assert!(plant.step(&[1.0], 1e-3, 1).is_err());
    assert!(plant.step(&[f64::NAN, 1.0], 1e-3, 1).is_err());
    assert!(plant.step(&[1.0, f64::INFINITY], 1e-3, 1).is_err());
    assert!(plant.step(&[1.0, 1.0], 0.0, 1).is_err());
    assert!(plant.step(&[1.0, 1.0], f64::NAN, 1).is_err());
    assert_eq!(plant.state(), &before);
}

/// Invariant: sub-stepping converges at RK4's fourth order: halving the step shrinks the
/// error about 16x (against a 64-sub-step reference).
#[test]
fn substeps_converge_at_fourth_order() {
    let h = 5e-3;
    let run = |sub: u32| {
        let mut plant = Plant::new(ArmParams::paper(), Mode::Space).unwrap();
        plant.reset(&[0.5, 1.5], &[1.0, -1.0]).unwrap();
        for _ in 0..200 {
            plant.step(&[5.0, -3.0], h, sub).unwrap();
        }
        plant.q().to_vec()
    };
    let (q1, q2, q64) = (run(1), run(2), run(64));
    let e1 = (q1[0] - q64[0]).abs() + (q1[1] - q64[1]).abs();
    let e2 = (q2[0] - q64[0]).abs() + (q2[1] - q64[1]).abs();
    assert!(e1 / e2 > 14.0 && e1 / e2 < 20.0, "ratio {}", e1 / e2);
}
