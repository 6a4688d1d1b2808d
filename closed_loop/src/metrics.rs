//! Tracking metrics over a time window, accumulated row by row (no storage needed), and
//! the two measurements built on them: a run's metrics over several windows
//! ([`measure`]) and a controller's delay margin ([`delay_margin`]).

use crate::cases::Named;
use crate::runner::{ControllerSpec, Row, RunError, RunSummary, Scenario, Schedule, run_with};

/// RMS and max errors and peak torques over `[from, to)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    pub from: f64,
    pub to: f64,
    pub samples: usize,
    /// RMS of the task-space error norm \[m\].
    pub task_rms: f64,
    /// Max of the task-space error norm \[m\].
    pub task_max: f64,
    /// RMS of each joint error \[rad\].
    pub joint_rms: Vec<f64>,
    /// Max |joint error| \[rad\].
    pub joint_max: Vec<f64>,
    /// Peak |tau| per joint [N m].
    pub tau_peak: Vec<f64>,
    /// RMS torque per joint [N m].
    pub tau_rms: Vec<f64>,
    /// Fraction of periods with some joint at its peak torque's limit (|tau| within 1e-9
    /// of `limit`, if one was given to [`MetricsAcc::with_limit`]).
    pub saturated_fraction: f64,
    /// RMS relative prediction error `sqrt(sum |qdd_hat - qdd|^2 / sum |qdd|^2)` (rows
    /// with `Row::analysis`; NaN without).
    pub qdd_rel: f64,
    /// Largest `RowAnalysis::stiffness` [N m/rad] (NaN without).
    pub stiffness_max: f64,
}

/// Accumulates [`Metrics`] from rows.
#[derive(Debug, Clone)]
pub struct MetricsAcc {
    m: Metrics,
    limit: f64,
    qdd_err2: f64,
    qdd_true2: f64,
}

impl MetricsAcc {
    pub fn new(n: usize, from: f64, to: f64) -> Self {
        MetricsAcc {
            m: Metrics {
                from,
                to,
                samples: 0,
                task_rms: 0.0,
                task_max: 0.0,
                joint_rms: vec![0.0; n],
                joint_max: vec![0.0; n],
                tau_peak: vec![0.0; n],
                tau_rms: vec![0.0; n],
                saturated_fraction: 0.0,
                qdd_rel: f64::NAN,
                stiffness_max: f64::NAN,
            },
            limit: f64::INFINITY,
            qdd_err2: 0.0,
            qdd_true2: 0.0,
        }
    }

    /// Also count the periods at the torque limit `limit` [N m].
    pub fn with_limit(mut self, limit: f64) -> Self {
        self.limit = limit;
        self
    }

    pub fn add(&mut self, row: &Row) {
        let m = &mut self.m;
        // A tiny tolerance keeps t = from on the grid inside the window.
        if row.t < m.from - 1e-9 || row.t >= m.to - 1e-9 {
            return;
        }
        m.samples += 1;
        let et = row.task_error();
        m.task_rms += et * et;
        m.task_max = m.task_max.max(et);
        for i in 0..row.q.len() {
            let e = row.q_ref[i] - row.q[i];
            m.joint_rms[i] += e * e;
            m.joint_max[i] = m.joint_max[i].max(e.abs());
            m.tau_peak[i] = m.tau_peak[i].max(row.tau[i].abs());
            m.tau_rms[i] += row.tau[i] * row.tau[i];
        }
        if row.tau.iter().any(|t| t.abs() >= self.limit - 1e-9) {
            m.saturated_fraction += 1.0;
        }
        if let Some(a) = row.analysis {
            self.qdd_err2 += a.qdd_err2;
            self.qdd_true2 += a.qdd_true2;
            m.stiffness_max = if m.stiffness_max.is_nan() {
                a.stiffness
            } else {
                m.stiffness_max.max(a.stiffness)
            };
        }
    }

    pub fn finish(&self) -> Metrics {
        let mut m = self.m.clone();
        let k = m.samples.max(1) as f64;
        m.task_rms = (m.task_rms / k).sqrt();
        for v in m.joint_rms.iter_mut().chain(m.tau_rms.iter_mut()) {
            *v = (*v / k).sqrt();
        }
        m.saturated_fraction /= k;
        if self.qdd_true2 > 0.0 {
            m.qdd_rel = (self.qdd_err2 / self.qdd_true2).sqrt();
        }
        if m.samples == 0 {
            m.task_rms = f64::NAN;
        }
        m
    }
}

/// Metrics of `rows` over `[from, to)`.
pub fn metrics(rows: &[Row], from: f64, to: f64) -> Metrics {
    let n = rows.first().map_or(0, |r| r.q.len());
    let mut acc = MetricsAcc::new(n, from, to);
    rows.iter().for_each(|r| acc.add(r));
    acc.finish()
}

/// Run and accumulate metrics over several windows.
pub fn measure(
    scenario: &Scenario,
    spec: &ControllerSpec,
    windows: &[(f64, f64)],
) -> Result<(RunSummary, Vec<Metrics>), RunError> {
    let n = scenario.arm.n();
    let mut accs: Vec<MetricsAcc> = windows
        .iter()
        .map(|&(a, b)| MetricsAcc::new(n, a, b))
        .collect();
    let summary = run_with(scenario, spec, |r| accs.iter_mut().for_each(|a| a.add(r)))?;
    Ok((summary, accs.iter().map(MetricsAcc::finish).collect()))
}

/// Largest whole-period delay (0..=max) a controller survives on a model, with the RMS
/// task error over [2, 10] s at that delay. "Survives" = no divergence in 10 s and RMS
/// task error below 10 mm.
pub fn delay_margin(
    named: Named,
    schedule: Schedule,
    max: usize,
) -> Result<(Option<usize>, f64), RunError> {
    let mut best = (None, f64::NAN);
    for d in 0..=max {
        let mut sc = Scenario::paper(schedule);
        sc.delay_periods = d;
        let (s, m) = measure(&sc, &named.spec(None), &[(2.0, 10.0)])?;
        if s.diverged.is_some() || m[0].task_rms.is_nan() || m[0].task_rms >= 0.01 {
            break;
        }
        best = (Some(d), m[0].task_rms);
    }
    Ok(best)
}
