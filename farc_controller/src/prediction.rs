//! Live prediction error of the law's model: how well `U_hat(x) + W_hat(x) tau` predicts the
//! measured acceleration (issue 14), without ever differentiating the noisy `qd`.
//!
//! The model of Eqs. (15)–(16) claims `qdd = U(x) + W(x) tau` with `U_hat`, `W_hat` in place
//! of `U`, `W`. Both sides are filtered by the same first-order low-pass
//! `H(s) = a / (s + a)` (bandwidth `a` [rad/s]):
//!
//! - predicted: `p = U_hat(x) + W_hat(x) tau` (with the `tau` actually applied),
//!   `y_hat = H[p]`, i.e. `y_hat' = a (p - y_hat)`;
//! - measured: `y = H[qdd] = a (qd - qd_f)` with `qd_f = H[qd]`, i.e.
//!   `qd_f' = a (qd - qd_f)`: only `qd` enters, never a derivative of it.
//!
//! Discretization over one period `[t_{k-1}, t_k]`, `h = t_k - t_{k-1}`, `phi = exp(-a h)`,
//! exact for the sampled-data loop: the actuator holds `tau_{k-1}` over the period (and the
//! law evaluates `U_hat`, `W_hat` at `x_{k-1}`), so `p` is piecewise constant and its filter
//! is the exact zero-order-hold (ZOH) discretization
//!
//! `y_hat_k = phi y_hat_{k-1} + (1 - phi) p_{k-1}`                                    (P1)
//!
//! and a piecewise-constant acceleration makes `qd` piecewise linear, whose exact
//! (first-order-hold) response of the same filter is
//!
//! `qd_f,k = phi qd_f,k-1 + (1 - phi) qd_{k-1} + g (qd_k - qd_{k-1})`,
//! `g = 1 - (1 - phi) / (a h)`,  `y_k = a (qd_k - qd_f,k)`.                          (P2)
//!
//! Subtracting, (P2) is the same recursion as (P1) on the period's mean acceleration:
//! `y_k = phi y_{k-1} + (1 - phi) (qd_k - qd_{k-1}) / h`. So if the model is exact
//! (`qdd = p_{k-1}` over each period) then `y_hat_k = y_k` to rounding, for any `a` and `h`;
//! and the noise of `qd` reaches `y` with the gain `(1 - phi) / h ~ a`, not `1 / h` as a
//! difference quotient would (1000 times less for `a = 1` at 1 kHz).
//!
//! The error is reported over a sliding window of the last `window` periods as the RMS
//! relative prediction error `sqrt(sum_k |y_hat_k - y_k|^2 / sum_k |y_k|^2)` (vector norms
//! over the joints). Both filters start from rest at the first sample (`qd_f = qd`,
//! `y = y_hat = 0`) and restart after [`PredictionMonitor::reset`] (a gap in the data: a
//! stale state, a failed step) or a non-finite input, which never reaches the sums.
//!
//! Pure and allocation-free after [`PredictionMonitor::new`]; `O(n^2)` per update (plus an
//! exact re-summation of the window every `window` updates, so that the running sums never
//! drift).

use nalgebra::DMatrix;

/// Below this RMS of the filtered measured acceleration over the window [rad/s^2] the
/// relative error is not defined ([`PredictionMonitor::relative_rms`] is `None`): an arm at
/// rest has nothing to predict, and the ratio would be noise over nothing.
pub const MIN_ACCEL_RMS: f64 = 1e-6;

/// The filtered prediction error of `qdd ~ U_hat + W_hat tau` over a sliding window; see the
/// module documentation for the equations.
#[derive(Debug, Clone)]
pub struct PredictionMonitor {
    n: usize,
    /// Filter bandwidth `a` [rad/s].
    a: f64,
    /// Whether the filters hold a previous sample.
    started: bool,
    /// `qd_{k-1}` [rad/s].
    qd_prev: Vec<f64>,
    /// `qd_f` [rad/s].
    qd_f: Vec<f64>,
    /// `y_hat` [rad/s^2].
    y_hat: Vec<f64>,
    /// `p_{k-1}` [rad/s^2], the prediction for the period now ending.
    p_prev: Vec<f64>,
    /// Per sample of the window: `|y_hat - y|^2` and `|y|^2`.
    err2: Vec<f64>,
    sig2: Vec<f64>,
    /// Next slot of the ring, and how many slots hold samples.
    head: usize,
    len: usize,
    sum_err2: f64,
    sum_sig2: f64,
}

impl PredictionMonitor {
    /// A monitor for `n` joints with filter bandwidth `a` [rad/s] (a few times the
    /// trajectory's bandwidth and well below the sampling rate, e.g. 20 rad/s at 1 kHz)
    /// over the last `window` periods (e.g. 2 s worth).
    ///
    /// Panics if `n == 0`, `window == 0` or `a` is not finite and positive (misuse).
    pub fn new(n: usize, a: f64, window: usize) -> Self {
        assert!(n > 0, "PredictionMonitor needs at least one joint");
        assert!(
            window > 0,
            "PredictionMonitor needs a window of at least 1 period"
        );
        assert!(
            a.is_finite() && a > 0.0,
            "filter bandwidth must be finite and > 0, got {a}"
        );
        PredictionMonitor {
            n,
            a,
            started: false,
            qd_prev: vec![0.0; n],
            qd_f: vec![0.0; n],
            y_hat: vec![0.0; n],
            p_prev: vec![0.0; n],
            err2: vec![0.0; window],
            sig2: vec![0.0; window],
            head: 0,
            len: 0,
            sum_err2: 0.0,
            sum_sig2: 0.0,
        }
    }

    pub fn n(&self) -> usize {
        self.n
    }

    /// The filter bandwidth `a` [rad/s].
    pub fn bandwidth(&self) -> f64 {
        self.a
    }

    /// The window length \[periods\].
    pub fn window(&self) -> usize {
        self.err2.len()
    }

    /// Samples in the window now (up to [`PredictionMonitor::window`]).
    pub fn samples(&self) -> usize {
        self.len
    }

    /// Restart both filters at the next update (a gap in the data: the last prediction was
    /// not what the arm got). The window keeps its samples.
    pub fn reset(&mut self) {
        self.started = false;
    }

    /// Forget everything: filters and window.
    pub fn clear(&mut self) {
        self.started = false;
        self.err2.fill(0.0);
        self.sig2.fill(0.0);
        self.head = 0;
        self.len = 0;
        self.sum_err2 = 0.0;
        self.sum_sig2 = 0.0;
    }

    /// One control period: the measured `qd` [rad/s] at this step, the law's `u_hat`
    /// (`n`) and `w_hat` (`n x n`) at this step's state, the torque `tau` [N m] applied from
    /// now on, and `dt` \[s\], the time since the previous update. Advances both filters over
    /// the period just ended (with the previous step's prediction) and adds one sample to
    /// the window. A non-finite input restarts the filters and adds nothing; a `dt` that is
    /// not finite and positive restarts them from this sample.
    ///
    /// Panics if a length is not `n` (misuse).
    pub fn update(
        &mut self,
        qd: &[f64],
        u_hat: &[f64],
        w_hat: &DMatrix<f64>,
        tau: &[f64],
        dt: f64,
    ) {
        let n = self.n;
        assert!(
            qd.len() == n && u_hat.len() == n && tau.len() == n && w_hat.shape() == (n, n),
            "PredictionMonitor::update: lengths must be n = {n}"
        );
        let finite = |s: &[f64]| s.iter().all(|v| v.is_finite());
        if !(finite(qd) && finite(u_hat) && finite(tau) && finite(w_hat.as_slice())) {
            self.started = false;
            return;
        }
        if self.started && dt.is_finite() && dt > 0.0 {
            let phi = (-self.a * dt).exp();
            // 1 - phi without cancellation for small a dt.
            let one_m_phi = -(-self.a * dt).exp_m1();
            let g = 1.0 - one_m_phi / (self.a * dt);
            let (mut e2, mut s2) = (0.0, 0.0);
            for i in 0..n {
                // (P1)
                self.y_hat[i] = phi * self.y_hat[i] + one_m_phi * self.p_prev[i];
                // (P2)
                self.qd_f[i] = phi * self.qd_f[i]
                    + one_m_phi * self.qd_prev[i]
                    + g * (qd[i] - self.qd_prev[i]);
                let y = self.a * (qd[i] - self.qd_f[i]);
                let d = self.y_hat[i] - y;
                e2 += d * d;
                s2 += y * y;
            }
            if e2.is_finite() && s2.is_finite() {
                self.push(e2, s2);
            } else {
                // Finite but astronomically large inputs: restart rather than poison.
                self.started = false;
                return;
            }
        } else {
            // (Re)start from rest: qd_f = qd, y = y_hat = 0.
            self.qd_f.copy_from_slice(qd);
            self.y_hat.fill(0.0);
            self.started = true;
        }
        self.qd_prev.copy_from_slice(qd);
        for i in 0..n {
            let mut p = u_hat[i];
            for j in 0..n {
                p += w_hat[(i, j)] * tau[j];
            }
            self.p_prev[i] = p;
        }
        if !finite(&self.p_prev) {
            self.started = false;
        }
    }

    fn push(&mut self, e2: f64, s2: f64) {
        let w = self.err2.len();
        if self.len == w {
            self.sum_err2 -= self.err2[self.head];
            self.sum_sig2 -= self.sig2[self.head];
        } else {
            self.len += 1;
        }
        self.err2[self.head] = e2;
        self.sig2[self.head] = s2;
        self.sum_err2 += e2;
        self.sum_sig2 += s2;
        self.head += 1;
        if self.head == w {
            self.head = 0;
            // Exact sums once per window: the running sums never drift (a storm's huge
            // samples leave no residue once they are out of the window).
            self.sum_err2 = self.err2[..self.len].iter().sum();
            self.sum_sig2 = self.sig2[..self.len].iter().sum();
        }
    }

    /// The RMS relative prediction error over the window,
    /// `sqrt(sum |y_hat - y|^2 / sum |y|^2)`: 0 for an exact model, 1 for a model that
    /// predicts nothing. `None` before the first sample, or while the filtered measured
    /// acceleration is below [`MIN_ACCEL_RMS`] RMS (nothing to predict).
    pub fn relative_rms(&self) -> Option<f64> {
        let rms = self.measured_rms()?;
        if rms < MIN_ACCEL_RMS {
            return None;
        }
        Some((self.sum_err2.max(0.0) / self.sum_sig2).sqrt())
    }

    /// RMS over the window of the filtered measured acceleration `|y|` [rad/s^2]; `None`
    /// before the first sample.
    pub fn measured_rms(&self) -> Option<f64> {
        (self.len > 0).then(|| (self.sum_sig2.max(0.0) / self.len as f64).sqrt())
    }

    /// RMS over the window of the filtered prediction error `|y_hat - y|` [rad/s^2]; `None`
    /// before the first sample.
    pub fn error_rms(&self) -> Option<f64> {
        (self.len > 0).then(|| (self.sum_err2.max(0.0) / self.len as f64).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const DT: f64 = 1e-3;
    const A: f64 = 20.0;
    /// 2 s at 1 kHz.
    const WINDOW: usize = 2000;

    /// The synthetic plant `qdd = U(x) + W tau`, sampled as the loop sees it: `tau` held
    /// over each period, `U` evaluated at the start of the period (so `qdd` is constant over
    /// the period and `qd` is integrated exactly).
    struct Synthetic {
        q: [f64; 2],
        qd: [f64; 2],
        w: DMatrix<f64>,
    }

    impl Synthetic {
        fn new() -> Self {
            Synthetic {
                q: [0.3, -0.2],
                qd: [0.0, 0.0],
                w: DMatrix::from_row_slice(2, 2, &[0.8, -0.3, -0.3, 1.6]),
            }
        }
        fn u(&self) -> [f64; 2] {
            [
                -4.0 * self.q[0].sin() - 0.5 * self.qd[0],
                2.0 * (self.q[0] + self.q[1]).cos() - 0.3 * self.qd[1],
            ]
        }
        /// A torque that keeps the arm moving (a PD to a sinusoid).
        fn tau(&self, t: f64) -> [f64; 2] {
            let r = [0.5 * (1.3 * t).sin(), -0.4 * (0.9 * t).cos()];
            [
                30.0 * (r[0] - self.q[0]) - 6.0 * self.qd[0],
                30.0 * (r[1] - self.q[1]) - 6.0 * self.qd[1],
            ]
        }
        fn advance(&mut self, tau: &[f64; 2]) {
            let u = self.u();
            for i in 0..2 {
                let qdd = u[i] + self.w[(i, 0)] * tau[0] + self.w[(i, 1)] * tau[1];
                self.q[i] += self.qd[i] * DT + 0.5 * qdd * DT * DT;
                self.qd[i] += qdd * DT;
            }
        }
    }

    /// Runs the synthetic plant for `seconds` with a model `u_hat = ku U`, `w_hat = kw W`,
    /// `qd` measured with white noise of `noise` [rad/s]; the monitor's reading at the end.
    fn run(mon: &mut PredictionMonitor, seconds: f64, ku: f64, kw: f64, noise: f64) -> Option<f64> {
        let mut plant = Synthetic::new();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let steps = (seconds / DT).round() as usize;
        for k in 0..steps {
            let tau = plant.tau(k as f64 * DT);
            let u = plant.u();
            let u_hat = [ku * u[0], ku * u[1]];
            let w_hat = &plant.w * kw;
            let qd_meas = [
                plant.qd[0] + noise * rng.random_range(-1.0..1.0) * 3f64.sqrt(),
                plant.qd[1] + noise * rng.random_range(-1.0..1.0) * 3f64.sqrt(),
            ];
            mon.update(&qd_meas, &u_hat, &w_hat, &tau, DT);
            plant.advance(&tau);
        }
        mon.relative_rms()
    }

    #[test]
    fn an_exact_model_has_zero_prediction_error() {
        let mut mon = PredictionMonitor::new(2, A, WINDOW);
        let e = run(&mut mon, 5.0, 1.0, 1.0, 0.0).unwrap();
        assert!(e < 1e-9, "relative error of the exact model: {e}");
        assert!(mon.measured_rms().unwrap() > 0.1, "the arm was not moving");
        assert_eq!(mon.samples(), WINDOW);
    }

    #[test]
    fn the_exact_model_is_exact_for_any_bandwidth() {
        for a in [0.5, 5.0, 200.0, 2000.0] {
            let mut mon = PredictionMonitor::new(2, a, 500);
            let e = run(&mut mon, 2.0, 1.0, 1.0, 0.0).unwrap();
            assert!(e < 1e-8, "a = {a}: relative error {e}");
        }
    }

    #[test]
    fn a_model_off_by_half_has_relative_error_one_half() {
        // y_hat = 1.5 (U + W tau) = 1.5 y: the error is 0.5 |y| at every sample.
        for (ku, kw) in [(1.5, 1.5), (0.5, 0.5)] {
            let mut mon = PredictionMonitor::new(2, A, WINDOW);
            let e = run(&mut mon, 5.0, ku, kw, 0.0).unwrap();
            assert!((e - 0.5).abs() < 1e-9, "model x{ku}: relative error {e}");
        }
    }

    #[test]
    fn a_model_that_predicts_nothing_has_relative_error_one() {
        let mut mon = PredictionMonitor::new(2, A, WINDOW);
        let e = run(&mut mon, 5.0, 0.0, 0.0, 0.0).unwrap();
        assert!((e - 1.0).abs() < 1e-9, "zero model: relative error {e}");
    }

    #[test]
    fn measurement_noise_is_filtered_not_differentiated() {
        // 1e-3 rad/s of velocity noise at 1 kHz: a difference quotient would carry
        // ~1.4 rad/s^2 of noise against a signal of ~1 rad/s^2; through H it stays a few %.
        let mut mon = PredictionMonitor::new(2, A, WINDOW);
        let e = run(&mut mon, 5.0, 1.0, 1.0, 1e-3).unwrap();
        let signal = mon.measured_rms().unwrap();
        assert!(signal > 0.5, "signal {signal}");
        assert!(e < 0.05, "exact model under noise: relative error {e}");
    }

    #[test]
    fn the_window_forgets_an_old_model() {
        let mut mon = PredictionMonitor::new(2, A, WINDOW);
        let bad = run(&mut mon, 3.0, 0.5, 0.5, 0.0).unwrap();
        assert!((bad - 0.5).abs() < 1e-6, "{bad}");
        // The same monitor, now fed an exact model for longer than the window.
        let good = run(&mut mon, 3.0, 1.0, 1.0, 0.0).unwrap();
        assert!(good < 1e-6, "after 3 s of an exact model: {good}");
    }

    #[test]
    fn an_arm_at_rest_gives_none_never_nan() {
        let mut mon = PredictionMonitor::new(2, A, 100);
        assert_eq!(mon.relative_rms(), None, "no sample yet");
        let w = DMatrix::identity(2, 2);
        for _ in 0..300 {
            mon.update(&[0.0, 0.0], &[0.0, 0.0], &w, &[0.0, 0.0], DT);
        }
        assert_eq!(mon.relative_rms(), None);
        assert_eq!(mon.measured_rms(), Some(0.0));
        // At rest but with a model that predicts motion: still None (nothing measured),
        // and the absolute error is there to see.
        for _ in 0..300 {
            mon.update(&[0.0, 0.0], &[1.0, 0.0], &w, &[0.0, 0.0], DT);
        }
        assert_eq!(mon.relative_rms(), None);
        assert!(mon.error_rms().unwrap() > 0.5);
    }

    #[test]
    fn non_finite_inputs_restart_the_filters_and_never_reach_the_result() {
        let mut mon = PredictionMonitor::new(2, A, WINDOW);
        run(&mut mon, 1.0, 1.0, 1.0, 0.0);
        let w = DMatrix::identity(2, 2);
        for bad in [f64::NAN, f64::INFINITY, 1e300] {
            mon.update(&[bad, 0.0], &[0.0, 0.0], &w, &[0.0, 0.0], DT);
            mon.update(&[0.0, 0.0], &[bad, 0.0], &w, &[0.0, 0.0], DT);
            mon.update(&[0.0, 0.0], &[0.0, 0.0], &(&w * bad), &[1.0, 0.0], DT);
            mon.update(&[0.0, 0.0], &[0.0, 0.0], &w, &[0.0, 0.0], f64::NAN);
            let e = mon.relative_rms().unwrap();
            assert!(e.is_finite(), "{bad}: {e}");
        }
        let e = run(&mut mon, 3.0, 1.0, 1.0, 0.0).unwrap();
        assert!(e < 1e-6, "after recovery: {e}");
    }

    #[test]
    fn a_reset_restarts_the_filters_without_a_spurious_error() {
        // A gap in the data (the node resets on a stale state): without the restart the
        // jump in qd across the gap would read as a huge acceleration.
        let mut mon = PredictionMonitor::new(2, A, WINDOW);
        run(&mut mon, 2.0, 1.0, 1.0, 0.0);
        mon.reset();
        let w = DMatrix::identity(2, 2);
        mon.update(&[5.0, -5.0], &[0.0, 0.0], &w, &[0.0, 0.0], DT);
        mon.update(&[5.0, -5.0], &[0.0, 0.0], &w, &[0.0, 0.0], DT);
        let e = mon.relative_rms().unwrap();
        assert!(e < 1e-6, "{e}");
    }
}
