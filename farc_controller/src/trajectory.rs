//! Reference trajectories `q_ref(t)`, `qd_ref(t)`, `qdd_ref(t)` behind one interface.
//!
//! - [`Circle`]: the paper's task-space circle (Table 2)
//!   `x_d = 0.3 cos(0.5 pi t) + 0.85`, `y_d = 0.3 sin(0.5 pi t)` \[m\] in the arm's base
//!   frame (origin at joint J1, axes of the base), turned into joint space by the analytic
//!   inverse kinematics of a two-link arm with link lengths `l1`, `l2`:
//!   `cos q2 = (x^2 + y^2 - l1^2 - l2^2) / (2 l1 l2)`, `q2 = s acos(.)` with `s = +1` for
//!   [`Elbow::Positive`] (default) or `-1`, and
//!   `q1 = atan2(y, x) - atan2(l2 sin q2, l1 + l2 cos q2)`; rates by `qd = J^-1 xd` and
//!   `qdd = J^-1 (xdd - Jdot qd)`. The paper's q_d is called `q_ref` here.
//! - [`JointHold`]: constant joint target.
//! - [`JointSinusoid`]: `q_i = offset_i + amplitude_i sin(omega_i t + phase_i)`.
//! - [`Sampled`]: a table of `(t, q)` samples through a C1 cubic Hermite (Catmull–Rom)
//!   spline; held constant outside the table.
//!
//! All are pure functions of `t`, allocation-free once the output buffer exists.

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// One reference sample (joint space), lengths `n`.
#[derive(Debug, Clone, PartialEq)]
pub struct RefSample {
    /// `q_ref` \[rad\].
    pub q: Vec<f64>,
    /// `qd_ref` [rad/s].
    pub qd: Vec<f64>,
    /// `qdd_ref` [rad/s^2].
    pub qdd: Vec<f64>,
}

impl RefSample {
    pub fn zeros(n: usize) -> Self {
        RefSample {
            q: vec![0.0; n],
            qd: vec![0.0; n],
            qdd: vec![0.0; n],
        }
    }
}

/// A joint-space reference generator.
pub trait Trajectory {
    /// Number of joints.
    fn n(&self) -> usize;
    /// Write the reference at time `t` \[s\] into `out` (whose vectors have length `n`).
    fn sample(&self, t: f64, out: &mut RefSample);
}

/// Inverse-kinematics branch of the two-link arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Elbow {
    /// `q2 > 0`: the elbow bends counter-clockwise (default).
    #[default]
    Positive,
    /// `q2 < 0`.
    Negative,
}

/// The paper's circle (Table 2) or any other circle in the arm's base frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Circle {
    /// Centre `[x, y]` in the arm's base frame \[m\]. Table 2: `[0.85, 0]`.
    pub centre: [f64; 2],
    /// Radius \[m\]. Table 2: 0.3.
    pub radius: f64,
    /// Angular rate of the point on the circle [rad/s]. Table 2: `0.5 pi`.
    pub omega: f64,
    /// Phase at `t = 0` \[rad\]. Table 2: 0.
    #[serde(default)]
    pub phase: f64,
    /// Link lengths `[l1, l2]` used by the inverse kinematics \[m\]. Table 1: `[1.0, 1.0]`.
    pub link_lengths: [f64; 2],
    #[serde(default)]
    pub elbow: Elbow,
}

impl Default for Circle {
    /// Table 2's circle for Table 1's arm.
    fn default() -> Self {
        Circle {
            centre: [0.85, 0.0],
            radius: 0.3,
            omega: 0.5 * std::f64::consts::PI,
            phase: 0.0,
            link_lengths: [1.0, 1.0],
            elbow: Elbow::Positive,
        }
    }
}

impl Circle {
    /// Task-space point, velocity and acceleration at `t`.
    pub fn task(&self, t: f64) -> ([f64; 2], [f64; 2], [f64; 2]) {
        let a = self.omega * t + self.phase;
        let (s, c) = a.sin_cos();
        let (r, w) = (self.radius, self.omega);
        (
            [self.centre[0] + r * c, self.centre[1] + r * s],
            [-r * w * s, r * w * c],
            [-r * w * w * c, -r * w * w * s],
        )
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let [l1, l2] = self.link_lengths;
        let finite = self.centre.iter().all(|v| v.is_finite())
            && self.radius.is_finite()
            && self.omega.is_finite()
            && self.phase.is_finite();
        if !finite || self.radius < 0.0 {
            return Err(ConfigError::invalid(
                "trajectory.circle",
                "centre, radius >= 0, omega and phase must be finite",
            ));
        }
        if !(l1 > 0.0 && l2 > 0.0 && l1.is_finite() && l2.is_finite()) {
            return Err(ConfigError::invalid(
                "trajectory.circle.link_lengths",
                "must be > 0",
            ));
        }
        // Every point must be strictly inside the annulus the arm reaches, away from the
        // singular full stretch and full fold.
        let d = self.centre[0].hypot(self.centre[1]);
        let (dmin, dmax) = ((d - self.radius).abs(), d + self.radius);
        let (reach_min, reach_max) = ((l1 - l2).abs(), l1 + l2);
        if dmin <= reach_min + 1e-3 || dmax >= reach_max - 1e-3 {
            return Err(ConfigError::invalid(
                "trajectory.circle",
                format!(
                    "distances {dmin:.3}..{dmax:.3} m from J1 leave the reachable annulus ({reach_min:.3}, {reach_max:.3}) m"
                ),
            ));
        }
        Ok(())
    }
}

impl Trajectory for Circle {
    fn n(&self) -> usize {
        2
    }

    fn sample(&self, t: f64, out: &mut RefSample) {
        let ([x, y], xd, xdd) = self.task(t);
        let [l1, l2] = self.link_lengths;
        let c2 = ((x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
        let sign = match self.elbow {
            Elbow::Positive => 1.0,
            Elbow::Negative => -1.0,
        };
        let q2 = sign * c2.acos();
        let s2 = q2.sin();
        let q1 = y.atan2(x) - (l2 * s2).atan2(l1 + l2 * c2);
        let (s1, c1) = q1.sin_cos();
        let (s12, c12) = (q1 + q2).sin_cos();
        // Jacobian of x = l1 u(q1) + l2 u(q1 + q2).
        let j = [
            [-l1 * s1 - l2 * s12, -l2 * s12],
            [l1 * c1 + l2 * c12, l2 * c12],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0]; // = l1 l2 sin q2
        let solve = |b: [f64; 2]| {
            [
                (j[1][1] * b[0] - j[0][1] * b[1]) / det,
                (-j[1][0] * b[0] + j[0][0] * b[1]) / det,
            ]
        };
        let qd = solve(xd);
        // Jdot qd = -l1 qd1^2 u(q1) - l2 (qd1 + qd2)^2 u(q1 + q2).
        let w12 = qd[0] + qd[1];
        let jdot_qd = [
            -l1 * qd[0] * qd[0] * c1 - l2 * w12 * w12 * c12,
            -l1 * qd[0] * qd[0] * s1 - l2 * w12 * w12 * s12,
        ];
        let qdd = solve([xdd[0] - jdot_qd[0], xdd[1] - jdot_qd[1]]);
        out.q[..2].copy_from_slice(&[q1, q2]);
        out.qd[..2].copy_from_slice(&qd);
        out.qdd[..2].copy_from_slice(&qdd);
    }
}

/// Hold a constant joint target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointHold {
    /// Target joint angles \[rad\].
    pub q: Vec<f64>,
}

impl Trajectory for JointHold {
    fn n(&self) -> usize {
        self.q.len()
    }
    fn sample(&self, _t: f64, out: &mut RefSample) {
        out.q.copy_from_slice(&self.q);
        out.qd.fill(0.0);
        out.qdd.fill(0.0);
    }
}

/// Independent sinusoid per joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSinusoid {
    /// Mean angle per joint \[rad\].
    pub offset: Vec<f64>,
    /// Amplitude per joint \[rad\].
    pub amplitude: Vec<f64>,
    /// Angular frequency per joint [rad/s].
    pub omega: Vec<f64>,
    /// Phase per joint \[rad\].
    pub phase: Vec<f64>,
}

impl Trajectory for JointSinusoid {
    fn n(&self) -> usize {
        self.offset.len()
    }
    fn sample(&self, t: f64, out: &mut RefSample) {
        for i in 0..self.n() {
            let (a, w) = (self.amplitude[i], self.omega[i]);
            let (s, c) = (w * t + self.phase[i]).sin_cos();
            out.q[i] = self.offset[i] + a * s;
            out.qd[i] = a * w * c;
            out.qdd[i] = -a * w * w * s;
        }
    }
}

/// A sampled joint trajectory: strictly increasing times and one joint vector per time,
/// interpolated by a Catmull–Rom cubic Hermite spline (C1: continuous position and
/// velocity; piecewise-linear acceleration). Before the first and after the last sample it
/// holds the end value at rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sampled {
    /// Sample times \[s\], strictly increasing, at least two.
    pub t: Vec<f64>,
    /// Joint angles per sample \[rad\], each of length `n`.
    pub q: Vec<Vec<f64>>,
}

impl Sampled {
    fn tangent(&self, k: usize, i: usize) -> f64 {
        let last = self.t.len() - 1;
        let (a, b) = (k.saturating_sub(1), (k + 1).min(last));
        (self.q[b][i] - self.q[a][i]) / (self.t[b] - self.t[a])
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let bad = |r: &str| Err(ConfigError::invalid("trajectory.sampled", r.to_string()));
        if self.t.len() < 2 || self.t.len() != self.q.len() {
            return bad("needs at least two samples and one q per time");
        }
        if self.t.windows(2).any(|w| w[1].is_nan() || w[1] <= w[0])
            || self.t.iter().any(|v| !v.is_finite())
        {
            return bad("times must be finite and strictly increasing");
        }
        let n = self.q[0].len();
        if n == 0
            || self
                .q
                .iter()
                .any(|q| q.len() != n || q.iter().any(|v| !v.is_finite()))
        {
            return bad("every sample needs the same number of finite joint values");
        }
        Ok(())
    }
}

impl Trajectory for Sampled {
    fn n(&self) -> usize {
        self.q[0].len()
    }
    fn sample(&self, t: f64, out: &mut RefSample) {
        let last = self.t.len() - 1;
        if t <= self.t[0] || t >= self.t[last] {
            let k = if t <= self.t[0] { 0 } else { last };
            out.q.copy_from_slice(&self.q[k]);
            out.qd.fill(0.0);
            out.qdd.fill(0.0);
            return;
        }
        let k = self.t.partition_point(|&tk| tk <= t) - 1;
        let h = self.t[k + 1] - self.t[k];
        let s = (t - self.t[k]) / h;
        let (s2, s3) = (s * s, s * s * s);
        for i in 0..self.n() {
            let (p0, p1) = (self.q[k][i], self.q[k + 1][i]);
            let (m0, m1) = (self.tangent(k, i) * h, self.tangent(k + 1, i) * h);
            // Hermite basis and its derivatives in s.
            let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
            let h10 = s3 - 2.0 * s2 + s;
            let h01 = -2.0 * s3 + 3.0 * s2;
            let h11 = s3 - s2;
            let d00 = 6.0 * s2 - 6.0 * s;
            let d10 = 3.0 * s2 - 4.0 * s + 1.0;
            let d01 = -6.0 * s2 + 6.0 * s;
            let d11 = 3.0 * s2 - 2.0 * s;
            let dd00 = 12.0 * s - 6.0;
            let dd10 = 6.0 * s - 4.0;
            let dd01 = -12.0 * s + 6.0;
            let dd11 = 6.0 * s - 2.0;
            out.q[i] = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1;
            out.qd[i] = (d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1) / h;
            out.qdd[i] = (dd00 * p0 + dd10 * m0 + dd01 * p1 + dd11 * m1) / (h * h);
        }
    }
}

/// Any of the generators, chosen by configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TrajectoryConfig {
    Circle(Circle),
    Hold(JointHold),
    Sinusoid(JointSinusoid),
    Sampled(Sampled),
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        TrajectoryConfig::Circle(Circle::default())
    }
}

impl TrajectoryConfig {
    /// Check the configuration for an arm with `n` joints.
    pub fn validate(&self, n: usize) -> Result<(), ConfigError> {
        match self {
            TrajectoryConfig::Circle(c) => c.validate()?,
            TrajectoryConfig::Hold(h) => {
                if h.q.iter().any(|v| !v.is_finite()) {
                    return Err(ConfigError::invalid("trajectory.hold.q", "must be finite"));
                }
            }
            TrajectoryConfig::Sinusoid(s) => {
                let k = s.offset.len();
                if [s.amplitude.len(), s.omega.len(), s.phase.len()]
                    .iter()
                    .any(|&l| l != k)
                {
                    return Err(ConfigError::invalid(
                        "trajectory.sinusoid",
                        "offset, amplitude, omega and phase need one value per joint",
                    ));
                }
                let all = s
                    .offset
                    .iter()
                    .chain(&s.amplitude)
                    .chain(&s.omega)
                    .chain(&s.phase);
                if all.into_iter().any(|v| !v.is_finite()) {
                    return Err(ConfigError::invalid(
                        "trajectory.sinusoid",
                        "values must be finite",
                    ));
                }
            }
            TrajectoryConfig::Sampled(s) => s.validate()?,
        }
        if self.n() != n {
            return Err(ConfigError::invalid(
                "trajectory",
                format!("has {} joints, the arm has {n}", self.n()),
            ));
        }
        Ok(())
    }
}

impl Trajectory for TrajectoryConfig {
    fn n(&self) -> usize {
        match self {
            TrajectoryConfig::Circle(c) => c.n(),
            TrajectoryConfig::Hold(h) => h.n(),
            TrajectoryConfig::Sinusoid(s) => s.n(),
            TrajectoryConfig::Sampled(s) => s.n(),
        }
    }
    fn sample(&self, t: f64, out: &mut RefSample) {
        match self {
            TrajectoryConfig::Circle(c) => c.sample(t, out),
            TrajectoryConfig::Hold(h) => h.sample(t, out),
            TrajectoryConfig::Sinusoid(s) => s.sample(t, out),
            TrajectoryConfig::Sampled(s) => s.sample(t, out),
        }
    }
}

/// Where a reference goes: per joint, the range of `q` \[rad\] and of `qd` [rad/s].
#[derive(Debug, Clone, PartialEq)]
pub struct JointRange {
    /// `(min, max)` of `q_ref` per joint.
    pub q: Vec<(f64, f64)>,
    /// `(min, max)` of `qd_ref` per joint.
    pub qd: Vec<(f64, f64)>,
}

impl JointRange {
    /// The range of `traj` over `[0, horizon]` \[s\], sampled every `step` \[s\].
    pub fn of(traj: &impl Trajectory, horizon: f64, step: f64) -> Self {
        let n = traj.n();
        let mut r = JointRange {
            q: vec![(f64::INFINITY, f64::NEG_INFINITY); n],
            qd: vec![(f64::INFINITY, f64::NEG_INFINITY); n],
        };
        let mut s = RefSample::zeros(n);
        let k = (horizon / step).ceil() as usize;
        for i in 0..=k {
            traj.sample(i as f64 * step, &mut s);
            for j in 0..n {
                let (q, qd) = (&mut r.q[j], &mut r.qd[j]);
                *q = (q.0.min(s.q[j]), q.1.max(s.q[j]));
                *qd = (qd.0.min(s.qd[j]), qd.1.max(s.qd[j]));
            }
        }
        r
    }
}

/// Planar forward kinematics of a serial chain from its first joint \[m\].
pub fn planar_fk(link_lengths: &[f64], q: &[f64]) -> [f64; 2] {
    let (mut x, mut y, mut phi) = (0.0, 0.0, 0.0);
    for (l, qi) in link_lengths.iter().zip(q) {
        phi += qi;
        x += l * phi.cos();
        y += l * phi.sin();
    }
    [x, y]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn derivative_check(traj: &dyn Trajectory, times: &[f64]) {
        let n = traj.n();
        let (mut a, mut b, mut c) = (
            RefSample::zeros(n),
            RefSample::zeros(n),
            RefSample::zeros(n),
        );
        let h = 1e-5;
        for &t in times {
            traj.sample(t - h, &mut a);
            traj.sample(t, &mut b);
            traj.sample(t + h, &mut c);
            for i in 0..n {
                let qd_fd = (c.q[i] - a.q[i]) / (2.0 * h);
                let qdd_fd = (c.qd[i] - a.qd[i]) / (2.0 * h);
                assert!(
                    (qd_fd - b.qd[i]).abs() < 1e-6,
                    "qd at {t}: {qd_fd} vs {}",
                    b.qd[i]
                );
                assert!(
                    (qdd_fd - b.qdd[i]).abs() < 1e-5,
                    "qdd at {t}: {qdd_fd} vs {}",
                    b.qdd[i]
                );
            }
        }
    }

    #[test]
    fn circle_ik_reproduces_the_task_space_circle() {
        let circle = Circle::default();
        let mut s = RefSample::zeros(2);
        for k in 0..200 {
            let t = k as f64 * 0.05;
            circle.sample(t, &mut s);
            let (p, _, _) = circle.task(t);
            let x = planar_fk(&circle.link_lengths, &s.q);
            assert!((x[0] - p[0]).abs() < 1e-12 && (x[1] - p[1]).abs() < 1e-12);
            assert!(s.q[1] > 0.0, "positive elbow branch");
        }
        let neg = Circle {
            elbow: Elbow::Negative,
            ..Circle::default()
        };
        neg.sample(0.3, &mut s);
        assert!(s.q[1] < 0.0);
        let x = planar_fk(&neg.link_lengths, &s.q);
        let (p, _, _) = neg.task(0.3);
        assert!((x[0] - p[0]).abs() < 1e-12 && (x[1] - p[1]).abs() < 1e-12);
    }

    #[test]
    fn rates_are_derivatives_of_positions() {
        let times: Vec<f64> = (1..40).map(|k| k as f64 * 0.237).collect();
        derivative_check(&Circle::default(), &times);
        derivative_check(
            &JointSinusoid {
                offset: vec![0.1, -0.2, 0.3],
                amplitude: vec![0.5, 0.2, 0.1],
                omega: vec![1.0, 2.0, 3.0],
                phase: vec![0.0, 1.0, 2.0],
            },
            &times,
        );
        let sampled = Sampled {
            t: vec![0.0, 1.0, 2.5, 4.0, 10.0],
            q: vec![
                vec![0.0, 1.0],
                vec![0.5, 0.8],
                vec![0.2, 1.4],
                vec![-0.3, 1.0],
                vec![0.0, 0.0],
            ],
        };
        // Away from the knots, where acceleration jumps.
        derivative_check(&sampled, &[0.3, 0.77, 1.9, 3.3, 5.0, 9.1]);
    }

    #[test]
    fn sampled_passes_through_samples_and_holds_outside() {
        let s = Sampled {
            t: vec![0.0, 1.0, 3.0],
            q: vec![vec![0.0], vec![1.0], vec![-1.0]],
        };
        let mut out = RefSample::zeros(1);
        for (t, q) in [
            (0.0, 0.0),
            (1.0, 1.0),
            (3.0, -1.0),
            (-5.0, 0.0),
            (9.0, -1.0),
        ] {
            s.sample(t, &mut out);
            assert!((out.q[0] - q).abs() < 1e-12, "{t}: {}", out.q[0]);
        }
        s.sample(9.0, &mut out);
        assert_eq!((out.qd[0], out.qdd[0]), (0.0, 0.0));
    }

    #[test]
    fn validation_rejects_unreachable_and_mismatched() {
        let far = Circle {
            centre: [1.9, 0.0],
            ..Circle::default()
        };
        assert!(TrajectoryConfig::Circle(far).validate(2).is_err());
        assert!(TrajectoryConfig::default().validate(2).is_ok());
        assert!(TrajectoryConfig::default().validate(3).is_err());
        let bad = Sampled {
            t: vec![0.0, 0.0],
            q: vec![vec![0.0], vec![1.0]],
        };
        assert!(TrajectoryConfig::Sampled(bad).validate(1).is_err());
    }
}
