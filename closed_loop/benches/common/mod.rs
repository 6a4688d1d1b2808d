//! Set-up shared by the benches: the arms, the warm-up closed loop, the fuzzy grids.

use farc_controller::trajectory::JointSinusoid;
use farc_controller::{FarcLaw, FarcParams, FuzzyConfig, RefSample, Trajectory, TrajectoryConfig};
use plant_sim::{ArmParams, LinkParams, Mode, Plant};

/// Control period \[s\] (1 kHz, the paper's rate).
pub const DT: f64 = 1e-3;
/// Closed-loop periods run before timing, so the estimates are non-zero.
pub const WARMUP_PERIODS: usize = 100;

/// The paper's arm with a third link (like the second) appended.
pub fn arm(n: usize) -> ArmParams {
    let mut p = ArmParams::paper();
    while p.links.len() < n {
        p.links.push(LinkParams {
            a: 0.5,
            b: 0.5,
            mass: 3.0,
            inertia: 0.250,
        });
    }
    p.links.truncate(n);
    p
}

/// The reference the warm-up follows: the Table 2 circle for two joints, a joint
/// sinusoid for other `n` (the circle's inverse kinematics is two-link only).
pub fn reference(n: usize) -> TrajectoryConfig {
    if n == 2 {
        TrajectoryConfig::default()
    } else {
        TrajectoryConfig::Sinusoid(JointSinusoid {
            offset: (0..n).map(|i| 0.4 - 0.3 * i as f64).collect(),
            amplitude: vec![0.3; n],
            omega: vec![0.5 * std::f64::consts::PI; n],
            phase: (0..n).map(|i| 0.7 * i as f64).collect(),
        })
    }
}

/// A law together with the measured state and reference it is stepped at.
#[derive(Clone)]
pub struct WarmLaw {
    pub law: FarcLaw,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub reference: RefSample,
}

/// Run the law in closed loop with the ground plant for [`WARMUP_PERIODS`] periods from
/// the reference's start; returns it with the state and reference of the next period.
pub fn warm_law(params: FarcParams) -> WarmLaw {
    let n = params.n();
    let traj = reference(n);
    let mut law = FarcLaw::new(params).expect("valid FARC parameters");
    let mut plant = Plant::new(arm(n), Mode::Ground).expect("valid arm");
    let mut r = RefSample::zeros(n);
    traj.sample(0.0, &mut r);
    plant.reset(&r.q, &r.qd).expect("initial state");
    let mut tau = vec![0.0; n];
    for k in 0..WARMUP_PERIODS {
        traj.sample(k as f64 * DT, &mut r);
        let t = law
            .step(plant.q(), plant.qd(), &r, DT)
            .expect("FARC warm-up step");
        tau.copy_from_slice(t.tau.as_slice());
        plant.step(&tau, DT, 1).expect("plant warm-up step");
    }
    traj.sample(WARMUP_PERIODS as f64 * DT, &mut r);
    assert!(
        law.state().max_abs() > 0.0,
        "the warm-up left every estimate at zero"
    );
    WarmLaw {
        law,
        q: plant.q().to_vec(),
        qd: plant.qd().to_vec(),
        reference: r,
    }
}

/// `k` Gaussian sets on each of the four inputs of the two-link arm: centres evenly over
/// [-4, 4], width half the spacing (k = 3 is Table 2: centres -4, 0, 4, width 2).
pub fn farc_with_sets(k: usize) -> FarcParams {
    let centres: Vec<f64> = (0..k)
        .map(|i| -4.0 + 8.0 * i as f64 / (k - 1) as f64)
        .collect();
    let width = 0.5 * 8.0 / (k - 1) as f64;
    let fuzzy = FuzzyConfig::uniform(vec![0, 1, 2, 3], &centres, width);
    FarcParams {
        fuzzy_u: fuzzy.clone(),
        fuzzy_w: fuzzy,
        ..FarcParams::paper(2)
    }
}

/// A plant at a moving state of the warm-up closed loop (q, qd away from zero).
pub fn moving_plant(n: usize, mode: Mode) -> Plant {
    let warm = warm_law(FarcParams::paper(n));
    let mut plant = Plant::new(arm(n), mode).expect("valid arm");
    plant.reset(&warm.q, &warm.qd).expect("state");
    plant
}
