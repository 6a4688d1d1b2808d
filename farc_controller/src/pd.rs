//! The PD baseline of the paper's Section 5: `tau = kp e + kd ed + G(q)` with
//! `kp = 250`, `kd = 25` and the ground gravity model (Table 1 arm, Earth gravity), used
//! unchanged in orbit — where the gravity term has nothing to cancel and becomes a
//! constant disturbance. (The paper prints `tau = k_p + k_d + G(q)`; the errors `e`, `ed`
//! are plainly missing: see `docs/paper-notes.md`.)
//!
//! The gravity model is the controller's own (it is a model-based baseline), for a planar
//! chain on a fixed base at attitude 0:
//! `G_i = -sum_{b >= i} m_b g . perp(r_b - p_i)`, where `r_b` is the centre of mass of link
//! `b` and `p_i` joint `i`; for `g = [0, -g]` this is `g sum_{b >= i} m_b (r_b - p_i)_x`.

use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, StepError, check_input};
use crate::trajectory::RefSample;

/// One link of the PD controller's gravity model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GravityLink {
    /// Joint to centre of mass \[m\].
    pub a: f64,
    /// Joint to next joint \[m\].
    pub length: f64,
    /// Mass \[kg\].
    pub mass: f64,
}

/// Gravity model of a fixed-base planar chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GravityModel {
    pub links: Vec<GravityLink>,
    /// Gravity in the base frame [m/s^2]. Default `[0, -9.81]`.
    pub gravity: [f64; 2],
}

impl GravityModel {
    /// Table 1's arm on the ground.
    pub fn paper() -> Self {
        GravityModel {
            links: vec![
                GravityLink {
                    a: 0.5,
                    length: 1.0,
                    mass: 4.0,
                },
                GravityLink {
                    a: 0.5,
                    length: 1.0,
                    mass: 3.0,
                },
            ],
            gravity: [0.0, -9.81],
        }
    }

    /// `G(q)` into `out` [N m]. Allocation-free; O(n^2).
    pub fn torque(&self, q: &[f64], out: &mut [f64]) {
        let n = self.links.len();
        let g = self.gravity;
        // Accumulate from the tip: for joint i, the sum over links b >= i of
        // m_b (r_b - p_i), computed with joint positions relative to the base.
        let mut phi = 0.0;
        let mut p = [0.0, 0.0];
        // Positions of joints and centres of mass.
        let mut joints = [[0.0f64; 2]; 16];
        let mut coms = [[0.0f64; 2]; 16];
        for (i, l) in self.links.iter().enumerate() {
            phi += q[i];
            let (s, c) = phi.sin_cos();
            joints[i] = p;
            coms[i] = [p[0] + l.a * c, p[1] + l.a * s];
            p = [p[0] + l.length * c, p[1] + l.length * s];
        }
        for i in 0..n {
            let mut t = 0.0;
            for b in i..n {
                let d = [coms[b][0] - joints[i][0], coms[b][1] - joints[i][1]];
                // -m g . perp(d), perp(d) = [-d_y, d_x].
                t -= self.links[b].mass * (g[0] * -d[1] + g[1] * d[0]);
            }
            out[i] = t;
        }
    }

    fn validate(&self, n: usize) -> Result<(), ConfigError> {
        if self.links.len() != n || n > 16 {
            return Err(ConfigError::invalid(
                "pd.gravity_model",
                format!(
                    "needs one link per joint ({n}, at most 16), got {}",
                    self.links.len()
                ),
            ));
        }
        let ok = self.gravity.iter().all(|v| v.is_finite())
            && self.links.iter().all(|l| {
                l.a.is_finite() && l.length.is_finite() && l.mass.is_finite() && l.mass >= 0.0
            });
        if ok {
            Ok(())
        } else {
            Err(ConfigError::invalid(
                "pd.gravity_model",
                "values must be finite, masses >= 0",
            ))
        }
    }
}

/// Parameters of the PD baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdParams {
    /// Proportional gain per joint, >= 0 [N m/rad]. Paper: 250.
    pub kp: Vec<f64>,
    /// Derivative gain per joint, >= 0 [N m s/rad]. Paper: 25.
    pub kd: Vec<f64>,
    /// Whether the gravity term `G(q)` is added. Paper: always (ground model, also in orbit).
    pub gravity_compensation: bool,
    pub gravity_model: GravityModel,
    /// Per-joint torque limit [N m]; `inf` = none.
    pub torque_limit: Vec<f64>,
}

impl PdParams {
    /// The paper's PD: kp = 250, kd = 25, ground gravity term.
    pub fn paper() -> Self {
        PdParams {
            kp: vec![250.0; 2],
            kd: vec![25.0; 2],
            gravity_compensation: true,
            gravity_model: GravityModel::paper(),
            torque_limit: vec![f64::INFINITY; 2],
        }
    }

    /// A plain PD with the given gains and no gravity term, for `n` joints.
    pub fn plain(kp: f64, kd: f64, n: usize) -> Self {
        PdParams {
            kp: vec![kp; n],
            kd: vec![kd; n],
            gravity_compensation: false,
            gravity_model: GravityModel {
                links: vec![
                    GravityLink {
                        a: 0.0,
                        length: 0.0,
                        mass: 0.0
                    };
                    n
                ],
                gravity: [0.0, 0.0],
            },
            torque_limit: vec![f64::INFINITY; n],
        }
    }

    pub fn n(&self) -> usize {
        self.kp.len()
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let n = self.n();
        for (name, v) in [("kp", &self.kp), ("kd", &self.kd)] {
            if v.len() != n || v.iter().any(|g| !(g.is_finite() && *g >= 0.0)) {
                return Err(ConfigError::invalid(
                    name,
                    format!("needs {n} finite values >= 0"),
                ));
            }
        }
        if self.torque_limit.len() != n || self.torque_limit.iter().any(|l| l.is_nan() || *l <= 0.0)
        {
            return Err(ConfigError::invalid(
                "torque_limit",
                format!("needs {n} values > 0 (inf = none)"),
            ));
        }
        self.gravity_model.validate(n)
    }
}

/// Terms of one PD step.
#[derive(Debug, Clone)]
pub struct PdTerms {
    pub tau: Vec<f64>,
    pub e: Vec<f64>,
    pub ed: Vec<f64>,
    /// Gravity term added (zero when compensation is off).
    pub gravity: Vec<f64>,
    pub saturated: bool,
}

/// PD controller with optional gravity compensation; `step` allocates nothing.
#[derive(Debug, Clone)]
pub struct PdController {
    params: PdParams,
    terms: PdTerms,
}

impl PdController {
    pub fn new(params: PdParams) -> Result<Self, ConfigError> {
        params.validate()?;
        let n = params.n();
        Ok(PdController {
            params,
            terms: PdTerms {
                tau: vec![0.0; n],
                e: vec![0.0; n],
                ed: vec![0.0; n],
                gravity: vec![0.0; n],
                saturated: false,
            },
        })
    }

    pub fn params(&self) -> &PdParams {
        &self.params
    }

    /// Replace the parameters at run time (validated; same joint count).
    pub fn set_params(&mut self, params: PdParams) -> Result<(), ConfigError> {
        params.validate()?;
        if params.n() != self.n() {
            return Err(ConfigError::invalid(
                "kp",
                "the joint count cannot change at run time",
            ));
        }
        self.params = params;
        Ok(())
    }

    /// Turn the gravity term on or off (the node's `gravity_mode` for the PD baseline).
    pub fn set_gravity_compensation(&mut self, on: bool) {
        self.params.gravity_compensation = on;
    }

    pub fn n(&self) -> usize {
        self.params.n()
    }

    pub fn step(
        &mut self,
        q: &[f64],
        qd: &[f64],
        reference: &RefSample,
    ) -> Result<&PdTerms, StepError> {
        let n = self.n();
        check_input("q", q, n)?;
        check_input("qd", qd, n)?;
        check_input("q_ref", &reference.q, n)?;
        check_input("qd_ref", &reference.qd, n)?;
        let p = &self.params;
        let t = &mut self.terms;
        if p.gravity_compensation {
            p.gravity_model.torque(q, &mut t.gravity);
        } else {
            t.gravity.fill(0.0);
        }
        t.saturated = false;
        for i in 0..n {
            t.e[i] = reference.q[i] - q[i];
            t.ed[i] = reference.qd[i] - qd[i];
            let raw = p.kp[i] * t.e[i] + p.kd[i] * t.ed[i] + t.gravity[i];
            let lim = p.torque_limit[i];
            t.tau[i] = raw.clamp(-lim, lim);
            t.saturated |= raw.abs() > lim;
        }
        Ok(&self.terms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gravity_matches_two_link_closed_form() {
        let g = GravityModel::paper();
        let mut out = [0.0; 2];
        for (q1, q2) in [(0.0, 0.0), (0.3, -1.1), (-2.0, 2.5)] {
            g.torque(&[q1, q2], &mut out);
            let (c1, c12) = (f64::cos(q1), f64::cos(q1 + q2));
            let g1 = 9.81 * (4.0 * 0.5 * c1 + 3.0 * (1.0 * c1 + 0.5 * c12));
            let g2 = 9.81 * 3.0 * 0.5 * c12;
            assert!((out[0] - g1).abs() < 1e-12 && (out[1] - g2).abs() < 1e-12);
        }
    }

    #[test]
    fn pd_is_kp_e_plus_kd_ed_plus_g() {
        let mut pd = PdController::new(PdParams::paper()).unwrap();
        let mut r = RefSample::zeros(2);
        r.q = vec![0.1, 0.2];
        r.qd = vec![0.3, 0.0];
        let t = pd.step(&[0.0, 0.0], &[0.0, 0.1], &r).unwrap();
        let mut g = [0.0; 2];
        GravityModel::paper().torque(&[0.0, 0.0], &mut g);
        assert!((t.tau[0] - (250.0 * 0.1 + 25.0 * 0.3 + g[0])).abs() < 1e-12);
        assert!((t.tau[1] - (250.0 * 0.2 - 25.0 * 0.1 + g[1])).abs() < 1e-12);
    }
}
