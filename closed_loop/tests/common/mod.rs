//! Shared by the closed-loop test files: the study's noise, and per-window measurements
//! of a run (task RMS, time at the torque limit, adaptive peaks, prediction error,
//! stiffness).

#![allow(dead_code)] // each test file uses its own part

use closed_loop::runner::{ControllerSpec, Noise, Row, RunSummary, Scenario, run_with};
use farc_controller::AdaptiveNorms;

/// The torque limit of the tests [N m].
pub const LIMIT: f64 = 200.0;

/// The study's measurement noise (σ_q = 1e-4 rad, σ_q̇ = 1e-3 rad/s) times `scale`.
pub fn noise(seed: u64, scale: f64) -> Option<Noise> {
    Some(Noise {
        q_std: 1e-4 * scale,
        qd_std: 1e-3 * scale,
        seed,
    })
}

/// Measurements over one window `[from, to)` of a run.
#[derive(Debug, Clone, Copy)]
pub struct Window {
    pub from: f64,
    pub to: f64,
    /// Peaks of the adaptive norms (`delta`: its minimum).
    pub peak: AdaptiveNorms,
    pub task_sq: f64,
    pub samples: usize,
    /// Periods with some joint at the torque limit.
    pub saturated: usize,
    /// Sums of `|qdd_hat - qdd|^2` and `|qdd|^2` (with `analyze_approximation`).
    pub qdd_err2: f64,
    pub qdd_true2: f64,
    /// Largest effective stiffness [N m/rad] (with `analyze_approximation`).
    pub stiffness_max: f64,
    /// Largest |tau| [N m].
    pub tau_peak: f64,
}

impl Window {
    pub fn new(from: f64, to: f64) -> Self {
        Window {
            from,
            to,
            peak: AdaptiveNorms::empty(),
            task_sq: 0.0,
            samples: 0,
            saturated: 0,
            qdd_err2: 0.0,
            qdd_true2: 0.0,
            stiffness_max: 0.0,
            tau_peak: 0.0,
        }
    }

    pub fn add(&mut self, r: &Row) {
        if r.t < self.from - 1e-9 || r.t >= self.to - 1e-9 {
            return;
        }
        self.peak.peak(&r.adaptive);
        self.task_sq += r.task_error().powi(2);
        self.samples += 1;
        if r.tau.iter().any(|t| t.abs() >= LIMIT - 1e-9) {
            self.saturated += 1;
        }
        if let Some(a) = r.analysis {
            self.qdd_err2 += a.qdd_err2;
            self.qdd_true2 += a.qdd_true2;
            self.stiffness_max = self.stiffness_max.max(a.stiffness);
        }
        self.tau_peak = r.tau.iter().fold(self.tau_peak, |a, t| a.max(t.abs()));
    }

    pub fn task_rms(&self) -> f64 {
        (self.task_sq / self.samples.max(1) as f64).sqrt()
    }

    /// RMS relative prediction error `sqrt(sum |qdd_hat - qdd|^2 / sum |qdd|^2)`.
    pub fn prediction_rel(&self) -> f64 {
        (self.qdd_err2 / self.qdd_true2).sqrt()
    }

    pub fn saturated_fraction(&self) -> f64 {
        self.saturated as f64 / self.samples.max(1) as f64
    }
}

/// Run `spec` on `sc`, measuring each window.
pub fn run_spec_windows(
    sc: &Scenario,
    spec: &ControllerSpec,
    windows: &[(f64, f64)],
) -> (RunSummary, Vec<Window>) {
    let mut ws: Vec<Window> = windows.iter().map(|&(a, b)| Window::new(a, b)).collect();
    let s = run_with(sc, spec, |r| ws.iter_mut().for_each(|w| w.add(r))).unwrap();
    (s, ws)
}

/// Consecutive windows of `len` seconds covering `[from, to)`.
pub fn windows_every(from: f64, to: f64, len: f64) -> Vec<(f64, f64)> {
    let k = ((to - from) / len).round() as usize;
    (0..k)
        .map(|i| (from + i as f64 * len, from + (i + 1) as f64 * len))
        .collect()
}
