//! The fuzzy adaptive robust control law (paper Section 4.1, Eqs. 12–34, Table 2).
//!
//! Tracking errors (Eqs. 12–14), with the paper's `q_d` written `q_ref`:
//! `e = q_ref - q`, `r = ed + Lambda e`, `qdd_r = qdd_ref + Lambda ed`; with the integral
//! action of the learning variant (Eq. L14 of `docs/paper-notes.md`, not in the paper)
//! `r = ed + Lambda e + Lambda_I z`, `qdd_r = qdd_ref + Lambda ed + Lambda_I z'`, `z' = e`,
//! each `|z_i|` bounded.
//!
//! Fuzzy estimates (Eqs. 15–16): `u_hat_i = xi_u(x)^T theta_u_i`,
//! `w_hat_ij = xi_w(x)^T theta_w_ij`, `x = [q, qd]`.
//!
//! Control (Eqs. 25–28), with `A = eps I + W_hat W_hat^T` and
//! `v = -U_hat + qdd_r + alpha r + beta W_hat r`:
//! - `tau_c = W_hat^T A^-1 v` (26), `tau_0 = eps A^-1 v` (28);
//! - `tau_r = r s / (||r||^2 + delta)` with `s = |r|^T (eps_u_hat + eps_w_hat |tau_c| + eps_tau_hat |tau_0|)` (27);
//! - `tau = tau_c + tau_r` (25), then clamped to the torque limit if one is set.
//!
//! Adaptation (Eqs. 29–34), integrated by explicit Euler with the loop's `dt` after the
//! torque is computed:
//! - `theta_u_i' = -lambda_u xi_u r_i` (29);
//! - `theta_w_ij' = -lambda_w xi_w r_i (tau_c_j - beta r_j)` (30);
//! - `eps_u_hat' = eta0 |r|` (31), `eps_w_hat' = eta0 |r| |tau_c|^T` (32),
//!   `eps_tau_hat' = eta0 |r|^T |tau_0|` (33);
//! - `delta' = -lambda0 s / (||r||^2 + delta)` (34).
//!
//! Signs and indices as decided in `docs/paper-notes.md`. [`Robustness`] holds the
//! deliberate departures from the printed law (all off in [`Robustness::as_printed`]).

use nalgebra::{DMatrix, DVector, linalg::Cholesky};
use serde::{Deserialize, Serialize};

use crate::composite::{CompositeParams, CompositeState, SpdBounds};
use crate::error::{ConfigError, StepError, check_input};
use crate::fuzzy::{FuzzyBasis, FuzzyConfig, GaussianSet};
use crate::trajectory::{JointRange, RefSample, Trajectory};

/// Modifications of the printed law. [`Robustness::as_printed`] turns all of them off;
/// [`Robustness::bounded`] (the default) makes every adaptive state stay in a known
/// compact set by construction (`docs/paper-notes.md`, "Bounded by construction",
/// Eqs. B1–B9).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Robustness {
    /// Lower bound on `delta` (projection of Eq. 34). 0 = as printed: `delta` may reach 0
    /// and then cross it. Range `[0, delta(0)]`.
    pub delta_min: f64,
    /// Leakage of `delta` back towards `delta(0)` [1/s]:
    /// `delta' = (34) + sigma_delta (delta0 - delta)` (Eq. B6). 0 = as printed (`delta`
    /// only ever falls). With it `[delta_min, delta0]` is invariant and `delta` recovers
    /// once `r` is small.
    pub delta_leakage: f64,
    /// Upper bound on each robust-gain estimate `eps_u_hat`, `eps_w_hat`, `eps_tau_hat`
    /// (projection of Eqs. 31–33 onto `[0, eps_hat_max]`). `inf` = as printed.
    pub eps_hat_max: f64,
    /// Leakage (sigma-modification) of the robust-gain estimates towards 0 [1/s]:
    /// `eps_hat' = (31–33) - sigma_eps eps_hat` (Eq. B5). 0 = as printed (they only ever
    /// grow).
    pub eps_leakage: f64,
    /// Leakage (sigma-modification) rate on `theta_u`, `theta_w` towards 0 [1/s]:
    /// `theta' = (law) - sigma theta` (Eq. B4). 0 = as printed.
    pub theta_leakage: f64,
    /// Bound on the Euclidean norm of each `theta_u_i` and `theta_w_ij` (projection onto a
    /// ball). `inf` = as printed.
    pub theta_max: f64,
    /// Box projection of each component of `theta_u` (each rule's consequent of `U_hat`)
    /// onto `[-theta_u_box, theta_u_box]` [rad/s^2] (Eq. B3). `inf` = none. Sized from the
    /// arm's largest `|U(x)|` on its working set.
    pub theta_u_box: f64,
    /// Box projection of each component of `theta_w` onto `[-theta_w_box, theta_w_box]`
    /// [rad/(N m s^2)] (Eq. B3). `inf` = none.
    pub theta_w_box: f64,
    /// Dead zone on `||r||` [rad/s] (Eq. B7): while `||r|| <= dead_zone` the robust-gain
    /// estimates and `delta` only leak (noise alone cannot pump them). 0 = none. Sized
    /// from the measurement noise: a few standard deviations of `r = ed + Lambda e`.
    pub dead_zone: f64,
    /// Stop adapting `theta` while the torque is saturated (conditional integration, an
    /// anti-windup; the leakage still acts). `false` = as printed (the paper has no limit).
    /// Off in [`Robustness::bounded`]: the box bounds the windup, and freezing a wrong
    /// `W_hat` at the limit can keep the torque there (a restart onto a moving arm).
    pub freeze_when_saturated: bool,
    /// Stop the robust-gain laws (31)-(33) and the fall of `delta` (34) while the torque is
    /// saturated (their leakages still act): while saturated the robust term is not what
    /// is applied, so growing it only winds it up. `false` = as printed.
    pub freeze_robust_when_saturated: bool,
}

impl Robustness {
    /// The law exactly as printed.
    pub fn as_printed() -> Self {
        Robustness {
            delta_min: 0.0,
            delta_leakage: 0.0,
            eps_hat_max: f64::INFINITY,
            eps_leakage: 0.0,
            theta_leakage: 0.0,
            theta_max: f64::INFINITY,
            theta_u_box: f64::INFINITY,
            theta_w_box: f64::INFINITY,
            dead_zone: 0.0,
            freeze_when_saturated: false,
            freeze_robust_when_saturated: false,
        }
    }

    /// The previous default (before issue 14): `delta >= 1e-3`, `eps_hat <= 10`,
    /// `||theta_i|| <= 1e3`, anti-windup on `theta` only. Bounded only by clips: under
    /// measurement noise its `delta` sits on the floor and its `eps_hat` and `theta_u` grow
    /// until they hit the clips (`docs/results.md`). Kept for the comparison.
    pub fn clipped() -> Self {
        Robustness {
            delta_min: 1e-3,
            eps_hat_max: 10.0,
            theta_max: 1e3,
            freeze_when_saturated: true,
            ..Self::as_printed()
        }
    }

    /// The default variant: bounded by construction (box projections of `theta`,
    /// leakage of every estimate towards its nominal value, a dead zone sized from the
    /// study's noise, conditional integration of the robust gains while saturated); see
    /// `docs/paper-notes.md`.
    pub fn bounded() -> Self {
        Robustness {
            delta_min: 1e-3,
            delta_leakage: BOUNDED_DELTA_LEAKAGE,
            eps_hat_max: BOUNDED_EPS_HAT_MAX,
            eps_leakage: BOUNDED_EPS_LEAKAGE,
            theta_leakage: BOUNDED_THETA_LEAKAGE,
            theta_max: f64::INFINITY,
            theta_u_box: BOUNDED_THETA_U_BOX,
            theta_w_box: BOUNDED_THETA_W_BOX,
            dead_zone: BOUNDED_DEAD_ZONE,
            freeze_when_saturated: false,
            freeze_robust_when_saturated: true,
        }
    }

    /// Old name of [`Robustness::bounded`].
    pub fn robust() -> Self {
        Self::bounded()
    }

    fn validate(&self, delta0: f64) -> Result<(), ConfigError> {
        let r = |name: &str, ok: bool, reason: &str| {
            if ok {
                Ok(())
            } else {
                Err(ConfigError::invalid(name.to_string(), reason.to_string()))
            }
        };
        let rate = |v: f64| v >= 0.0 && v.is_finite();
        r(
            "delta_min",
            self.delta_min >= 0.0 && self.delta_min <= delta0,
            "must be in [0, delta0]",
        )?;
        r(
            "delta_leakage",
            rate(self.delta_leakage),
            "must be finite and >= 0",
        )?;
        r(
            "eps_hat_max",
            self.eps_hat_max > 0.0,
            "must be > 0 (inf for no bound)",
        )?;
        r(
            "eps_leakage",
            rate(self.eps_leakage),
            "must be finite and >= 0",
        )?;
        r(
            "theta_leakage",
            rate(self.theta_leakage),
            "must be finite and >= 0",
        )?;
        for (name, v) in [
            ("theta_max", self.theta_max),
            ("theta_u_box", self.theta_u_box),
            ("theta_w_box", self.theta_w_box),
        ] {
            r(name, v > 0.0, "must be > 0 (inf for no bound)")?;
        }
        r("dead_zone", rate(self.dead_zone), "must be finite and >= 0")
    }
}

/// Default leakage of `delta` towards `delta0` [1/s] (Eq. B6).
pub const BOUNDED_DELTA_LEAKAGE: f64 = 0.5;
/// Default bound of the robust-gain estimates (Eq. B5).
pub const BOUNDED_EPS_HAT_MAX: f64 = 1.0;
/// Default leakage of the robust-gain estimates [1/s] (Eq. B5).
pub const BOUNDED_EPS_LEAKAGE: f64 = 0.5;
/// Default leakage of `theta` [1/s] (Eq. B4).
pub const BOUNDED_THETA_LEAKAGE: f64 = 0.01;
/// Default box of `theta_u` [rad/s^2] (Eq. B3).
pub const BOUNDED_THETA_U_BOX: f64 = 200.0;
/// Default box of `theta_w` (Eq. B3).
pub const BOUNDED_THETA_W_BOX: f64 = 10.0;
/// Default dead zone on `||r||` [rad/s] (Eq. B7).
pub const BOUNDED_DEAD_ZONE: f64 = 0.02;

// Parameters of the learning variant (`FarcParams::learning_for`), chosen and measured
// in `docs/paper-notes.md` ("The learning variant") and `docs/results.md`.
/// Sets on each joint angle, spread evenly over the reference's range widened by
/// [`LEARNING_Q_MARGIN`] on each side.
pub const LEARNING_Q_SETS: usize = 5;
/// Margin added on each side of each joint's reference range \[rad\].
pub const LEARNING_Q_MARGIN: f64 = 0.2;
/// Sets on each joint rate, over the reference's rate range widened by
/// [`LEARNING_QD_MARGIN`].
pub const LEARNING_QD_SETS: usize = 3;
/// Margin on each side of each joint's reference rate range [rad/s].
pub const LEARNING_QD_MARGIN: f64 = 0.2;
/// Width of every set as a fraction of the spacing of its centres.
pub const LEARNING_WIDTH_PER_SPACING: f64 = 0.6;
/// How far ahead the reference is sampled for its range \[s\] (15 periods of the circle;
/// the waypoint spline ends at 10 s).
pub const LEARNING_RANGE_HORIZON: f64 = 60.0;
/// `alpha` [1/s].
pub const LEARNING_ALPHA: f64 = 0.2;
/// `beta` [N m s/rad].
pub const LEARNING_BETA: f64 = 80.0;
/// `Lambda` [1/s].
pub const LEARNING_LAMBDA: f64 = 25.0;
/// `Lambda_I` of the integral action (Eq. L14) [1/s^2]: the error dynamics on `r = 0`,
/// `s^2 + Lambda s + Lambda_I`, damped at `zeta = 1/sqrt(2)` (`Lambda_I = Lambda^2 / 2`).
pub const LEARNING_INTEGRAL_RATE: f64 = LEARNING_LAMBDA * LEARNING_LAMBDA / 2.0;
/// Bound on each `|z_i|` of the integral action (Eq. L14) [rad s]: `Lambda_I z` up to
/// 3.1 rad/s in `r`.
pub const LEARNING_INTEGRAL_LIMIT: f64 = 0.01;
/// Tracking-error adaptation rates `lambda_u = lambda_w` (Eqs. 29–30). Small: with the
/// integral action (L14) carrying the local correction, the model is fitted by the
/// prediction error over the whole path (L10).
pub const LEARNING_LAMBDA_TRACKING: f64 = 0.02;
/// `epsilon` of Eqs. (26), (28): far below `w_min^2`, so `tau_c ~ W_hat^-1 (...)`.
pub const LEARNING_EPSILON: f64 = 1e-6;
/// Initial inverse inertia of every rule [rad/(N m s^2)] (Eq. L7): 1 / (2 kg m^2).
pub const LEARNING_W_INIT: f64 = 0.5;
/// Eigenvalue bounds of `W_hat` (Eq. L6): inertias between 0.05 and 50 kg m^2.
pub const LEARNING_W_MIN: f64 = 0.02;
pub const LEARNING_W_MAX: f64 = 20.0;
/// Filter bandwidth `a` of Eq. (L1) [rad/s].
pub const LEARNING_FILTER_BANDWIDTH: f64 = 20.0;
/// Normalized composite gain `gamma` of Eq. (L4) [1/s]: a memory `1/gamma` of 20 ms on
/// the excited directions (L10, L14).
pub const LEARNING_COMPOSITE_GAIN: f64 = 50.0;
/// Torque scale `tau_s` of Eq. (L4) [N m].
pub const LEARNING_TORQUE_SCALE: f64 = 50.0;
/// Outlier threshold of the prediction error, Eq. (L3) [rad/s^2]: ten times the gravity
/// acceleration of a metre-long link; far above what a model inside its bounds misses by
/// (after a ground -> orbit switch: ~15 rad/s^2 on Table 1's arm).
pub const LEARNING_OUTLIER_THRESHOLD: f64 = 100.0;
/// The identifier of Eq. (L13) as measured in paper-notes L13 (optional, not in
/// `farc-learning`): its gain from 100 to 5 /s with a time constant of 20 s.
pub fn learning_identifier() -> crate::composite::Identifier {
    crate::composite::Identifier {
        initial_gain: 100.0,
        final_gain: 5.0,
        anneal_time: 20.0,
    }
}

/// Whether the law integrates its adaptive laws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Adaptation {
    /// Every adaptive state is integrated (the law as designed).
    #[default]
    Running,
    /// Every adaptive state is held where it is (`theta`, the robust gains, `delta`); the
    /// torque uses the held model and the prediction filters keep running. For checking
    /// what the learned model carries, or holding a model learned on the ground.
    Frozen,
}

impl Default for Robustness {
    fn default() -> Self {
        Self::bounded()
    }
}

/// Default `epsilon` of the robust variant (Table 2 prints 0.001; the paper only asks for
/// "an arbitrary small positive real number").
pub const DEFAULT_EPSILON: f64 = 0.1;

/// Parameters of the FARC law. Defaults: Table 2 of the paper plus [`Robustness::robust`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FarcParams {
    /// `alpha`, diagonal, > 0 [1/s]. Table 2: diag(500, 500).
    pub alpha: Vec<f64>,
    /// `beta`, > 0. Table 2: 500.
    pub beta: f64,
    /// `Lambda`, diagonal, > 0 [1/s]. Table 2: diag(50, 50).
    pub lambda: Vec<f64>,
    /// Adaptation rate of `theta_u`, >= 0 (0 freezes `U_hat` at 0, for ablation). Table 2: 5.
    pub lambda_u: f64,
    /// Adaptation rate of `theta_w`, > 0. Table 2: 5.
    pub lambda_w: f64,
    /// Regularization `eps` of Eqs. 26 and 28, > 0. Table 2: 0.001; default
    /// [`DEFAULT_EPSILON`].
    pub epsilon: f64,
    /// Adaptation rate of the robust-gain estimates, >= 0. Table 2: 0.001.
    pub eta0: f64,
    /// Adaptation rate of `delta`, >= 0. Table 2: 0.001.
    pub lambda0: f64,
    /// `delta(0)`, > 0. Table 2: 1.
    pub delta0: f64,
    /// Fuzzy system for `U_hat`. Table 2: 3 sets on each of `[q, qd]`.
    pub fuzzy_u: FuzzyConfig,
    /// Fuzzy system for `W_hat`. Table 2: the same as `fuzzy_u`.
    pub fuzzy_w: FuzzyConfig,
    /// Per-joint torque limit [N m], > 0; `inf` = no limit (the paper's setting).
    pub torque_limit: Vec<f64>,
    /// Departures from the printed law.
    pub robustness: Robustness,
    /// Initial diagonal of every rule's `W_k` [rad/(N m s^2)], >= 0 (Eq. L7); the leakage
    /// of `theta_w` pulls towards it. 0 = Table 2 (`W_hat(0) = 0`).
    #[serde(default)]
    pub w_init: f64,
    /// Keep every rule's `W_k` symmetric with eigenvalues in these bounds (Eq. L6), so
    /// `W_hat(x)` is always invertible. `None` = Table 2 (no such constraint).
    #[serde(default)]
    pub w_spd: Option<SpdBounds>,
    /// Composite adaptation: the filtered prediction error also drives `theta` (Eqs.
    /// L1–L4). `None` = the printed adaptation, driven by `r` only.
    #[serde(default)]
    pub composite: Option<CompositeParams>,
    /// Integral action in the sliding variable (Eq. L14): `r = ed + Lambda e + Lambda_I z`,
    /// `z = integral of e`, bounded. `None` = the paper's `r`.
    #[serde(default)]
    pub integral: Option<IntegralAction>,
}

/// Integral action in the sliding variable (`docs/paper-notes.md`, Eq. L14):
/// `z' = e` with each `|z_i| <= limit` (held at the bound, and held while the torque is
/// limited), `r = ed + Lambda e + Lambda_I z`, `qdd_r = qdd_ref + Lambda ed + Lambda_I z'`.
/// It is feedback, not adaptation: [`Adaptation::Frozen`] keeps it running;
/// [`FarcLaw::reset`] sets `z = 0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegralAction {
    /// `Lambda_I` [1/s^2], >= 0 (0: `z` has no effect).
    pub rate: f64,
    /// Bound on each `|z_i|` [rad s], > 0.
    pub limit: f64,
}

impl FarcParams {
    /// The default: Table 2 for an `n`-joint arm, except `epsilon = 0.1` (Table 2: 0.001),
    /// with the default robustness. See `docs/paper-notes.md` for why.
    pub fn paper(n: usize) -> Self {
        FarcParams {
            epsilon: DEFAULT_EPSILON,
            ..Self::table2(n)
        }
    }

    /// Table 2 exactly (`epsilon = 0.001`), with the default robustness.
    pub fn table2(n: usize) -> Self {
        FarcParams {
            alpha: vec![500.0; n],
            beta: 500.0,
            lambda: vec![50.0; n],
            lambda_u: 5.0,
            lambda_w: 5.0,
            epsilon: 0.001,
            eta0: 0.001,
            lambda0: 0.001,
            delta0: 1.0,
            fuzzy_u: FuzzyConfig::paper(n),
            fuzzy_w: FuzzyConfig::paper(n),
            torque_limit: vec![f64::INFINITY; n],
            robustness: Robustness::default(),
            w_init: 0.0,
            w_spd: None,
            composite: None,
            integral: None,
        }
    }

    /// The learning variant for the Table 2 circle (two joints):
    /// [`FarcParams::learning_for`] the default trajectory.
    pub fn learning(n: usize) -> Self {
        let circle = crate::trajectory::TrajectoryConfig::default();
        if n == circle.n() {
            Self::learning_for(&circle)
        } else {
            Self::learning_over(&JointRange {
                q: vec![(-std::f64::consts::PI, std::f64::consts::PI); n],
                qd: vec![(-1.0, 1.0); n],
            })
        }
    }

    /// The learning variant `farc-learning` for a reference (issue 14 B;
    /// `docs/paper-notes.md`, "The learning variant"): [`FarcParams::learning_over`] the
    /// joint range `traj` sweeps in its first [`LEARNING_RANGE_HORIZON`] seconds.
    pub fn learning_for(traj: &impl Trajectory) -> Self {
        Self::learning_over(&JointRange::of(traj, LEARNING_RANGE_HORIZON, 0.01))
    }

    /// The learning variant over a joint range: composite adaptation (Eqs. L1–L4);
    /// `U_hat` on `[q, qd]` and `W_hat` on `q` only, with [`LEARNING_Q_SETS`] sets per
    /// angle and [`LEARNING_QD_SETS`] per rate spread over the range plus a margin;
    /// `W_hat` kept symmetric positive definite (L6), started at a nominal inverse inertia
    /// (L7); feedback gains 10x below Table 2's effective stiffness: `beta Lambda = 2000`
    /// N m/rad, and at most `(alpha / w_min + beta) Lambda = 2250` N m/rad whatever
    /// `W_hat` learns.
    pub fn learning_over(range: &JointRange) -> Self {
        let n = range.q.len();
        let spread = |(lo, hi): (f64, f64), margin: f64, k: usize| -> Vec<GaussianSet> {
            let (lo, hi) = (lo - margin, hi + margin);
            let spacing = (hi - lo) / (k - 1) as f64;
            (0..k)
                .map(|i| GaussianSet {
                    centre: lo + spacing * i as f64,
                    width: LEARNING_WIDTH_PER_SPACING * spacing,
                })
                .collect()
        };
        let q_sets: Vec<Vec<GaussianSet>> = range
            .q
            .iter()
            .map(|&r| spread(r, LEARNING_Q_MARGIN, LEARNING_Q_SETS))
            .collect();
        let mut sets = q_sets.clone();
        sets.extend(
            range
                .qd
                .iter()
                .map(|&r| spread(r, LEARNING_QD_MARGIN, LEARNING_QD_SETS)),
        );
        let fuzzy_u = FuzzyConfig {
            inputs: (0..2 * n).collect(),
            sets,
        };
        let fuzzy_w = FuzzyConfig {
            inputs: (0..n).collect(),
            sets: q_sets,
        };
        FarcParams {
            alpha: vec![LEARNING_ALPHA; n],
            beta: LEARNING_BETA,
            lambda: vec![LEARNING_LAMBDA; n],
            lambda_u: LEARNING_LAMBDA_TRACKING,
            lambda_w: LEARNING_LAMBDA_TRACKING,
            epsilon: LEARNING_EPSILON,
            fuzzy_u,
            fuzzy_w,
            robustness: Robustness {
                // Bounded by the box on theta_u and the eigenvalue bounds of W_hat (L6);
                // a leakage would bias the weakly excited directions (docs/paper-notes.md).
                theta_leakage: 0.0,
                theta_w_box: f64::INFINITY,
                // The tracking-error gradient is held while saturated; the prediction
                // error (formed with the applied torque) keeps learning, so a wrong
                // W_hat cannot lock the torque at its limit.
                freeze_when_saturated: true,
                ..Robustness::bounded()
            },
            w_init: LEARNING_W_INIT,
            w_spd: Some(SpdBounds {
                w_min: LEARNING_W_MIN,
                w_max: LEARNING_W_MAX,
            }),
            composite: Some(CompositeParams {
                filter_bandwidth: LEARNING_FILTER_BANDWIDTH,
                gain: LEARNING_COMPOSITE_GAIN,
                torque_scale: LEARNING_TORQUE_SCALE,
                outlier_threshold: LEARNING_OUTLIER_THRESHOLD,
                schedule: None,
                // Optional (L13): measured, not the default.
                identifier: None,
            }),
            integral: Some(IntegralAction {
                rate: LEARNING_INTEGRAL_RATE,
                limit: LEARNING_INTEGRAL_LIMIT,
            }),
            ..Self::table2(n)
        }
    }

    /// Table 2 with the law exactly as printed.
    pub fn paper_as_printed(n: usize) -> Self {
        FarcParams {
            robustness: Robustness::as_printed(),
            ..Self::table2(n)
        }
    }

    pub fn n(&self) -> usize {
        self.alpha.len()
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let n = self.n();
        if n == 0 {
            return Err(ConfigError::invalid("alpha", "needs one value per joint"));
        }
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::invalid(
                    name.to_string(),
                    format!("must be finite and > 0, got {v}"),
                ))
            }
        };
        let nonneg = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(ConfigError::invalid(
                    name.to_string(),
                    format!("must be finite and >= 0, got {v}"),
                ))
            }
        };
        for (name, v) in [
            ("alpha", &self.alpha),
            ("lambda", &self.lambda),
            ("torque_limit", &self.torque_limit),
        ] {
            if v.len() != n {
                return Err(ConfigError::invalid(
                    name,
                    format!("needs {n} values, got {}", v.len()),
                ));
            }
        }
        for &a in &self.alpha {
            pos("alpha", a)?;
        }
        for &l in &self.lambda {
            pos("lambda", l)?;
        }
        for &l in &self.torque_limit {
            if l.is_nan() || l <= 0.0 {
                return Err(ConfigError::invalid(
                    "torque_limit",
                    format!("must be > 0 (inf = none), got {l}"),
                ));
            }
        }
        pos("beta", self.beta)?;
        nonneg("lambda_u", self.lambda_u)?;
        pos("lambda_w", self.lambda_w)?;
        pos("epsilon", self.epsilon)?;
        nonneg("eta0", self.eta0)?;
        nonneg("lambda0", self.lambda0)?;
        pos("delta0", self.delta0)?;
        self.fuzzy_u.validate(2 * n)?;
        self.fuzzy_w.validate(2 * n)?;
        nonneg("w_init", self.w_init)?;
        if let Some(ia) = &self.integral {
            nonneg("integral.rate", ia.rate)?;
            pos("integral.limit", ia.limit)?;
        }
        if let Some(b) = &self.w_spd {
            b.validate(n)?;
            if !(self.w_init >= b.w_min && self.w_init <= b.w_max) {
                return Err(ConfigError::invalid(
                    "w_init",
                    format!(
                        "must be inside the W_hat bounds [{}, {}], got {}",
                        b.w_min, b.w_max, self.w_init
                    ),
                ));
            }
        }
        if let Some(c) = &self.composite {
            c.validate()?;
        }
        self.robustness.validate(self.delta0)
    }
}

/// Everything one step computed, for diagnostics. Vectors have length `n`.
#[derive(Debug, Clone)]
pub struct FarcTerms {
    /// Torque to apply (after the limit) [N m].
    pub tau: DVector<f64>,
    /// `tau_c`, Eq. (26).
    pub tau_c: DVector<f64>,
    /// `tau_r`, Eq. (27).
    pub tau_r: DVector<f64>,
    /// `tau_0`, Eq. (28) (not applied; it enters the robust gain).
    pub tau_0: DVector<f64>,
    /// `e = q_ref - q` \[rad\].
    pub e: DVector<f64>,
    /// `ed = qd_ref - qd` [rad/s].
    pub ed: DVector<f64>,
    /// `r = ed + Lambda e` [rad/s].
    pub r: DVector<f64>,
    /// `U_hat(x)` [rad/s^2].
    pub u_hat: DVector<f64>,
    /// `W_hat(x)` (n x n).
    pub w_hat: DMatrix<f64>,
    /// Robust gain `s` of Eq. (27).
    pub s: f64,
    /// `delta` used in this step.
    pub delta: f64,
    /// `eps_tau_hat` used in this step.
    pub eps_tau_hat: f64,
    /// Whether any joint hit its torque limit.
    pub saturated: bool,
}

/// Adaptive state: the estimates the law integrates.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveState {
    /// `theta_u` (n x m_u), row `i` = `theta_u_i`.
    pub theta_u: DMatrix<f64>,
    /// `theta_w` (n^2 x m_w), row `i n + j` = `theta_w_ij`.
    pub theta_w: DMatrix<f64>,
    /// `eps_u_hat'` (n).
    pub eps_u: DVector<f64>,
    /// `eps_w_hat'` (n x n).
    pub eps_w: DMatrix<f64>,
    /// `eps_tau_hat`.
    pub eps_tau: f64,
    /// `delta`.
    pub delta: f64,
}

/// Sizes of the adaptive state, for boundedness checks and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AdaptiveNorms {
    /// Largest `|theta_u|` component (the box of Eq. B3 bounds it).
    pub theta_u_max: f64,
    /// Largest `|theta_w|` component.
    pub theta_w_max: f64,
    /// Frobenius norms of `theta_u` and `theta_w`.
    pub theta_u_norm: f64,
    pub theta_w_norm: f64,
    /// Largest robust-gain estimate (`eps_u_hat`, `eps_w_hat`, `eps_tau_hat`).
    pub eps_hat_max: f64,
    /// `delta`.
    pub delta: f64,
}

impl AdaptiveNorms {
    /// Componentwise maximum (`delta`: the minimum), to track peaks over a run.
    pub fn peak(&mut self, o: &AdaptiveNorms) {
        self.theta_u_max = self.theta_u_max.max(o.theta_u_max);
        self.theta_w_max = self.theta_w_max.max(o.theta_w_max);
        self.theta_u_norm = self.theta_u_norm.max(o.theta_u_norm);
        self.theta_w_norm = self.theta_w_norm.max(o.theta_w_norm);
        self.eps_hat_max = self.eps_hat_max.max(o.eps_hat_max);
        self.delta = self.delta.min(o.delta);
    }

    /// The starting point of [`AdaptiveNorms::peak`]: zeros, `delta = inf`.
    pub fn empty() -> Self {
        AdaptiveNorms {
            delta: f64::INFINITY,
            ..Default::default()
        }
    }
}

impl AdaptiveState {
    /// The sizes of each part of the state (allocation-free).
    pub fn norms(&self) -> AdaptiveNorms {
        let amax = |s: &[f64]| s.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let eps = amax(self.eps_u.as_slice())
            .max(amax(self.eps_w.as_slice()))
            .max(self.eps_tau.abs());
        AdaptiveNorms {
            theta_u_max: amax(self.theta_u.as_slice()),
            theta_w_max: amax(self.theta_w.as_slice()),
            theta_u_norm: self.theta_u.norm(),
            theta_w_norm: self.theta_w.norm(),
            eps_hat_max: eps,
            delta: self.delta,
        }
    }

    /// Largest absolute value among all estimates (a boundedness measure).
    pub fn max_abs(&self) -> f64 {
        let mut m = [self.eps_tau.abs(); 4];
        for s in [
            self.theta_u.as_slice(),
            self.theta_w.as_slice(),
            self.eps_u.as_slice(),
            self.eps_w.as_slice(),
        ] {
            let mut chunks = s.chunks_exact(4);
            for c in &mut chunks {
                for k in 0..4 {
                    let v = c[k].abs();
                    if v > m[k] {
                        m[k] = v;
                    }
                }
            }
            for &v in chunks.remainder() {
                let v = v.abs();
                if v > m[0] {
                    m[0] = v;
                }
            }
        }
        m.iter().fold(0.0f64, |a, &b| a.max(b))
    }
}

/// The FARC law with its adaptive state and preallocated buffers. [`FarcLaw::step`]
/// allocates nothing.
#[derive(Debug, Clone)]
pub struct FarcLaw {
    params: FarcParams,
    basis_u: FuzzyBasis,
    basis_w: FuzzyBasis,
    /// Whether both approximators use the same basis (computed once per step).
    shared_basis: bool,
    state: AdaptiveState,
    terms: FarcTerms,
    /// Filters of the composite adaptation (Eqs. L1–L4), if it is on.
    composite: Option<CompositeState>,
    adaptation: Adaptation,
    /// `z`, the bounded integral of `e` (Eq. L14) [rad s].
    z: DVector<f64>,
    x: Vec<f64>,
    qdd_r: DVector<f64>,
    v: DVector<f64>,
    y: DVector<f64>,
    a: DMatrix<f64>,
}

impl FarcLaw {
    pub fn new(params: FarcParams) -> Result<Self, ConfigError> {
        params.validate()?;
        let n = params.n();
        let basis_u = FuzzyBasis::new(params.fuzzy_u.clone());
        let basis_w = FuzzyBasis::new(params.fuzzy_w.clone());
        let (mu, mw) = (basis_u.rules(), basis_w.rules());
        let zv = || DVector::zeros(n);
        let mut law = FarcLaw {
            shared_basis: params.fuzzy_u == params.fuzzy_w,
            basis_u,
            basis_w,
            state: AdaptiveState {
                theta_u: DMatrix::zeros(n, mu),
                theta_w: DMatrix::zeros(n * n, mw),
                eps_u: zv(),
                eps_w: DMatrix::zeros(n, n),
                eps_tau: 0.0,
                delta: params.delta0,
            },
            terms: FarcTerms {
                tau: zv(),
                tau_c: zv(),
                tau_r: zv(),
                tau_0: zv(),
                e: zv(),
                ed: zv(),
                r: zv(),
                u_hat: zv(),
                w_hat: DMatrix::zeros(n, n),
                s: 0.0,
                delta: params.delta0,
                eps_tau_hat: 0.0,
                saturated: false,
            },
            composite: params
                .composite
                .as_ref()
                .map(|c| CompositeState::new(n, mu, mw, c.identifier.is_some())),
            adaptation: Adaptation::Running,
            z: zv(),
            x: vec![0.0; 2 * n],
            qdd_r: zv(),
            v: zv(),
            y: zv(),
            a: DMatrix::zeros(n, n),
            params,
        };
        law.reset();
        Ok(law)
    }

    /// Back to the initial adaptive state: Table 2's (all estimates 0, `delta = delta0`),
    /// except each rule's `W_k = w_init I` (Eq. L7; 0 in Table 2). The composite filters
    /// forget their past.
    pub fn reset(&mut self) {
        let n = self.params.n();
        let s = &mut self.state;
        s.theta_u.fill(0.0);
        s.theta_w.fill(0.0);
        if self.params.w_init != 0.0 {
            for col in s.theta_w.as_mut_slice().chunks_exact_mut(n * n) {
                for i in 0..n {
                    col[i * n + i] = self.params.w_init;
                }
            }
        }
        if let Some(c) = &mut self.composite {
            c.reset();
            c.start_identifier(&s.theta_u, &s.theta_w);
        }
        s.eps_u.fill(0.0);
        s.eps_w.fill(0.0);
        s.eps_tau = 0.0;
        s.delta = self.params.delta0;
        self.z.fill(0.0);
    }

    pub fn params(&self) -> &FarcParams {
        &self.params
    }

    pub fn n(&self) -> usize {
        self.params.n()
    }

    pub fn state(&self) -> &AdaptiveState {
        &self.state
    }

    /// The terms of the last successful step.
    pub fn terms(&self) -> &FarcTerms {
        &self.terms
    }

    /// The composite filters (filtered measured and predicted accelerations, Eqs. L1–L3)
    /// as of the last step, if the composite adaptation is on.
    pub fn composite(&self) -> Option<&CompositeState> {
        self.composite.as_ref()
    }

    /// Effective feedback stiffness of the last step [N m/rad]: the spectral norm of
    /// `d tau_c / d e = W_hat^T A^-1 (alpha + beta W_hat) Lambda` (Eqs. 13, 26) at the
    /// step's `W_hat`, the model held (with `epsilon -> 0`: `(alpha W_hat^-1 + beta)
    /// Lambda`). Table 2 with a learned `W_hat` gives about `beta Lambda = 25 000`.
    /// Allocates: a diagnostic, not for the control path.
    pub fn effective_stiffness(&self) -> f64 {
        let n = self.n();
        let p = &self.params;
        let w = &self.terms.w_hat;
        let a = DMatrix::identity(n, n) * p.epsilon + w * w.transpose();
        let Some(a_inv) = a.try_inverse() else {
            return f64::INFINITY;
        };
        let fb = DMatrix::from_diagonal(&DVector::from_column_slice(&p.alpha)) + w * p.beta;
        let k = w.transpose()
            * a_inv
            * fb
            * DMatrix::from_diagonal(&DVector::from_column_slice(&p.lambda));
        k.singular_values().max()
    }

    pub fn adaptation(&self) -> Adaptation {
        self.adaptation
    }

    /// `z`, the integral of `e` of the integral action (Eq. L14) [rad s]; zeros without it.
    pub fn integral_state(&self) -> &[f64] {
        self.z.as_slice()
    }

    /// Run or hold every adaptive law (see [`Adaptation`]). The state is kept either way.
    ///
    /// With an identifier (Eq. L13), freezing holds the identifier's model: it replaces the
    /// law's `theta_u`, `theta_w` (the law's own estimate is the fast, local one).
    pub fn set_adaptation(&mut self, adaptation: Adaptation) {
        if adaptation == Adaptation::Frozen
            && self.adaptation == Adaptation::Running
            && let Some(c) = self.composite.as_ref().filter(|c| c.has_identifier())
        {
            self.state.theta_u.copy_from(&c.theta_u_s);
            self.state.theta_w.copy_from(&c.theta_w_s);
        }
        self.adaptation = adaptation;
    }

    /// Set the torque limit at run time (validated like the parameter).
    pub fn set_torque_limit(&mut self, limit: &[f64]) -> Result<(), ConfigError> {
        let mut p = self.params.clone();
        p.torque_limit = limit.to_vec();
        p.validate()?;
        self.params.torque_limit.copy_from_slice(limit);
        Ok(())
    }

    /// Change gains, limits and robustness at run time, keeping the adaptive state. The
    /// fuzzy systems, the joint count and `delta0` must stay as they are (they shape or
    /// seed the adaptive state); changing them is an error and changes nothing.
    pub fn set_params(&mut self, params: FarcParams) -> Result<(), ConfigError> {
        params.validate()?;
        if params.n() != self.n() {
            return Err(ConfigError::invalid(
                "alpha",
                "the joint count cannot change at run time",
            ));
        }
        if params.fuzzy_u != self.params.fuzzy_u || params.fuzzy_w != self.params.fuzzy_w {
            return Err(ConfigError::invalid(
                "fuzzy",
                "the fuzzy systems cannot change at run time",
            ));
        }
        if params.delta0 != self.params.delta0 {
            return Err(ConfigError::invalid(
                "delta0",
                "delta(0) only matters at start-up",
            ));
        }
        if params.w_init != self.params.w_init {
            return Err(ConfigError::invalid(
                "w_init",
                "the initial W_hat only matters at start-up",
            ));
        }
        let identifier = |p: &FarcParams| p.composite.as_ref().map(|c| c.identifier.is_some());
        if identifier(&params) != identifier(&self.params) {
            return Err(ConfigError::invalid(
                "composite.identifier",
                "the identifier cannot be switched on or off at run time",
            ));
        }
        if params.composite.is_some() != self.params.composite.is_some() {
            return Err(ConfigError::invalid(
                "composite",
                "the composite adaptation cannot be switched on or off at run time",
            ));
        }
        // z stays in the (possibly new) box; without the integral action it is forgotten,
        // so switching it back on starts from z = 0, not from a stale integral.
        match &params.integral {
            Some(ia) => self.z.apply(|z| *z = z.clamp(-ia.limit, ia.limit)),
            None => self.z.fill(0.0),
        }
        self.params = params;
        Ok(())
    }

    /// One control period: compute the torque from the measured `q`, `qd` and the
    /// reference, then integrate the adaptive laws over `dt` \[s\].
    ///
    /// On error nothing changes (inputs are checked first; a non-finite result of the law
    /// leaves the adaptive state as it was) and the caller must apply a safe torque.
    pub fn step(
        &mut self,
        q: &[f64],
        qd: &[f64],
        reference: &RefSample,
        dt: f64,
    ) -> Result<&FarcTerms, StepError> {
        let n = self.n();
        check_input("q", q, n)?;
        check_input("qd", qd, n)?;
        check_input("q_ref", &reference.q, n)?;
        check_input("qd_ref", &reference.qd, n)?;
        check_input("qdd_ref", &reference.qdd, n)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(StepError::BadStep(dt));
        }
        let p = &self.params;
        let st = &self.state;
        let t = &mut self.terms;

        // Eqs. (12)-(14).
        for i in 0..n {
            t.e[i] = reference.q[i] - q[i];
            t.ed[i] = reference.qd[i] - qd[i];
            t.r[i] = t.ed[i] + p.lambda[i] * t.e[i];
            self.qdd_r[i] = reference.qdd[i] + p.lambda[i] * t.ed[i];
        }
        // Integral action (Eq. L14): z' = e, held at its bound (and then q_r' has no
        // Lambda_I e term: z does not move).
        if let Some(ia) = &p.integral {
            for i in 0..n {
                let moving = !((self.z[i] >= ia.limit && t.e[i] > 0.0)
                    || (self.z[i] <= -ia.limit && t.e[i] < 0.0));
                t.r[i] += ia.rate * self.z[i];
                if moving {
                    self.qdd_r[i] += ia.rate * t.e[i];
                }
            }
        }
        // Fuzzy basis on x = [q, qd]; Eqs. (15)-(16).
        self.x[..n].copy_from_slice(q);
        self.x[n..].copy_from_slice(qd);
        self.basis_u.evaluate(&self.x);
        if !self.shared_basis {
            self.basis_w.evaluate(&self.x);
        }
        let xi_u = self.basis_u.xi();
        let xi_w = if self.shared_basis {
            self.basis_u.xi()
        } else {
            self.basis_w.xi()
        };
        match n {
            2 => {
                let u = dot_cols::<2>(st.theta_u.as_slice(), xi_u);
                let w = dot_cols::<4>(st.theta_w.as_slice(), xi_w);
                t.u_hat.as_mut_slice().copy_from_slice(&u);
                for i in 0..2 {
                    for j in 0..2 {
                        t.w_hat[(i, j)] = w[i * 2 + j];
                    }
                }
            }
            3 => {
                let u = dot_cols::<3>(st.theta_u.as_slice(), xi_u);
                let w = dot_cols::<9>(st.theta_w.as_slice(), xi_w);
                t.u_hat.as_mut_slice().copy_from_slice(&u);
                for i in 0..3 {
                    for j in 0..3 {
                        t.w_hat[(i, j)] = w[i * 3 + j];
                    }
                }
            }
            _ => {
                for i in 0..n {
                    t.u_hat[i] = dot_row(&st.theta_u, i, xi_u);
                    for j in 0..n {
                        t.w_hat[(i, j)] = dot_row(&st.theta_w, i * n + j, xi_w);
                    }
                }
            }
        }
        // v = -U_hat + qdd_r + alpha r + beta W_hat r.
        for i in 0..n {
            let mut wr = 0.0;
            for j in 0..n {
                wr += t.w_hat[(i, j)] * t.r[j];
            }
            self.v[i] = -t.u_hat[i] + self.qdd_r[i] + p.alpha[i] * t.r[i] + p.beta * wr;
        }
        // A = eps I + W_hat W_hat^T, y = A^-1 v; Eqs. (26), (28).
        for i in 0..n {
            for j in 0..n {
                let mut s = 0.0;
                for k in 0..n {
                    s += t.w_hat[(i, k)] * t.w_hat[(j, k)];
                }
                self.a[(i, j)] = s + if i == j { p.epsilon } else { 0.0 };
            }
        }
        self.y.copy_from(&self.v);
        if self.a.iter().chain(self.y.iter()).any(|v| !v.is_finite()) {
            return Err(StepError::NonFiniteOutput { what: "tau_c" });
        }
        // A is symmetric positive definite (eps > 0) and finite: the unchecked
        // factorization is valid. Moving the buffer in and out keeps this allocation-free.
        let a = std::mem::replace(&mut self.a, DMatrix::zeros(0, 0));
        let chol = Cholesky::new_unchecked(a);
        chol.solve_mut(&mut self.y);
        self.a = chol.unpack();
        for i in 0..n {
            let mut s = 0.0;
            for k in 0..n {
                s += t.w_hat[(k, i)] * self.y[k];
            }
            t.tau_c[i] = s;
            t.tau_0[i] = p.epsilon * self.y[i];
        }
        // Robust term, Eq. (27).
        let mut s = 0.0;
        for i in 0..n {
            let mut k = st.eps_u[i] + st.eps_tau * t.tau_0[i].abs();
            for j in 0..n {
                k += st.eps_w[(i, j)] * t.tau_c[j].abs();
            }
            s += t.r[i].abs() * k;
        }
        let r2 = t.r.norm_squared();
        let denom = r2 + st.delta;
        t.s = s;
        t.delta = st.delta;
        t.eps_tau_hat = st.eps_tau;
        t.saturated = false;
        for i in 0..n {
            t.tau_r[i] = if s == 0.0 { 0.0 } else { t.r[i] * s / denom };
            let raw = t.tau_c[i] + t.tau_r[i];
            let lim = p.torque_limit[i];
            t.tau[i] = raw.clamp(-lim, lim);
            t.saturated |= raw.abs() > lim;
        }
        if t.tau.iter().any(|v| !v.is_finite()) {
            return Err(StepError::NonFiniteOutput { what: "tau" });
        }

        // Integral state (Eq. L14), held while the torque is limited (anti-windup); it is
        // feedback, not adaptation: a frozen law keeps it.
        if let Some(ia) = &p.integral
            && !t.saturated
        {
            for i in 0..n {
                self.z[i] = (self.z[i] + t.e[i] * dt).clamp(-ia.limit, ia.limit);
            }
        }

        // Adaptation, Eqs. (29)-(34), explicit Euler over dt, with the modifications of
        // `Robustness` (Eqs. B3-B8 of docs/paper-notes.md).
        let rb = &p.robustness;
        let st = &mut self.state;
        // Composite adaptation, Eqs. (L1)-(L4): the prediction error of the model as it
        // was over the last period, then its normalized-gradient step.
        if let (Some(c), Some(cp)) = (&mut self.composite, &p.composite) {
            c.measure(cp, qd, dt, &st.theta_u, &st.theta_w);
            if self.adaptation == Adaptation::Running {
                c.update(cp, dt, &mut st.theta_u, &mut st.theta_w);
            }
        }
        if self.adaptation == Adaptation::Frozen {
            if let (Some(c), Some(cp)) = (&mut self.composite, &p.composite) {
                c.advance_regressors(cp, dt, xi_u, xi_w, t.tau.as_slice());
            }
            return Ok(&self.terms);
        }
        let delta_rate = -p.lambda0 * s / denom;
        // Conditional integration (B8): while saturated the applied torque is not the law's.
        // And no adaptation on a sample the composite filters cannot use (an outlier or
        // the restart right after one, L3).
        let suspect = self.composite.as_ref().is_some_and(|c| !c.sample_usable());
        let adapt_theta = !(suspect || (rb.freeze_when_saturated && t.saturated));
        // Dead zone (B7) for the robust-gain estimates and delta.
        let outside_dead_zone = rb.dead_zone == 0.0 || r2 > rb.dead_zone * rb.dead_zone;
        let adapt_robust = !(rb.freeze_robust_when_saturated && t.saturated) && outside_dead_zone;
        let decay = (1.0 - rb.theta_leakage * dt).max(0.0);
        let bounds = Bounds {
            ball: rb.theta_max,
            boxed: rb.theta_u_box,
        };
        let bounds_w = Bounds {
            ball: rb.theta_max,
            boxed: rb.theta_w_box,
        };
        if adapt_theta || decay != 1.0 {
            let on = if adapt_theta { dt } else { 0.0 };
            let gu = |i: usize| -p.lambda_u * t.r[i] * on;
            let gw =
                |i: usize, j: usize| -p.lambda_w * t.r[i] * (t.tau_c[j] - p.beta * t.r[j]) * on;
            let fixed = match n {
                2 => {
                    update_cols::<2>(&mut st.theta_u, xi_u, [gu(0), gu(1)], decay, bounds);
                    update_cols::<4>(
                        &mut st.theta_w,
                        xi_w,
                        [gw(0, 0), gw(0, 1), gw(1, 0), gw(1, 1)],
                        decay,
                        bounds_w,
                    );
                    true
                }
                3 => {
                    update_cols::<3>(&mut st.theta_u, xi_u, [gu(0), gu(1), gu(2)], decay, bounds);
                    update_cols::<9>(
                        &mut st.theta_w,
                        xi_w,
                        std::array::from_fn(|r| gw(r / 3, r % 3)),
                        decay,
                        bounds_w,
                    );
                    true
                }
                _ => false,
            };
            for i in 0..if fixed { 0 } else { n } {
                update_row(&mut st.theta_u, i, xi_u, gu(i), decay, bounds);
                for j in 0..n {
                    update_row(&mut st.theta_w, i * n + j, xi_w, gw(i, j), decay, bounds_w);
                }
            }
            // The leakage of theta_w pulls towards its prior w_init I (Eq. L7), not 0.
            if p.w_init != 0.0 && decay != 1.0 {
                let pull = (1.0 - decay) * p.w_init;
                for col in st.theta_w.as_mut_slice().chunks_exact_mut(n * n) {
                    for i in 0..n {
                        col[i * n + i] += pull;
                    }
                }
            }
        }
        // W_hat symmetric positive definite, Eq. (L6); the identifier's model too (L13),
        // and its theta_u kept in the law's box.
        if let Some(b) = &p.w_spd {
            b.project(&mut st.theta_w, n);
        }
        if let Some(c) = self.composite.as_mut().filter(|c| c.has_identifier()) {
            if let Some(b) = &p.w_spd {
                b.project(&mut c.theta_w_s, n);
            }
            let boxed = rb.theta_u_box;
            if boxed.is_finite() {
                c.theta_u_s.apply(|v| *v = v.clamp(-boxed, boxed));
            }
        }
        if let (Some(c), Some(cp)) = (&mut self.composite, &p.composite) {
            c.advance_regressors(cp, dt, xi_u, xi_w, t.tau.as_slice());
        }
        // Robust gains, Eqs. (31)-(33) with leakage (B5), projected onto [0, eps_hat_max].
        // `on` is exactly 0 or 1 and `keep` exactly 1 without leakage: the printed law's
        // arithmetic is unchanged to the bit.
        let on = if adapt_robust { 1.0 } else { 0.0 };
        let keep = (1.0 - rb.eps_leakage * dt).max(0.0);
        let mut r_dot_tau0 = 0.0;
        for i in 0..n {
            let ri = t.r[i].abs();
            st.eps_u[i] = (keep * st.eps_u[i] + on * (p.eta0 * ri * dt)).min(rb.eps_hat_max);
            for j in 0..n {
                st.eps_w[(i, j)] = (keep * st.eps_w[(i, j)]
                    + on * (p.eta0 * ri * t.tau_c[j].abs() * dt))
                    .min(rb.eps_hat_max);
            }
            r_dot_tau0 += ri * t.tau_0[i].abs();
        }
        st.eps_tau = (keep * st.eps_tau + on * (p.eta0 * r_dot_tau0 * dt)).min(rb.eps_hat_max);
        // delta, Eq. (34) with leakage towards delta0 (B6), projected onto [delta_min, .].
        if adapt_robust {
            st.delta += delta_rate * dt;
        }
        st.delta += rb.delta_leakage * (p.delta0 - st.delta) * dt;
        if rb.delta_min > 0.0 {
            st.delta = st.delta.max(rb.delta_min);
        }
        Ok(&self.terms)
    }
}

/// Row dot products `theta_row . xi` for all `R` rows of a column-major `R x m` matrix
/// at once, in registers; same summation order per row as [`dot_row`].
#[inline]
fn dot_cols<const R: usize>(th: &[f64], xi: &[f64]) -> [f64; R] {
    let mut acc = [0.0; R];
    for (col, x) in th.chunks_exact(R).zip(xi) {
        for r in 0..R {
            acc[r] += col[r] * x;
        }
    }
    acc
}

/// Projection set of one row of `theta`: the box `|theta_k| <= boxed` intersected with
/// the ball `|theta| <= ball` (either may be infinite). Projecting first onto the box and
/// then scaling into the ball stays in both (scaling keeps the box).
#[derive(Debug, Clone, Copy)]
struct Bounds {
    ball: f64,
    boxed: f64,
}

/// [`update_row`] for all `R` rows at once.
#[inline]
fn update_cols<const R: usize>(
    m: &mut DMatrix<f64>,
    xi: &[f64],
    gain: [f64; R],
    decay: f64,
    b: Bounds,
) {
    let mut norm2 = [0.0; R];
    let boxed = b.boxed;
    for (col, x) in m.as_mut_slice().chunks_exact_mut(R).zip(xi) {
        for r in 0..R {
            let v = (decay * col[r] + gain[r] * x).clamp(-boxed, boxed);
            col[r] = v;
            norm2[r] += v * v;
        }
    }
    let max = b.ball;
    if max.is_finite() {
        for r in 0..R {
            if norm2[r] > max * max {
                let scale = max / norm2[r].sqrt();
                for col in m.as_mut_slice().chunks_exact_mut(R) {
                    col[r] *= scale;
                }
            }
        }
    }
}

#[inline]
fn dot_row(m: &DMatrix<f64>, row: usize, xi: &[f64]) -> f64 {
    let mut s = 0.0;
    for (k, x) in xi.iter().enumerate() {
        s += m[(row, k)] * x;
    }
    s
}

/// `theta_row <- decay * theta_row + gain * xi`, then project onto the box and the ball
/// of `b`.
#[inline]
fn update_row(m: &mut DMatrix<f64>, row: usize, xi: &[f64], gain: f64, decay: f64, b: Bounds) {
    let mut norm2 = 0.0;
    for (k, x) in xi.iter().enumerate() {
        let v = (decay * m[(row, k)] + gain * x).clamp(-b.boxed, b.boxed);
        m[(row, k)] = v;
        norm2 += v * v;
    }
    let max = b.ball;
    if max.is_finite() && norm2 > max * max {
        let scale = max / norm2.sqrt();
        for k in 0..xi.len() {
            m[(row, k)] *= scale;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(n: usize) -> RefSample {
        let mut s = RefSample::zeros(n);
        s.q.iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v = 0.1 * i as f64 + 0.3);
        s.qd.iter_mut().for_each(|v| *v = 0.2);
        s.qdd.iter_mut().for_each(|v| *v = -0.1);
        s
    }

    #[test]
    fn first_step_from_zero_estimates_applies_no_torque() {
        // With theta_w = 0 the law's W_hat is 0, so tau_c = 0; the robust gains start at 0,
        // so tau_r = 0 too: the printed law starts from zero torque and must learn.
        let mut law = FarcLaw::new(FarcParams::paper_as_printed(2)).unwrap();
        let t = law
            .step(&[0.0, 0.0], &[0.0, 0.0], &sample(2), 1e-3)
            .unwrap();
        assert_eq!(t.tau.as_slice(), &[0.0, 0.0]);
        // tau_0 = v (A = eps I and eps A^-1 = I): qdd_r + alpha r.
        let r0 = 0.2 + 50.0 * 0.3;
        assert!((t.tau_0[0] - (-0.1 + 50.0 * 0.2 + 500.0 * r0)).abs() < 1e-9);
        // and the adaptation moved theta_w by lambda_w * beta * xi r_i r_j dt.
        let st = law.state();
        assert!(st.theta_w.iter().all(|v| *v >= 0.0) && st.theta_w.max() > 0.0);
        assert!(st.theta_u.max() < 0.0, "r > 0 drives theta_u down (Eq. 29)");
    }

    #[test]
    fn tau_c_and_tau_0_satisfy_w_hat_tau_c_plus_tau_0_equals_v() {
        // Identity behind Eq. (38): W_hat tau_c = v - tau_0.
        let mut law = FarcLaw::new(FarcParams::paper_as_printed(2)).unwrap();
        let reference = sample(2);
        for k in 0..50 {
            let q = [0.01 * k as f64, -0.02 * k as f64];
            law.step(&q, &[0.1, -0.1], &reference, 1e-3).unwrap();
        }
        let v = law.v.clone();
        let t = law.terms();
        let lhs = &t.w_hat * &t.tau_c + &t.tau_0;
        assert!((lhs - v).abs().max() < 1e-8);
    }

    #[test]
    fn rejects_bad_input_and_keeps_state() {
        let mut law = FarcLaw::new(FarcParams::paper(2)).unwrap();
        let reference = sample(2);
        law.step(&[0.0, 0.1], &[0.0, 0.0], &reference, 1e-3)
            .unwrap();
        let before = law.state().clone();
        assert!(matches!(
            law.step(&[f64::NAN, 0.0], &[0.0, 0.0], &reference, 1e-3),
            Err(StepError::NonFiniteInput {
                what: "q",
                index: 0,
                ..
            })
        ));
        assert!(matches!(
            law.step(&[0.0], &[0.0, 0.0], &reference, 1e-3),
            Err(StepError::Length { .. })
        ));
        assert!(matches!(
            law.step(&[0.0, 0.0], &[0.0, 0.0], &reference, 0.0),
            Err(StepError::BadStep(_))
        ));
        assert_eq!(law.state(), &before);
    }

    #[test]
    fn torque_limit_clamps_and_flags() {
        let mut p = FarcParams::paper(2);
        p.torque_limit = vec![1.0, 2.0];
        let mut law = FarcLaw::new(p).unwrap();
        let reference = sample(2);
        let mut saw = false;
        for _ in 0..200 {
            let t = law
                .step(&[-1.0, -1.0], &[0.0, 0.0], &reference, 1e-3)
                .unwrap();
            assert!(t.tau[0].abs() <= 1.0 && t.tau[1].abs() <= 2.0);
            saw |= t.saturated;
        }
        assert!(saw);
    }

    /// A reference and a measured state `off` rad away from it on each joint.
    fn far(off: f64) -> ([f64; 2], [f64; 2], RefSample) {
        let r = sample(2);
        ([r.q[0] - off, r.q[1] + off], [r.qd[0], r.qd[1]], r)
    }

    #[test]
    fn bounded_variant_keeps_every_estimate_in_its_box_under_huge_errors() {
        // Eq. (B9): whatever the error, theta_u, theta_w, eps_hat and delta stay in their
        // sets. Without the projections the same steps leave them (the printed law).
        let (q, qd, r) = far(3.0);
        let mut law = FarcLaw::new(FarcParams::paper(2)).unwrap();
        let mut printed = FarcLaw::new(FarcParams::paper_as_printed(2)).unwrap();
        for _ in 0..2000 {
            law.step(&q, &qd, &r, 1e-3).unwrap();
            let _ = printed.step(&q, &qd, &r, 1e-3);
        }
        let rb = Robustness::bounded();
        let nb = law.state().norms();
        assert!(nb.theta_u_max <= rb.theta_u_box && nb.theta_w_max <= rb.theta_w_box);
        assert!(nb.eps_hat_max <= rb.eps_hat_max, "{nb:?}");
        assert!(nb.delta >= rb.delta_min && nb.delta <= 1.0, "{nb:?}");
        assert!(
            nb.theta_w_max == rb.theta_w_box,
            "the box was active: {nb:?}"
        );
        let np = printed.state().norms();
        assert!(np.theta_w_max > rb.theta_w_box && np.eps_hat_max > rb.eps_hat_max);
    }

    #[test]
    fn delta_and_robust_gains_recover_once_the_error_is_gone() {
        // No ratchet (Eqs. B5, B6): after a large error drives delta to its floor and the
        // robust gains up, tracking the reference exactly brings delta back to delta0 and
        // the gains back to 0; the printed law keeps both where the error left them.
        let (q, qd, r) = far(0.5);
        for (params, recovers) in [
            (FarcParams::paper(2), true),
            (FarcParams::paper_as_printed(2), false),
        ] {
            let mut law = FarcLaw::new(params).unwrap();
            for _ in 0..3000 {
                law.step(&q, &qd, &r, 1e-3).unwrap();
            }
            let hit = law.state().norms();
            assert!(hit.delta < 0.5 || !recovers, "{hit:?}");
            assert!(hit.eps_hat_max > 0.1, "{hit:?}");
            for _ in 0..10_000 {
                law.step(&r.q, &r.qd, &r, 1e-3).unwrap();
            }
            let after = law.state().norms();
            if recovers {
                assert!(after.delta > 0.99, "{after:?}");
                assert!(after.eps_hat_max < 0.01 * hit.eps_hat_max, "{after:?}");
            } else {
                assert_eq!(after.delta, hit.delta);
                assert_eq!(after.eps_hat_max, hit.eps_hat_max);
            }
        }
    }

    #[test]
    fn dead_zone_keeps_noise_sized_errors_from_pumping_the_robust_gains() {
        // Eq. (B7): with ||r|| inside the dead zone the robust gains never grow and delta
        // never falls; just outside it they do.
        let r = sample(2);
        let dz = Robustness::bounded().dead_zone;
        for (scale, grows) in [(0.9, false), (1.5, true)] {
            let mut law = FarcLaw::new(FarcParams::paper(2)).unwrap();
            // e = 0, ed = -qd offset: r = ed, ||r|| = scale * dz.
            let off = scale * dz / 2f64.sqrt();
            let qd = [r.qd[0] + off, r.qd[1] + off];
            for _ in 0..1000 {
                law.step(&r.q, &qd, &r, 1e-3).unwrap();
            }
            let nb = law.state().norms();
            assert_eq!(nb.eps_hat_max > 0.0, grows, "scale {scale}: {nb:?}");
            assert_eq!(nb.delta < 1.0, grows, "scale {scale}: {nb:?}");
        }
    }

    /// The 2 x 2 matrix of rule `k` of `theta_w`.
    fn rule_w(st: &AdaptiveState, k: usize) -> nalgebra::Matrix2<f64> {
        let c = st.theta_w.column(k);
        nalgebra::Matrix2::new(c[0], c[1], c[2], c[3])
    }

    #[test]
    fn learning_variant_starts_every_rule_at_w_init_and_u_hat_at_zero() {
        let law = FarcLaw::new(FarcParams::learning(2)).unwrap();
        let st = law.state();
        assert!(st.theta_u.iter().all(|v| *v == 0.0));
        for k in 0..st.theta_w.ncols() {
            assert_eq!(
                rule_w(st, k),
                nalgebra::Matrix2::identity() * LEARNING_W_INIT
            );
        }
    }

    #[test]
    fn learning_variant_keeps_every_rule_of_w_hat_symmetric_inside_its_eigenvalue_bounds() {
        // Eq. (L6) whatever the error and the torque: 3 rad off the reference, saturated.
        let (q, qd, r) = far(3.0);
        let mut p = FarcParams::learning(2);
        p.torque_limit = vec![50.0; 2];
        let mut law = FarcLaw::new(p).unwrap();
        let mut moved = 0.0f64;
        for k in 0..3000 {
            // Alternate the sign of the error so that both ends of the bounds are pushed.
            let qk = if k % 700 < 350 {
                q
            } else {
                [r.q[0] + 3.0, r.q[1] - 3.0]
            };
            law.step(&qk, &qd, &r, 1e-3).unwrap();
        }
        let st = law.state();
        for k in 0..st.theta_w.ncols() {
            let w = rule_w(st, k);
            assert_eq!(w[(0, 1)], w[(1, 0)], "rule {k}");
            let e = w.symmetric_eigen().eigenvalues;
            assert!(
                e.min() >= LEARNING_W_MIN - 1e-12 && e.max() <= LEARNING_W_MAX + 1e-12,
                "rule {k}: {e}"
            );
            moved = moved.max(
                (w - nalgebra::Matrix2::identity() * LEARNING_W_INIT)
                    .abs()
                    .max(),
            );
        }
        assert!(moved > 0.01, "the adaptation moved W_hat ({moved})");
        // And so W_hat(x) itself, at the last state.
        let e = law.terms().w_hat.clone().symmetric_eigen().eigenvalues;
        assert!(e.min() >= LEARNING_W_MIN - 1e-12, "{e}");
    }

    #[test]
    fn frozen_adaptation_holds_every_estimate_and_running_moves_them_again() {
        let (q, qd, r) = far(0.3);
        let mut law = FarcLaw::new(FarcParams::learning(2)).unwrap();
        for _ in 0..100 {
            law.step(&q, &qd, &r, 1e-3).unwrap();
        }
        law.set_adaptation(Adaptation::Frozen);
        let held = law.state().clone();
        for _ in 0..100 {
            law.step(&q, &qd, &r, 1e-3).unwrap();
        }
        assert_eq!(law.state(), &held);
        assert!(law.composite().unwrap().y.iter().all(|v| v.is_finite()));
        law.set_adaptation(Adaptation::Running);
        law.step(&q, &qd, &r, 1e-3).unwrap();
        assert_ne!(law.state(), &held);
    }

    /// Eq. (L14): `r` carries `Lambda_I z` with `z` the integral of `e` (explicit Euler),
    /// `qdd_r` carries `Lambda_I e`; a law without the integral action differs by exactly
    /// those terms, and `reset` forgets `z`.
    #[test]
    fn integral_action_adds_lambda_i_times_the_integral_of_e_to_r() {
        let mut p = FarcParams::learning(2);
        let ia = p
            .integral
            .expect("the learning variant has the integral action");
        let (q, qd, r) = far(0.001);
        let mut law = FarcLaw::new(p.clone()).unwrap();
        p.integral = None;
        let mut plain = FarcLaw::new(p).unwrap();
        let dt = 1e-3;
        for k in 0..5 {
            let t = law.step(&q, &qd, &r, dt).unwrap().clone();
            let t0 = plain.step(&q, &qd, &r, dt).unwrap().clone();
            for i in 0..2 {
                let z = k as f64 * dt * t.e[i];
                assert!(
                    (t.r[i] - t0.r[i] - ia.rate * z).abs() < 1e-12,
                    "r at step {k}"
                );
                assert!((law.qdd_r[i] - plain.qdd_r[i] - ia.rate * t.e[i]).abs() < 1e-12);
            }
        }
        assert!((law.integral_state()[0] - 5.0 * dt * law.terms().e[0]).abs() < 1e-15);
        law.reset();
        assert_eq!(law.integral_state(), &[0.0, 0.0]);
    }

    /// Eq. (L14) anti-windup: `z` stops at its bound (and `qdd_r` then has no `Lambda_I e`
    /// term), does not move while the torque is limited, and keeps integrating when the
    /// adaptation is frozen (it is feedback, not adaptation).
    #[test]
    fn integral_state_stops_at_its_bound_and_while_saturated_and_runs_when_frozen() {
        let mut p = FarcParams::learning(2);
        p.integral = Some(IntegralAction {
            rate: 100.0,
            limit: 1e-3,
        });
        let (q, qd, r) = far(0.001);
        let mut law = FarcLaw::new(p.clone()).unwrap();
        for _ in 0..10_000 {
            law.step(&q, &qd, &r, 1e-3).unwrap();
        }
        let t = law.terms();
        assert!(!t.saturated);
        for i in 0..2 {
            assert_eq!(law.integral_state()[i], 1e-3_f64.copysign(t.e[i]));
            let plain = r.qdd[i] + p.lambda[i] * t.ed[i];
            assert!(
                (law.qdd_r[i] - plain).abs() < 1e-12,
                "no Lambda_I e at the bound"
            );
        }
        // Saturated: far off with a 1 N m limit.
        p.torque_limit = vec![1.0; 2];
        let mut sat = FarcLaw::new(p.clone()).unwrap();
        let (q, qd, r) = far(0.5);
        for _ in 0..100 {
            assert!(sat.step(&q, &qd, &r, 1e-3).unwrap().saturated);
        }
        assert_eq!(sat.integral_state(), &[0.0, 0.0]);
        // Frozen: the adaptive state is held, z is not.
        let (q, qd, r) = far(0.001);
        let mut frozen = FarcLaw::new(FarcParams::learning(2)).unwrap();
        frozen.set_adaptation(Adaptation::Frozen);
        for _ in 0..10 {
            frozen.step(&q, &qd, &r, 1e-3).unwrap();
        }
        assert!(frozen.integral_state().iter().all(|z| *z != 0.0));
    }

    /// Eq. (L14) at run time: a smaller bound clamps `z` into it at once; switching the
    /// integral action off forgets `z`, so switching it back on starts from 0.
    #[test]
    fn set_params_clamps_z_to_a_new_bound_and_forgets_it_when_the_integral_goes_off() {
        let p = FarcParams::learning(2);
        let (q, qd, r) = far(0.001);
        let mut law = FarcLaw::new(p.clone()).unwrap();
        for _ in 0..100 {
            law.step(&q, &qd, &r, 1e-3).unwrap();
        }
        let z0 = law.integral_state()[0];
        assert!(z0.abs() > 5e-5, "{z0}");
        let mut tighter = p.clone();
        tighter.integral = Some(IntegralAction {
            rate: LEARNING_INTEGRAL_RATE,
            limit: 5e-5,
        });
        law.set_params(tighter).unwrap();
        assert_eq!(law.integral_state()[0], 5e-5_f64.copysign(z0));
        let mut off = p.clone();
        off.integral = None;
        law.set_params(off).unwrap();
        law.set_params(p).unwrap();
        assert_eq!(law.integral_state(), &[0.0, 0.0]);
    }

    #[test]
    fn validation_rejects_a_negative_integral_rate_and_a_zero_integral_limit() {
        for (rate, limit, field) in [(-1.0, 0.01, "integral.rate"), (1.0, 0.0, "integral.limit")] {
            let mut p = FarcParams::learning(2);
            p.integral = Some(IntegralAction { rate, limit });
            let e = FarcLaw::new(p).unwrap_err();
            assert!(e.to_string().contains(field), "{e}");
        }
    }

    /// A trajectory of states that excites the model: the circle's reference with an error
    /// that changes sign, for `k` periods.
    fn exciting_state(k: usize) -> ([f64; 2], [f64; 2], RefSample) {
        let traj = crate::trajectory::TrajectoryConfig::default();
        let t = k as f64 * 1e-3;
        let mut r = RefSample::zeros(2);
        traj.sample(t, &mut r);
        let off = 0.05 * (7.0 * t).sin();
        ([r.q[0] + off, r.q[1] - off], [r.qd[0] + off, r.qd[1]], r)
    }

    /// Eq. (L13): the identifier does not act on the torque while the law runs (every torque
    /// equal to the bit to a law without it), its model stays in the law's sets (each rule
    /// of `W_s` symmetric with eigenvalues in the bounds, `theta_u_s` in the box), and
    /// freezing the law holds that model, which differs from the law's own.
    #[test]
    fn identifier_leaves_the_running_torque_unchanged_and_is_the_model_a_frozen_law_holds() {
        let without = FarcParams::learning(2);
        let mut with = without.clone();
        with.composite.as_mut().unwrap().identifier = Some(learning_identifier());
        let mut a = FarcLaw::new(with).unwrap();
        let mut b = FarcLaw::new(without).unwrap();
        for k in 0..5000 {
            let (q, qd, r) = exciting_state(k);
            let ta = a.step(&q, &qd, &r, 1e-3).unwrap().tau.clone();
            let tb = b.step(&q, &qd, &r, 1e-3).unwrap().tau.clone();
            assert_eq!(ta, tb, "period {k}");
        }
        assert_eq!(a.state(), b.state());
        let c = a.composite().unwrap();
        let (tu_s, tw_s) = (c.theta_u_s.clone(), c.theta_w_s.clone());
        assert!(
            (&tu_s - &a.state().theta_u).abs().max() > 1e-3,
            "the identifier's own model"
        );
        let boxed = a.params().robustness.theta_u_box;
        assert!(
            tu_s.iter().all(|v| v.abs() <= boxed),
            "theta_u_s in the box"
        );
        for k in 0..tw_s.ncols() {
            let w = nalgebra::Matrix2::new(tw_s[(0, k)], tw_s[(1, k)], tw_s[(2, k)], tw_s[(3, k)]);
            assert_eq!(w[(0, 1)], w[(1, 0)], "rule {k}");
            let e = w.symmetric_eigen().eigenvalues;
            assert!(
                e.min() >= LEARNING_W_MIN - 1e-12 && e.max() <= LEARNING_W_MAX + 1e-12,
                "rule {k}: {e}"
            );
        }
        a.set_adaptation(Adaptation::Frozen);
        assert_eq!(a.state().theta_u, tu_s);
        assert_eq!(a.state().theta_w, tw_s);
        b.set_adaptation(Adaptation::Frozen);
        assert_ne!(
            b.state().theta_u,
            tu_s,
            "without it, freezing holds the law's own model"
        );
    }

    #[test]
    fn identifier_validation_names_the_field_and_it_cannot_be_toggled_at_run_time() {
        let with = |f: fn(&mut crate::composite::Identifier)| {
            let mut p = FarcParams::learning(2);
            let mut id = learning_identifier();
            f(&mut id);
            p.composite.as_mut().unwrap().identifier = Some(id);
            p
        };
        let p = with(|id| id.final_gain = 200.0);
        assert_eq!(
            p.validate().unwrap_err().name,
            "composite.identifier.initial_gain"
        );
        let p = with(|id| id.anneal_time = 0.0);
        assert_eq!(
            p.validate().unwrap_err().name,
            "composite.identifier.anneal_time"
        );
        let mut law = FarcLaw::new(with(|_| ())).unwrap();
        assert_eq!(
            law.set_params(FarcParams::learning(2)).unwrap_err().name,
            "composite.identifier"
        );
    }

    #[test]
    fn validation_rejects_a_w_init_outside_the_w_hat_bounds() {
        let mut p = FarcParams::learning(2);
        p.w_init = 100.0;
        assert_eq!(p.validate().unwrap_err().name, "w_init");
        let mut p = FarcParams::learning(2);
        p.composite.as_mut().unwrap().filter_bandwidth = 0.0;
        assert_eq!(p.validate().unwrap_err().name, "composite.filter_bandwidth");
        assert!(
            FarcLaw::new(FarcParams::learning(4)).is_err(),
            "L6 is for <= 3 joints"
        );
        assert!(FarcLaw::new(FarcParams::learning(3)).is_ok());
    }

    #[test]
    fn validation_rejects_bad_gains() {
        let mut p = FarcParams::paper(2);
        p.beta = -1.0;
        assert_eq!(p.validate().unwrap_err().name, "beta");
        let mut p = FarcParams::paper(2);
        p.lambda = vec![50.0];
        assert_eq!(p.validate().unwrap_err().name, "lambda");
        let mut p = FarcParams::paper(2);
        p.robustness.delta_min = 2.0;
        assert_eq!(p.validate().unwrap_err().name, "delta_min");
    }

    /// The unrolled kernels used for n = 2 and 3 (`dot_cols`, `update_cols` with R = n and
    /// R = n^2) give bit for bit what the generic path (`dot_row`, `update_row`) gives, row by
    /// row, with the box and the ball inactive, active, or both, with and without leakage.
    fn kernels_match_the_generic_path<const R: usize>(seed: u64) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let m = 49;
        let th = DMatrix::from_fn(R, m, |_, _| rng.random_range(-3.0..3.0));
        let xi: Vec<f64> = (0..m).map(|_| rng.random_range(0.0..0.2)).collect();
        let fast = dot_cols::<R>(th.as_slice(), &xi);
        for (r, f) in fast.iter().enumerate() {
            assert_eq!(
                f.to_bits(),
                dot_row(&th, r, &xi).to_bits(),
                "dot, R = {R}, row {r}"
            );
        }
        let gain: [f64; R] = std::array::from_fn(|_| rng.random_range(-5.0..5.0));
        let bounds = [
            (f64::INFINITY, f64::INFINITY),
            (f64::INFINITY, 1.0),
            (4.0, f64::INFINITY),
            (4.0, 1.0),
        ];
        let mut box_active = false;
        let mut ball_active = false;
        for (ball, boxed) in bounds {
            for decay in [1.0, 0.99] {
                let b = Bounds { ball, boxed };
                let mut fast = th.clone();
                update_cols::<R>(&mut fast, &xi, gain, decay, b);
                let mut generic = th.clone();
                for (r, g) in gain.iter().enumerate() {
                    update_row(&mut generic, r, &xi, *g, decay, b);
                }
                for (k, (f, g)) in fast.iter().zip(generic.iter()).enumerate() {
                    assert_eq!(f.to_bits(), g.to_bits(), "update, R = {R}, entry {k}");
                }
                box_active |= boxed.is_finite() && fast.iter().any(|v| v.abs() == boxed);
                ball_active |=
                    ball.is_finite() && (0..R).any(|r| (fast.row(r).norm() - ball).abs() < 1e-12);
            }
        }
        assert!(box_active && ball_active, "the cases reach both bounds");
    }

    #[test]
    fn unrolled_kernels_for_two_and_three_joints_equal_the_generic_path_bit_for_bit() {
        for seed in 0..20 {
            kernels_match_the_generic_path::<2>(seed);
            kernels_match_the_generic_path::<4>(seed);
            kernels_match_the_generic_path::<3>(seed);
            kernels_match_the_generic_path::<9>(seed);
        }
    }
}
