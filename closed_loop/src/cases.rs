//! Named controllers and the standard cases of the paper reproduction, shared by the
//! command line, the study and the tests.

use farc_controller::pd::GravityLink;
use farc_controller::trajectory::{JointSinusoid, Sampled};
use farc_controller::{
    FarcParams, FuzzyConfig, GravityModel, PdParams, Robustness, TrajectoryConfig,
};
use plant_sim::ArmParams;
use serde::{Deserialize, Serialize};

use crate::runner::{ComputedTorque, ControllerSpec};

/// The controllers the study compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Named {
    /// FARC with Table 2's gains, bounded by construction (eps = 0.1, projections;
    /// docs/paper-notes.md).
    Farc,
    /// FARC exactly as printed with Table 2 (eps = 0.001, no projections).
    FarcPrinted,
    /// The bounded variant's predecessor (the default before issue 14): eps = 0.1 and
    /// clips (delta >= 1e-3, eps_hat <= 10, |theta_i| <= 1e3), anti-windup on theta only.
    /// For comparison.
    FarcClipped,
    /// The learning variant: composite adaptation (prediction error and tracking error),
    /// W_hat kept symmetric positive definite, fuzzy sets over the reference's range,
    /// integral action, and beta Lambda = 2000 N m/rad (docs/paper-notes.md, "The learning
    /// variant"). The nodes' and the CLI's default.
    FarcLearning,
    /// The paper's PD: kp = 250, kd = 25, ground gravity term.
    Pd,
    /// A plain PD with FARC's effective gains kp = beta Lambda = 25000, kd = beta = 500.
    PdEffective,
    /// Computed torque with the plant's true model (an ideal, model-based bound): error
    /// dynamics e'' + 100 e' + 2500 e = 0 (Lambda = 50, critically damped).
    ComputedTorque,
}

impl Named {
    pub const ALL: [Named; 7] = [
        Named::Farc,
        Named::FarcPrinted,
        Named::FarcClipped,
        Named::FarcLearning,
        Named::Pd,
        Named::PdEffective,
        Named::ComputedTorque,
    ];

    pub fn label(self) -> &'static str {
        match self {
            Named::Farc => "FARC (bounded)",
            Named::FarcPrinted => "FARC (as printed)",
            Named::FarcClipped => "FARC (clipped, before #14)",
            Named::FarcLearning => "FARC (learning)",
            Named::Pd => "PD + gravity (paper)",
            Named::PdEffective => "PD kp=25000 kd=500",
            Named::ComputedTorque => "Computed torque (true model)",
        }
    }

    pub fn slug(self) -> &'static str {
        match self {
            Named::Farc => "farc",
            Named::FarcPrinted => "farc_printed",
            Named::FarcClipped => "farc_clipped",
            Named::FarcLearning => "farc_learning",
            Named::Pd => "pd",
            Named::PdEffective => "pd_effective",
            Named::ComputedTorque => "computed_torque",
        }
    }

    /// The controller with an optional per-joint torque limit [N m].
    pub fn spec(self, torque_limit: Option<f64>) -> ControllerSpec {
        let lim = torque_limit.unwrap_or(f64::INFINITY);
        match self {
            Named::Farc | Named::FarcPrinted | Named::FarcClipped | Named::FarcLearning => {
                let mut p = match self {
                    Named::Farc => FarcParams::paper(2),
                    Named::FarcLearning => FarcParams::learning(2),
                    Named::FarcClipped => FarcParams {
                        robustness: Robustness::clipped(),
                        ..FarcParams::paper(2)
                    },
                    _ => FarcParams::paper_as_printed(2),
                };
                p.torque_limit = vec![lim; 2];
                ControllerSpec::Farc(Box::new(p))
            }
            Named::Pd | Named::PdEffective => {
                let mut p = if self == Named::Pd {
                    PdParams::paper()
                } else {
                    let f = FarcParams::table2(2);
                    PdParams::plain(f.beta * f.lambda[0], f.beta, 2)
                };
                p.torque_limit = vec![lim; 2];
                ControllerSpec::Pd(p)
            }
            Named::ComputedTorque => ControllerSpec::ComputedTorque(ComputedTorque {
                kp: 2500.0,
                kd: 100.0,
                torque_limit: lim,
            }),
        }
    }

    /// [`Named::spec`] for a given arm: the paper's PD then compensates the gravity of that
    /// arm (its links and its configured gravity, in the base frame at its mount attitude)
    /// instead of Table 1's arm under 9.81 m/s^2. The other controllers are model-free and
    /// unchanged, except that for an arm of `n != 2` joints every controller is sized for
    /// `n` ([`for_joints`]: per-joint gains and limits repeated, the fuzzy sets of joint 2
    /// on every further joint; FARC's default is then `FarcParams::paper(n)`, with
    /// 3^(2n) rules: 729 for three joints).
    pub fn spec_for(self, torque_limit: Option<f64>, arm: &ArmParams) -> ControllerSpec {
        let spec = for_joints(self.spec(torque_limit), arm.n());
        match (self, spec) {
            (Named::Pd, ControllerSpec::Pd(mut p)) => {
                p.gravity_model = pd_gravity_model(arm);
                let n = arm.n();
                if p.kp.len() != n {
                    p.kp = vec![p.kp[0]; n];
                    p.kd = vec![p.kd[0]; n];
                    p.torque_limit = vec![p.torque_limit[0]; n];
                }
                ControllerSpec::Pd(p)
            }
            (_, spec) => spec,
        }
    }

    /// [`Named::spec_for`] the scenario's arm, and for the learning variant its partition
    /// over the scenario's reference ([`FarcParams::learning_for`]): what a user running
    /// that case gets.
    pub fn spec_for_scenario(
        self,
        torque_limit: Option<f64>,
        scenario: &crate::runner::Scenario,
    ) -> ControllerSpec {
        match self {
            Named::FarcLearning => {
                let mut p = FarcParams::learning_for(&scenario.trajectory);
                p.torque_limit = vec![torque_limit.unwrap_or(f64::INFINITY); p.n()];
                ControllerSpec::Farc(Box::new(p))
            }
            _ => self.spec_for(torque_limit, &scenario.arm),
        }
    }
}

/// `spec` (sized for two joints) for `n` joints: per-joint values repeat the last joint's,
/// and FARC's fuzzy partition gives each further joint the sets of joint 2 (on its angle
/// and on its rate), so `FarcParams::paper(2)` becomes `FarcParams::paper(n)`. Specs
/// already of `n` joints, and computed torque (per-joint scalars), are returned as they
/// are.
pub fn for_joints(spec: ControllerSpec, n: usize) -> ControllerSpec {
    let grow = |v: &[f64]| -> Vec<f64> {
        (0..n)
            .map(|i| v[i.min(v.len().saturating_sub(1))])
            .collect()
    };
    match spec {
        ControllerSpec::Farc(p) if p.n() != n && n > 0 => {
            let m = p.n();
            let fuzzy = |c: &FuzzyConfig| -> FuzzyConfig {
                // Input k of m joints is angle (k < m) or rate (k >= m) of joint k % m.
                let mut inputs = Vec::new();
                let mut sets = Vec::new();
                for kind in 0..2 {
                    for j in 0..n {
                        let from = kind * m + j.min(m - 1);
                        if let Some(pos) = c.inputs.iter().position(|&k| k == from) {
                            inputs.push(kind * n + j);
                            sets.push(c.sets[pos].clone());
                        }
                    }
                }
                FuzzyConfig { inputs, sets }
            };
            ControllerSpec::Farc(Box::new(FarcParams {
                alpha: grow(&p.alpha),
                lambda: grow(&p.lambda),
                torque_limit: grow(&p.torque_limit),
                fuzzy_u: fuzzy(&p.fuzzy_u),
                fuzzy_w: fuzzy(&p.fuzzy_w),
                ..(*p).clone()
            }))
        }
        ControllerSpec::Pd(mut p) if p.kp.len() != n && n > 0 => {
            p.kp = grow(&p.kp);
            p.kd = grow(&p.kd);
            p.torque_limit = grow(&p.torque_limit);
            let links = &p.gravity_model.links;
            p.gravity_model.links = (0..n).map(|i| links[i.min(links.len() - 1)]).collect();
            ControllerSpec::Pd(p)
        }
        other => other,
    }
}

/// The reference `farc_offline run` tracks on an arm of `n` joints: the Table 2 circle
/// (task space, two-link inverse kinematics) for two joints; for other `n` a joint-space
/// sinusoid, the figure-eight's on joints 1 and 2 ([`figure_eight`]: q1 = -1.0 + 0.5 sin t,
/// q2 = 1.8 + 0.4 sin 2t) and on each further joint i (from 3) q_i = -0.8 + 0.3 sin(1.5 t +
/// 0.5 i) \[rad\] (one joint: joint 1's).
pub fn trajectory_for(n: usize) -> TrajectoryConfig {
    if n == 2 {
        return TrajectoryConfig::default();
    }
    let pick = |i: usize, first: [f64; 2], rest: f64| if i < 2 { first[i] } else { rest };
    TrajectoryConfig::Sinusoid(JointSinusoid {
        offset: (0..n).map(|i| pick(i, [-1.0, 1.8], -0.8)).collect(),
        amplitude: (0..n).map(|i| pick(i, [0.5, 0.4], 0.3)).collect(),
        omega: (0..n).map(|i| pick(i, [1.0, 2.0], 1.5)).collect(),
        phase: (0..n)
            .map(|i| pick(i, [0.0, 0.0], 0.5 * i as f64))
            .collect(),
    })
}

/// The PD baseline's gravity model of `arm`: its links, and its gravity rotated from the
/// inertial frame into the base frame at the mount attitude (where the ground model clamps
/// the base).
pub fn pd_gravity_model(arm: &ArmParams) -> GravityModel {
    let [gx, gy] = arm.gravity;
    let th = arm.base.mount_pose[2];
    let (s, c) = th.sin_cos();
    GravityModel {
        links: arm
            .links
            .iter()
            .map(|l| GravityLink {
                a: l.a,
                length: l.length(),
                mass: l.mass,
            })
            .collect(),
        // R(theta0)^T g.
        gravity: [c * gx + s * gy, -s * gx + c * gy],
    }
}

/// A joint-space figure-eight (Lissajous 1:2) that sweeps q1 over 1.0 rad and q2 over
/// 0.8 rad around (-1.0, 1.8) rad: a trajectory the law was not tuned on (study section 12,
/// `closed_loop/tests/bounded.rs`).
pub fn figure_eight() -> TrajectoryConfig {
    TrajectoryConfig::Sinusoid(JointSinusoid {
        offset: vec![-1.0, 1.8],
        amplitude: vec![0.5, 0.4],
        omega: vec![1.0, 2.0],
        phase: vec![0.0, 0.0],
    })
}

/// A spline through waypoints at t = 0, 2, …, 10 s across the workspace, back to the
/// circle's start (study section 12, `closed_loop/tests/bounded.rs`).
pub fn waypoints() -> TrajectoryConfig {
    TrajectoryConfig::Sampled(Sampled {
        t: (0..6).map(|k| 2.0 * k as f64).collect(),
        q: vec![
            vec![-0.96, 1.92],
            vec![-0.3, 1.2],
            vec![0.4, 1.6],
            vec![-0.5, 2.4],
            vec![-1.4, 1.0],
            vec![-0.96, 1.92],
        ],
    })
}

/// The disturbances the live loop meets, as the recovery study and tests inject them
/// (study section 8, `closed_loop/tests/bounded.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DisturbanceCase {
    /// 50 ms with no new state (the controller keeps its last sample).
    Gap,
    /// 20 ms of wildly wrong but finite states (q anywhere in ±π, q̇ in ±20 rad/s).
    Garbage,
    /// The controller restarts (fresh estimates, trajectory from its start).
    Restart,
    /// The run starts far off the circle with the arm moving fast.
    MovingStart,
}

impl DisturbanceCase {
    /// Every case, in the order the study reports them.
    pub const ALL: [DisturbanceCase; 4] = [
        DisturbanceCase::Gap,
        DisturbanceCase::Garbage,
        DisturbanceCase::Restart,
        DisturbanceCase::MovingStart,
    ];

    /// The name in reports.
    pub fn name(self) -> &'static str {
        match self {
            DisturbanceCase::Gap => "gap",
            DisturbanceCase::Garbage => "garbage",
            DisturbanceCase::Restart => "restart",
            DisturbanceCase::MovingStart => "moving start",
        }
    }

    /// Adds this disturbance to `sc` at `t_d` \[s\]; returns when it starts (0 for a moving
    /// start, which is the initial state).
    pub fn apply(self, sc: &mut crate::runner::Scenario, t_d: f64) -> f64 {
        use crate::runner::Disturbance;
        match self {
            DisturbanceCase::Gap => sc.disturbances.push(Disturbance::Hold {
                from: t_d,
                duration: 0.05,
            }),
            DisturbanceCase::Garbage => sc.disturbances.push(Disturbance::Garbage {
                from: t_d,
                duration: 0.02,
                q_amp: std::f64::consts::PI,
                qd_amp: 20.0,
            }),
            DisturbanceCase::Restart => sc.disturbances.push(Disturbance::Restart { at: t_d }),
            DisturbanceCase::MovingStart => {
                // Far off the circle (it starts at q = [-0.96, 1.92]) and moving fast.
                sc.initial_state = Some((vec![0.0, 1.0], vec![2.0, -2.0]));
                return 0.0;
            }
        }
        t_d
    }
}
