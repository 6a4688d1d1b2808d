//! Composite adaptation and the inverse-inertia projection of the learning variant
//! `farc-learning` (issue 14 B; `docs/paper-notes.md`, "The learning variant", Eqs. L1–L14).
//!
//! The plant is `qdd = U(x) + W(x) tau` (paper Eq. 8, `W = M^-1`). The printed adaptation
//! (Eqs. 29–30) is driven by the tracking error `r` only, so nothing asks
//! `U_hat + W_hat tau` to predict `qdd`. Composite adaptation (Slotine & Li 1989) adds the
//! prediction error, formed from filtered signals so that `qd` is never differentiated.
//! With the first-order low-pass `H(s) = a / (s + a)` on both sides:
//!
//! - (L1) measured: `y = H[qdd] = a (qd - qd_f)`, with `qd_f = H[qd]`;
//! - (L2) predicted: `y_hat_i = phi_u^T theta_u_i + sum_j phi_wj^T theta_w_ij`, with
//!   `phi_u = H[xi_u(x)]` and `phi_wj = H[xi_w(x) tau_j]` (the torque as applied, after
//!   the limit: it is what the arm responded to);
//! - (L3) prediction error `eps_i = y_hat_i - y_i`. A sample with some
//!   `|eps_i| > eps_out` is an outlier (a burst of wrong states, a glitch: no rigid arm
//!   under a bounded torque accelerates like that against a model in its bounds): `theta`
//!   is not adapted in that period and the filters restart from the next sample, so the
//!   wrong sample leaves no trace in them;
//! - (L4) normalized gradient, with `N = 1 + |phi_u|^2 + sum_j |phi_wj|^2 / tau_s^2`:
//!   `theta_u_i -= gamma dt phi_u eps_i / N`,
//!   `theta_w_ij -= (gamma / tau_s^2) dt phi_wj eps_i / N`. `tau_s` [N m] scales the
//!   torque regressors to the size of `xi` (a diagonal preconditioner); the step on the
//!   excited directions is at most `gamma dt < 1`.
//!
//! Discretization: the exact zero-order-hold equivalent of `H` over one period,
//! `z <- c z + (1 - c) u`, `c = exp(-a dt)`, for `qd_f` and every regressor alike, with
//! the input held over `[t_k, t_k+1)`: `tau_k` (held by the plant) times `xi(x_k)` for the
//! regressors, the mean of `qd_k` and `qd_k+1` for `qd_f` (a rate is not held; the mean is
//! exact for a ramp to `O((a dt)^2)`).
//!
//! (L6) Projection of `W_hat`: each rule's consequent `W_k` (the `n x n` matrix of column
//! `k` of `theta_w`) is kept symmetric with eigenvalues in `[w_min, w_max]` (projection in
//! the Frobenius norm: symmetrize, clip the eigenvalues). The true `W = M^-1` is symmetric
//! positive definite, so the set contains it and the projection only lowers the Lyapunov
//! function; and because `xi` are convex weights, `W_hat(x) = sum_k xi_k W_k` is in the
//! same set for every `x`: it is always invertible, `||W_hat^-1|| <= 1 / w_min`.
//!
//! (L12, optional, `CompositeParams::schedule`) The gain annealed from `gamma` to a final
//! gain `gamma_f` with a time constant `T_a`, and back to `gamma` while the mean of the
//! normalized squared prediction error over `T_short` is `kappa` times its mean over
//! `T_long`: fast where the model is new or wrong, slow where it holds (paper-notes L12).
//!
//! (L13, optional, `CompositeParams::identifier`) A second model `theta_s` of the same
//! structure, identified from the same filtered signals by the prediction error alone
//! (Eq. L4 on `eps_s = y_hat_s - y`, no tracking-error term, the same projections) with a
//! gain annealed from `gamma_s0` to `gamma_s1` over `T_s`; the law's own `theta` keeps its
//! fast gain. It does not act on the torque; freezing the law (`Adaptation::Frozen`) holds
//! this model (paper-notes L13).
//!
//! Nothing here allocates after construction.

use nalgebra::{DMatrix, Matrix2, Matrix3};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// Parameters of the composite (prediction-error) adaptation, Eqs. (L1)–(L4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompositeParams {
    /// Bandwidth `a` of the filter `H(s) = a / (s + a)` [rad/s], > 0. Above the
    /// trajectory's frequencies, below the sensor noise.
    pub filter_bandwidth: f64,
    /// Normalized adaptation gain `gamma` [1/s], >= 0 (0: the prediction error is computed
    /// but drives nothing). The step per period, `gamma dt`, is capped at 1 (beyond it the
    /// normalized gradient overshoots): a long `dt` cannot make the update unstable.
    pub gain: f64,
    /// Torque scale `tau_s` [N m], > 0: the torque regressors are divided by it.
    pub torque_scale: f64,
    /// Outlier threshold `eps_out` on `|eps_i|` [rad/s^2], > 0 (`inf` = none), Eq. (L3).
    pub outlier_threshold: f64,
    /// The gain annealed from `gain` to a final gain, and back to `gain` while the
    /// prediction error says the arm changed (Eq. L12). `None`: `gain` throughout.
    #[serde(default)]
    pub schedule: Option<GainSchedule>,
    /// A slow identifier beside the law's model, held when the law is frozen (Eq. L13).
    /// `None`: none.
    #[serde(default)]
    pub identifier: Option<Identifier>,
}

/// Eq. (L13): the identifier's gain `gamma_s(t) = g1 + (g0 - g1) exp(-t / T_s)`, `t` the
/// time since the law started (or was reset).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Identifier {
    /// `g0` [1/s], >= `g1`.
    pub initial_gain: f64,
    /// `g1` [1/s], >= 0.
    pub final_gain: f64,
    /// `T_s` \[s\], > 0.
    pub anneal_time: f64,
}

/// Eq. (L12): `gamma(s) = gamma_f + (gamma - gamma_f) exp(-s / T_a)`, with `s` the time
/// since the last reset; `s` is reset to 0 while the normalized prediction error's mean
/// over `T_short` exceeds `kappa` times its mean over `T_long` (both exponential).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainSchedule {
    /// `gamma_f` [1/s], in `[0, gain]`.
    pub final_gain: f64,
    /// `T_a` \[s\], > 0.
    pub anneal_time: f64,
    /// `kappa`, > 1.
    pub reset_ratio: f64,
    /// `T_short` \[s\], > 0.
    pub short_time: f64,
    /// `T_long` \[s\], > `T_short`.
    pub long_time: f64,
}

impl GainSchedule {
    fn validate(&self, gain: f64) -> Result<(), ConfigError> {
        let bad = |name: &str, why: String| {
            Err(ConfigError::invalid(
                format!("composite.schedule.{name}"),
                why,
            ))
        };
        if !(self.final_gain >= 0.0 && self.final_gain <= gain) {
            return bad(
                "final_gain",
                format!("must be in [0, gain = {gain}], got {}", self.final_gain),
            );
        }
        for (name, v) in [
            ("anneal_time", self.anneal_time),
            ("short_time", self.short_time),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, format!("must be finite and > 0, got {v}"));
            }
        }
        if !(self.reset_ratio.is_finite() && self.reset_ratio > 1.0) {
            return bad(
                "reset_ratio",
                format!("must be finite and > 1, got {}", self.reset_ratio),
            );
        }
        if !(self.long_time.is_finite() && self.long_time > self.short_time) {
            return bad(
                "long_time",
                format!(
                    "must be finite and > short_time = {}, got {}",
                    self.short_time, self.long_time
                ),
            );
        }
        Ok(())
    }

    /// `gamma(s)` for a base gain `gain`.
    pub fn gain_at(&self, gain: f64, s: f64) -> f64 {
        self.final_gain + (gain - self.final_gain) * (-s / self.anneal_time).exp()
    }
}

impl Identifier {
    fn validate(&self) -> Result<(), ConfigError> {
        let bad = |name: &str, why: String| {
            Err(ConfigError::invalid(
                format!("composite.identifier.{name}"),
                why,
            ))
        };
        if !(self.final_gain.is_finite() && self.final_gain >= 0.0) {
            return bad(
                "final_gain",
                format!("must be finite and >= 0, got {}", self.final_gain),
            );
        }
        if !(self.initial_gain.is_finite() && self.initial_gain >= self.final_gain) {
            return bad(
                "initial_gain",
                format!(
                    "must be finite and >= final_gain, got {}",
                    self.initial_gain
                ),
            );
        }
        if !(self.anneal_time.is_finite() && self.anneal_time > 0.0) {
            return bad(
                "anneal_time",
                format!("must be finite and > 0, got {}", self.anneal_time),
            );
        }
        Ok(())
    }

    /// `gamma_s(t)`.
    pub fn gain_at(&self, t: f64) -> f64 {
        self.final_gain + (self.initial_gain - self.final_gain) * (-t / self.anneal_time).exp()
    }
}

impl CompositeParams {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = |name: &str, v: f64, inf_ok: bool| {
            if v > 0.0 && (v.is_finite() || inf_ok) {
                Ok(())
            } else {
                Err(ConfigError::invalid(
                    format!("composite.{name}"),
                    format!("must be > 0, got {v}"),
                ))
            }
        };
        pos("filter_bandwidth", self.filter_bandwidth, false)?;
        pos("torque_scale", self.torque_scale, false)?;
        pos("outlier_threshold", self.outlier_threshold, true)?;
        if !(self.gain.is_finite() && self.gain >= 0.0) {
            return Err(ConfigError::invalid(
                "composite.gain",
                format!("must be finite and >= 0, got {}", self.gain),
            ));
        }
        if let Some(g) = &self.schedule {
            g.validate(self.gain)?;
        }
        if let Some(id) = &self.identifier {
            id.validate()?;
        }
        Ok(())
    }
}

/// Bounds of the eigenvalues of every rule's `W_k` (and so of `W_hat(x)`), Eq. (L6)
/// [rad / (N m s^2)].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpdBounds {
    /// Smallest eigenvalue, >= 0: `1 / w_min` bounds the inertia the law may assume. 0
    /// keeps `W_hat` positive semidefinite only (it may be singular; `epsilon` of Eq. 26
    /// keeps the law defined, and `W_hat` still never has the wrong sign).
    pub w_min: f64,
    /// Largest eigenvalue, > `w_min`.
    pub w_max: f64,
}

/// Largest joint count the projection of Eq. (L6) handles (fixed-size eigensolvers).
pub const SPD_MAX_JOINTS: usize = 3;

impl SpdBounds {
    pub fn validate(&self, n: usize) -> Result<(), ConfigError> {
        if !(self.w_min.is_finite() && self.w_min >= 0.0) {
            return Err(ConfigError::invalid(
                "w_spd.w_min",
                format!("must be finite and >= 0, got {}", self.w_min),
            ));
        }
        if self.w_max.is_nan() || self.w_max <= self.w_min {
            return Err(ConfigError::invalid(
                "w_spd.w_max",
                format!("must be > w_min = {}, got {}", self.w_min, self.w_max),
            ));
        }
        if n > SPD_MAX_JOINTS {
            return Err(ConfigError::invalid(
                "w_spd",
                format!(
                    "the projection of W_hat supports up to {SPD_MAX_JOINTS} joints, the arm has {n}"
                ),
            ));
        }
        Ok(())
    }

    /// Project every rule's `W_k` (column `k` of `theta_w`, row `i n + j` = entry `(i, j)`)
    /// onto the symmetric matrices with eigenvalues in `[w_min, w_max]`. Returns how many
    /// rules needed more than the symmetrization. Allocation-free.
    pub fn project(&self, theta_w: &mut DMatrix<f64>, n: usize) -> usize {
        let mut clipped = 0;
        for col in theta_w.as_mut_slice().chunks_exact_mut(n * n) {
            // Symmetrize (projection onto the symmetric subspace).
            for i in 0..n {
                for j in i + 1..n {
                    let s = 0.5 * (col[i * n + j] + col[j * n + i]);
                    col[i * n + j] = s;
                    col[j * n + i] = s;
                }
            }
            // Gershgorin: every eigenvalue lies in a disc; if all discs are inside
            // [w_min, w_max] there is nothing to clip (the common case, no eigensolver).
            let inside = (0..n).all(|i| {
                let radius: f64 = (0..n)
                    .filter(|&j| j != i)
                    .map(|j| col[i * n + j].abs())
                    .sum();
                col[i * n + i] - radius >= self.w_min && col[i * n + i] + radius <= self.w_max
            });
            if inside {
                continue;
            }
            clipped += 1;
            let clip = |l: f64| l.clamp(self.w_min, self.w_max);
            match n {
                1 => col[0] = clip(col[0]),
                2 => {
                    let m = Matrix2::from_row_slice(col);
                    let e = m.symmetric_eigen();
                    let l = e.eigenvalues.map(clip);
                    let v = e.eigenvectors;
                    let p = v * Matrix2::from_diagonal(&l) * v.transpose();
                    for i in 0..2 {
                        for j in 0..2 {
                            col[i * 2 + j] = 0.5 * (p[(i, j)] + p[(j, i)]);
                        }
                    }
                }
                3 => {
                    let m = Matrix3::from_row_slice(col);
                    let e = m.symmetric_eigen();
                    let l = e.eigenvalues.map(clip);
                    let v = e.eigenvectors;
                    let p = v * Matrix3::from_diagonal(&l) * v.transpose();
                    for i in 0..3 {
                        for j in 0..3 {
                            col[i * 3 + j] = 0.5 * (p[(i, j)] + p[(j, i)]);
                        }
                    }
                }
                _ => unreachable!("validated: n <= SPD_MAX_JOINTS"),
            }
        }
        clipped
    }
}

/// Filter state of Eqs. (L1)–(L3).
#[derive(Debug, Clone, PartialEq)]
pub struct CompositeState {
    /// `phi_u = H[xi_u]` (`m_u`).
    phi_u: Vec<f64>,
    /// `phi_wj = H[xi_w tau_j]`, `j`-major: entry `j m_w + k` (`n m_w`).
    phi_w: Vec<f64>,
    /// `qd_f = H[qd]` (`n`).
    qd_f: Vec<f64>,
    /// The measurement of the previous period (held over it), `n`.
    qd_prev: Vec<f64>,
    /// `y = a (qd - qd_f)`, the filtered measured acceleration [rad/s^2] (`n`).
    pub y: Vec<f64>,
    /// `y_hat`, the filtered predicted acceleration [rad/s^2] (`n`).
    pub y_hat: Vec<f64>,
    /// `y_hat - y` before the clip [rad/s^2] (`n`).
    pub eps: Vec<f64>,
    /// Whether the filters hold a past (false before the first step and after a reset).
    started: bool,
    /// Whether the last measured sample was an outlier (Eq. L3).
    pub outlier: bool,
    /// Whether the last measured sample (re)started the filters: no prediction error yet.
    fresh: bool,
    /// Outlier samples since construction.
    pub outliers: u64,
    /// The schedule of Eq. (L12): time since the last reset \[s\].
    pub anneal_clock: f64,
    /// Means of the normalized squared prediction error over `T_short`, `T_long`
    /// (negative: not started).
    pub err_short: f64,
    pub err_long: f64,
    /// The gain of the last update [1/s].
    pub gain: f64,
    /// Periods in which the schedule reset its clock.
    pub gain_resets: u64,
    /// The identifier's model (Eq. L13), of the law's shapes; empty without an identifier.
    pub theta_u_s: DMatrix<f64>,
    pub theta_w_s: DMatrix<f64>,
    /// Its prediction error `eps_s`.
    pub eps_s: Vec<f64>,
    /// Time since the identifier started \[s\].
    pub identifier_time: f64,
}

impl CompositeState {
    /// The state of a law with `n` joints and `m_u`, `m_w` rules; with `identifier`, room
    /// for the identifier's model (Eq. L13), allocated here once.
    pub fn new(n: usize, m_u: usize, m_w: usize, identifier: bool) -> Self {
        let (ru, rw) = if identifier { (n, n * n) } else { (0, 0) };
        let (cu, cw) = if identifier { (m_u, m_w) } else { (0, 0) };
        CompositeState {
            phi_u: vec![0.0; m_u],
            phi_w: vec![0.0; n * m_w],
            qd_f: vec![0.0; n],
            qd_prev: vec![0.0; n],
            y: vec![0.0; n],
            y_hat: vec![0.0; n],
            eps: vec![0.0; n],
            started: false,
            outlier: false,
            fresh: true,
            outliers: 0,
            anneal_clock: 0.0,
            err_short: -1.0,
            err_long: -1.0,
            gain: 0.0,
            gain_resets: 0,
            theta_u_s: DMatrix::zeros(ru, cu),
            theta_w_s: DMatrix::zeros(rw, cw),
            eps_s: vec![0.0; n],
            identifier_time: 0.0,
        }
    }

    /// Start the identifier (Eq. L13) from the law's current model (no-op without one).
    pub fn start_identifier(&mut self, theta_u: &DMatrix<f64>, theta_w: &DMatrix<f64>) {
        if self.has_identifier() {
            self.theta_u_s.copy_from(theta_u);
            self.theta_w_s.copy_from(theta_w);
            self.identifier_time = 0.0;
        }
    }

    /// Whether an identifier runs (its model has the law's shapes).
    pub fn has_identifier(&self) -> bool {
        self.theta_u_s.ncols() > 0
    }

    /// Forget the filters' past: the next step starts them from the measurement, with
    /// `y = y_hat = 0` (zero initial conditions on both sides of Eq. L1–L2).
    pub fn reset(&mut self) {
        self.started = false;
        self.outlier = false;
        self.anneal_clock = 0.0;
        self.err_short = -1.0;
        self.err_long = -1.0;
        for v in [
            &mut self.phi_u,
            &mut self.phi_w,
            &mut self.y,
            &mut self.y_hat,
            &mut self.eps,
        ] {
            v.fill(0.0);
        }
    }

    /// Eqs. (L1)–(L3) at the start of period `k`: advance `qd_f` over the previous period
    /// and form `y`, `y_hat` (with the current `theta`) and `eps`. The regressors were
    /// advanced at the end of the previous period ([`CompositeState::advance_regressors`]).
    pub fn measure(
        &mut self,
        p: &CompositeParams,
        qd: &[f64],
        dt: f64,
        theta_u: &DMatrix<f64>,
        theta_w: &DMatrix<f64>,
    ) {
        let n = qd.len();
        if !self.started {
            self.phi_u.fill(0.0);
            self.phi_w.fill(0.0);
            self.qd_f.copy_from_slice(qd);
            self.qd_prev.copy_from_slice(qd);
            self.y.fill(0.0);
            self.y_hat.fill(0.0);
            self.eps.fill(0.0);
            self.started = true;
            self.outlier = false;
            self.fresh = true;
            return;
        }
        self.fresh = false;
        let c = (-p.filter_bandwidth * dt).exp();
        let m_u = self.phi_u.len();
        let m_w = self.phi_w.len() / n.max(1);
        for i in 0..n {
            // The rate over the period taken as the mean of its ends (exact for a ramp to
            // O((a dt)^2); holding the first sample would lag by dt / 2).
            let held = 0.5 * (self.qd_prev[i] + qd[i]);
            self.qd_f[i] = c * self.qd_f[i] + (1.0 - c) * held;
            self.y[i] = p.filter_bandwidth * (qd[i] - self.qd_f[i]);
            let mut yh = 0.0;
            for k in 0..m_u {
                yh += theta_u[(i, k)] * self.phi_u[k];
            }
            for j in 0..n {
                let phi = &self.phi_w[j * m_w..(j + 1) * m_w];
                for k in 0..m_w {
                    yh += theta_w[(i * n + j, k)] * phi[k];
                }
            }
            self.y_hat[i] = yh;
            self.eps[i] = yh - self.y[i];
            if self.theta_u_s.ncols() > 0 {
                let mut ys = 0.0;
                for k in 0..m_u {
                    ys += self.theta_u_s[(i, k)] * self.phi_u[k];
                }
                for j in 0..n {
                    let phi = &self.phi_w[j * m_w..(j + 1) * m_w];
                    for k in 0..m_w {
                        ys += self.theta_w_s[(i * n + j, k)] * phi[k];
                    }
                }
                self.eps_s[i] = ys - self.y[i];
            }
        }
        self.qd_prev.copy_from_slice(qd);
        self.outlier = self.eps.iter().any(|e| e.abs() > p.outlier_threshold);
        if self.outlier {
            self.outliers += 1;
            // Restart the filters from the next sample (the counter and eps are kept).
            self.started = false;
        }
    }

    /// Whether `theta` may adapt this period: the filters held a past before this sample
    /// and the sample is not an outlier (Eq. L3). The law also holds its tracking-error
    /// adaptation while this is false: a sample right after an outlier is as suspect.
    pub fn sample_usable(&self) -> bool {
        self.started && !self.outlier && !self.fresh
    }

    /// Eq. (L4): the normalized-gradient step on `theta` over `dt`.
    pub fn update(
        &mut self,
        p: &CompositeParams,
        dt: f64,
        theta_u: &mut DMatrix<f64>,
        theta_w: &mut DMatrix<f64>,
    ) {
        if !self.sample_usable() || p.gain == 0.0 {
            return;
        }
        let n = self.eps.len();
        let m_u = self.phi_u.len();
        let m_w = self.phi_w.len() / n.max(1);
        let s2 = p.torque_scale * p.torque_scale;
        let norm = 1.0
            + self.phi_u.iter().map(|v| v * v).sum::<f64>()
            + self.phi_w.iter().map(|v| v * v).sum::<f64>() / s2;
        let gain = match &p.schedule {
            None => p.gain,
            Some(sc) => {
                let e2 = self.eps.iter().map(|v| v * v).sum::<f64>() / norm;
                if self.err_short < 0.0 {
                    self.err_short = e2;
                    self.err_long = e2;
                } else {
                    self.err_short += (dt / sc.short_time).min(1.0) * (e2 - self.err_short);
                    self.err_long += (dt / sc.long_time).min(1.0) * (e2 - self.err_long);
                }
                if self.err_short > sc.reset_ratio * self.err_long {
                    self.anneal_clock = 0.0;
                    self.gain_resets += 1;
                } else {
                    self.anneal_clock += dt;
                }
                sc.gain_at(p.gain, self.anneal_clock)
            }
        };
        self.gain = gain;
        if let (Some(id), true) = (&p.identifier, self.theta_u_s.ncols() > 0) {
            let gs = (id.gain_at(self.identifier_time) * dt).min(1.0) / norm;
            self.identifier_time += dt;
            for i in 0..n {
                let gu = gs * self.eps_s[i];
                for k in 0..m_u {
                    self.theta_u_s[(i, k)] -= gu * self.phi_u[k];
                }
                let gw = gu / s2;
                for j in 0..n {
                    let phi = &self.phi_w[j * m_w..(j + 1) * m_w];
                    for k in 0..m_w {
                        self.theta_w_s[(i * n + j, k)] -= gw * phi[k];
                    }
                }
            }
        }
        let g = (gain * dt).min(1.0) / norm;
        for i in 0..n {
            let gu = g * self.eps[i];
            for k in 0..m_u {
                theta_u[(i, k)] -= gu * self.phi_u[k];
            }
            let gw = gu / s2;
            for j in 0..n {
                let phi = &self.phi_w[j * m_w..(j + 1) * m_w];
                for k in 0..m_w {
                    theta_w[(i * n + j, k)] -= gw * phi[k];
                }
            }
        }
    }

    /// Advance the regressors over the period `[t_k, t_k+1)` with `xi(x_k)` and the torque
    /// `tau_k` held over it (ZOH).
    pub fn advance_regressors(
        &mut self,
        p: &CompositeParams,
        dt: f64,
        xi_u: &[f64],
        xi_w: &[f64],
        tau: &[f64],
    ) {
        if !self.started {
            // Restarting (after an outlier): zero initial conditions, as at the first step.
            return;
        }
        let c = (-p.filter_bandwidth * dt).exp();
        let b = 1.0 - c;
        for (f, x) in self.phi_u.iter_mut().zip(xi_u) {
            *f = c * *f + b * x;
        }
        let m_w = xi_w.len();
        for (j, &tj) in tau.iter().enumerate() {
            for (f, x) in self.phi_w[j * m_w..(j + 1) * m_w].iter_mut().zip(xi_w) {
                *f = c * *f + b * x * tj;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_clips_the_eigenvalues_and_symmetrizes() {
        let b = SpdBounds {
            w_min: 0.1,
            w_max: 2.0,
        };
        // One rule: [[3, 1], [0, -1]] -> symmetric part [[3, .5], [.5, -1]], eigenvalues
        // outside [0.1, 2] on both sides.
        let mut th = DMatrix::from_column_slice(4, 2, &[3.0, 1.0, 0.0, -1.0, 1.0, 0.0, 0.0, 1.0]);
        assert_eq!(b.project(&mut th, 2), 1, "the identity rule is inside");
        let w = Matrix2::new(th[(0, 0)], th[(1, 0)], th[(2, 0)], th[(3, 0)]);
        assert_eq!(w[(0, 1)], w[(1, 0)]);
        let e = w.symmetric_eigen().eigenvalues;
        let (lo, hi) = (e.min(), e.max());
        assert!((lo - 0.1).abs() < 1e-12 && (hi - 2.0).abs() < 1e-12, "{e}");
        assert_eq!(th.column(1).as_slice(), &[1.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn projection_keeps_a_matrix_already_inside() {
        let b = SpdBounds {
            w_min: 0.1,
            w_max: 2.0,
        };
        // Eigenvalues 0.5 and 1.5, but its Gershgorin discs leave [0.1, 2]: the
        // eigensolver runs and must give it back unchanged.
        let mut th = DMatrix::from_column_slice(4, 1, &[1.0, 0.5, 0.5, 1.0]);
        let before = th.clone();
        b.project(&mut th, 2);
        assert!((th - before).abs().max() < 1e-12);
    }

    #[test]
    fn projection_in_three_joints_bounds_the_spectrum() {
        let b = SpdBounds {
            w_min: 0.05,
            w_max: 1.0,
        };
        let mut th =
            DMatrix::from_column_slice(9, 1, &[2.0, 0.3, -0.2, 0.1, 0.0, 0.4, -0.2, 0.4, 0.5]);
        assert_eq!(b.project(&mut th, 3), 1);
        let w = Matrix3::from_row_slice(th.as_slice());
        assert!((w - w.transpose()).abs().max() < 1e-15);
        let e = w.symmetric_eigen().eigenvalues;
        assert!(e.min() >= 0.05 - 1e-12 && e.max() <= 1.0 + 1e-12, "{e}");
    }

    #[test]
    fn bounds_refuse_more_joints_than_the_eigensolvers_handle() {
        let b = SpdBounds {
            w_min: 0.1,
            w_max: 1.0,
        };
        assert!(b.validate(3).is_ok());
        assert_eq!(b.validate(4).unwrap_err().name, "w_spd");
        let bad = SpdBounds {
            w_min: 1.0,
            w_max: 1.0,
        };
        assert_eq!(bad.validate(2).unwrap_err().name, "w_spd.w_max");
    }

    #[test]
    fn semidefinite_bounds_accept_zero_refuse_negative_and_clip_a_wrong_sign_to_zero() {
        let psd = SpdBounds {
            w_min: 0.0,
            w_max: 10.0,
        };
        assert!(psd.validate(2).is_ok());
        let negative = SpdBounds {
            w_min: -0.1,
            w_max: 10.0,
        };
        assert_eq!(negative.validate(2).unwrap_err().name, "w_spd.w_min");
        // W_k = diag(0.1, -0.05): the wrong-signed direction is clipped to 0, the other kept.
        let mut theta_w = DMatrix::from_column_slice(4, 1, &[0.1, 0.0, 0.0, -0.05]);
        assert_eq!(psd.project(&mut theta_w, 2), 1);
        assert!((theta_w[0] - 0.1).abs() < 1e-15, "{theta_w}");
        assert!(
            theta_w[1].abs() < 1e-15 && theta_w[2].abs() < 1e-15,
            "{theta_w}"
        );
        assert!(theta_w[3].abs() < 1e-15, "{theta_w}");
    }

    /// A scalar plant qdd = u + w tau with constant u, w and one rule (xi = 1): the
    /// composite update alone identifies u and w from qd, without differentiating it.
    #[test]
    fn composite_update_identifies_a_constant_scalar_model_from_rates() {
        let p = CompositeParams {
            filter_bandwidth: 20.0,
            gain: 10.0,
            torque_scale: 5.0,
            outlier_threshold: f64::INFINITY,
            schedule: None,
            identifier: None,
        };
        let (u, w, dt) = (-3.0, 0.5, 1e-3);
        let mut th_u = DMatrix::zeros(1, 1);
        let mut th_w = DMatrix::from_element(1, 1, 0.1);
        let mut s = CompositeState::new(1, 1, 1, false);
        let mut qd = 0.0;
        for k in 0..120_000 {
            let t = k as f64 * dt;
            // A torque rich enough to tell u from w tau.
            let tau = 4.0 + 3.0 * (2.0 * t).sin() + (7.3 * t).cos();
            s.measure(&p, &[qd], dt, &th_u, &th_w);
            s.update(&p, dt, &mut th_u, &mut th_w);
            s.advance_regressors(&p, dt, &[1.0], &[1.0], &[tau]);
            qd += (u + w * tau) * dt;
        }
        // From (0, 0.1): 1 % of u and 0.2 % of w after 120 s.
        assert!((th_u[(0, 0)] - u).abs() < 3e-2, "u_hat {}", th_u[(0, 0)]);
        assert!((th_w[(0, 0)] - w).abs() < 1e-3, "w_hat {}", th_w[(0, 0)]);
        assert!(s.eps[0].abs() < 1e-2, "eps {}", s.eps[0]);
    }

    fn schedule() -> GainSchedule {
        GainSchedule {
            final_gain: 2.0,
            anneal_time: 5.0,
            reset_ratio: 4.0,
            short_time: 0.5,
            long_time: 20.0,
        }
    }

    /// Drive the scalar plant `qdd = u + w tau` for `secs` with the schedule on; returns
    /// the gain of the last update.
    fn drive(
        p: &CompositeParams,
        s: &mut CompositeState,
        th: (&mut DMatrix<f64>, &mut DMatrix<f64>),
        u: f64,
        secs: f64,
        qd: &mut f64,
    ) -> f64 {
        let dt = 1e-3;
        for k in 0..(secs / dt) as usize {
            let t = k as f64 * dt;
            let tau = 4.0 + 3.0 * (2.0 * t).sin() + (7.3 * t).cos();
            s.measure(p, &[*qd], dt, th.0, th.1);
            s.update(p, dt, th.0, th.1);
            s.advance_regressors(p, dt, &[1.0], &[1.0], &[tau]);
            *qd += (u + 0.5 * tau) * dt;
        }
        s.gain
    }

    /// Eq. (L12): on a plant that does not change, the gain decays from `gamma` to
    /// `gamma_f` with the time constant `T_a`; a step in the plant (`u` jumps) raises the
    /// short mean of the prediction error above `kappa` times the long one and the gain
    /// goes back to `gamma`, then anneals again as the model re-learns.
    #[test]
    fn gain_anneals_on_a_steady_plant_and_resets_when_the_plant_changes() {
        let p = CompositeParams {
            filter_bandwidth: 20.0,
            gain: 10.0,
            torque_scale: 5.0,
            outlier_threshold: f64::INFINITY,
            schedule: Some(schedule()),
            identifier: None,
        };
        let mut th_u = DMatrix::zeros(1, 1);
        let mut th_w = DMatrix::from_element(1, 1, 0.1);
        let mut s = CompositeState::new(1, 1, 1, false);
        let mut qd = 0.0;
        let g = drive(&p, &mut s, (&mut th_u, &mut th_w), -3.0, 30.0, &mut qd);
        // Not reset since the start-up transient: within 5 % of gain_at(clock).
        let sc = schedule();
        assert!(g < 2.0 + 8.0 * (-3.0f64).exp(), "gain after 30 s: {g}");
        assert!(
            (g - sc.gain_at(10.0, s.anneal_clock)).abs() < 1e-12,
            "gain {g}, clock {}",
            s.anneal_clock
        );
        let resets = s.gain_resets;
        // The plant changes: u -3 -> +3.
        let g_after = drive(&p, &mut s, (&mut th_u, &mut th_w), 3.0, 0.5, &mut qd);
        assert!(s.gain_resets > resets, "no reset after the step in u");
        assert!(g_after > 5.0, "gain 0.5 s after the step: {g_after}");
        // And it re-learns most of the step in u (6), then anneals again.
        let g_late = drive(&p, &mut s, (&mut th_u, &mut th_w), 3.0, 40.0, &mut qd);
        assert!((th_u[(0, 0)] - 3.0).abs() < 0.3, "u_hat {}", th_u[(0, 0)]);
        assert!(g_late < 3.0, "gain 40 s after the step: {g_late}");
    }

    #[test]
    fn gain_schedule_validation_names_the_field() {
        let base = CompositeParams {
            filter_bandwidth: 20.0,
            gain: 10.0,
            torque_scale: 5.0,
            outlier_threshold: f64::INFINITY,
            schedule: None,
            identifier: None,
        };
        let with = |f: fn(&mut GainSchedule)| {
            let mut sc = schedule();
            f(&mut sc);
            let p = CompositeParams {
                schedule: Some(sc),
                ..base.clone()
            };
            p.validate().unwrap_err().name
        };
        assert_eq!(
            with(|s| s.final_gain = 11.0),
            "composite.schedule.final_gain"
        );
        assert_eq!(
            with(|s| s.anneal_time = 0.0),
            "composite.schedule.anneal_time"
        );
        assert_eq!(
            with(|s| s.reset_ratio = 1.0),
            "composite.schedule.reset_ratio"
        );
        assert_eq!(with(|s| s.long_time = 0.4), "composite.schedule.long_time");
        assert!(
            CompositeParams {
                schedule: Some(schedule()),
                identifier: None,
                ..base
            }
            .validate()
            .is_ok()
        );
    }

    #[test]
    fn composite_gain_zero_measures_but_does_not_adapt() {
        let p = CompositeParams {
            filter_bandwidth: 20.0,
            gain: 0.0,
            torque_scale: 1.0,
            outlier_threshold: f64::INFINITY,
            schedule: None,
            identifier: None,
        };
        let mut th_u = DMatrix::zeros(1, 1);
        let mut th_w = DMatrix::from_element(1, 1, 0.1);
        let mut s = CompositeState::new(1, 1, 1, false);
        let mut qd = 0.0;
        for _ in 0..1000 {
            s.measure(&p, &[qd], 1e-3, &th_u, &th_w);
            s.update(&p, 1e-3, &mut th_u, &mut th_w);
            s.advance_regressors(&p, 1e-3, &[1.0], &[1.0], &[1.0]);
            qd += 2.0 * 1e-3;
        }
        assert_eq!((th_u[(0, 0)], th_w[(0, 0)]), (0.0, 0.1));
        // y -> qdd = 2 and y_hat -> 0.1 * 1: eps -> -1.9.
        assert!(
            (s.y[0] - 2.0).abs() < 1e-2 && (s.eps[0] + 1.9).abs() < 1e-2,
            "{s:?}"
        );
    }

    #[test]
    fn a_step_longer_than_one_over_the_gain_moves_theta_at_most_to_the_fit() {
        // gamma dt = 50 * 0.1 = 5 uncapped would overshoot the fit five-fold; capped at 1
        // one step moves theta_u by at most the whole prediction error.
        let p = CompositeParams {
            filter_bandwidth: 20.0,
            gain: 50.0,
            torque_scale: 1.0,
            outlier_threshold: f64::INFINITY,
            schedule: None,
            identifier: None,
        };
        let mut th_u = DMatrix::zeros(1, 1);
        let mut th_w = DMatrix::from_element(1, 1, 0.0);
        let mut s = CompositeState::new(1, 1, 1, false);
        s.measure(&p, &[0.0], 0.1, &th_u, &th_w);
        s.advance_regressors(&p, 0.1, &[1.0], &[1.0], &[0.0]);
        s.measure(&p, &[0.1], 0.1, &th_u, &th_w);
        let eps = s.eps[0];
        s.update(&p, 0.1, &mut th_u, &mut th_w);
        assert!(eps < 0.0);
        assert!(
            th_u[(0, 0)] > 0.0 && th_u[(0, 0)] <= -eps,
            "{} vs {eps}",
            th_u[(0, 0)]
        );
    }

    #[test]
    fn an_outlier_sample_does_not_adapt_and_restarts_the_filters() {
        let p = CompositeParams {
            filter_bandwidth: 20.0,
            gain: 50.0,
            torque_scale: 1.0,
            outlier_threshold: 10.0,
            schedule: None,
            identifier: None,
        };
        let th_u = DMatrix::zeros(1, 1);
        let th_w = DMatrix::from_element(1, 1, 0.1);
        let mut s = CompositeState::new(1, 1, 1, false);
        s.measure(&p, &[0.0], 1e-3, &th_u, &th_w);
        s.advance_regressors(&p, 1e-3, &[1.0], &[1.0], &[1.0]);
        s.measure(&p, &[1e-3], 1e-3, &th_u, &th_w);
        assert!(s.sample_usable(), "a plausible sample: {s:?}");
        s.advance_regressors(&p, 1e-3, &[1.0], &[1.0], &[1.0]);
        // A rate jump of 100 rad/s in one period: y ~ 1e5 rad/s^2.
        s.measure(&p, &[100.0], 1e-3, &th_u, &th_w);
        assert!(s.outlier && !s.sample_usable() && s.outliers == 1);
        let (mut u2, mut w2) = (th_u.clone(), th_w.clone());
        s.update(&p, 1e-3, &mut u2, &mut w2);
        assert_eq!(
            (u2, w2),
            (th_u.clone(), th_w.clone()),
            "no adaptation on an outlier"
        );
        // The next sample restarts the filters from itself: y = 0, nothing of the jump.
        s.advance_regressors(&p, 1e-3, &[1.0], &[1.0], &[1.0]);
        s.measure(&p, &[0.002], 1e-3, &th_u, &th_w);
        assert!(!s.outlier && s.y[0] == 0.0 && s.phi_u[0] == 0.0, "{s:?}");
    }
}
