//! Rigid-body dynamics of a planar n-link arm on a base body, exact and allocation-free.
//!
//! Generalized coordinates, `N = n + 3`:
//! `q_s = [x0, y0, theta0, q_1, ..., q_n]` — the base centre of mass `C0` (m), the base
//! attitude (rad), and the joint angles (rad, each relative to the previous body).
//! This is the paper's `q_s = [q_b^T, q_m^T]^T` (Eq. 5) reduced to the plane, where the
//! base has three degrees of freedom instead of six.
//!
//! Kinematics (paper Fig. 1): absolute angle of body `i` is `phi_i = theta0 + q_1 + .. + q_i`;
//! `p_1 = r_0 + R(theta0) b0`, `r_i = p_i + a_i u(phi_i)`, `p_{i+1} = r_i + b_i u(phi_i)`,
//! with `u(phi) = [cos phi, sin phi]`. Body `b`'s centre-of-mass Jacobian column for
//! coordinate `c` is `e_x` / `e_y` for the base translations and `perp(r_b - P_c)` for a
//! revolute coordinate with pivot `P_c` (`P_theta0 = r_0`, `P_{q_j} = p_j`) that precedes
//! body `b` in the chain (zero otherwise); `perp([x, y]) = [-y, x]`.
//!
//! Dynamics, by Kane's method (equal to the Lagrange form of Eqs. 1 and 5):
//! - inertia: `M = sum_b m_b J_b^T J_b + I_b j_b j_b^T` (`j_b` the constant 0/1 angular
//!   Jacobian);
//! - Coriolis/centrifugal force `h = C(q, qd) qd = sum_b m_b J_b^T (Jdot_b qd)`, where
//!   `Jdot_b qd` is the centripetal acceleration of `C_b` at zero joint acceleration,
//!   accumulated down the chain as `-omega_i^2 (segment vector)`;
//! - gravity `G = -sum_b m_b J_b^T g` (ground model only);
//! - the Christoffel matrix `C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k`,
//!   with `dJ_bc/dq_k = -(r_b - P_max(c,k))` for revolute `c, k` preceding `b`, which makes
//!   `Mdot - 2C` skew-symmetric. It is only needed for analysis, not to simulate.
//!
//! The ground model (Eq. 1) is the arm block of these quantities with the base clamped
//! (`x0, y0, theta0` fixed, their rates zero); the free-floating model (Eq. 5) is the full
//! `N x N` system with generalized force `[0, 0, 0, tau]` and no gravity.

// Index loops mirror the summation formulas above; iterator chains would hide them.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};

use crate::params::ArmParams;

/// Number of base coordinates in the plane (x0, y0, theta0).
pub const BASE_DOF: usize = 3;

/// Index of the base attitude `theta0` in the generalized coordinates.
const THETA0: usize = 2;

/// Immutable model built from validated [`ArmParams`].
#[derive(Debug, Clone)]
pub struct ArmModel {
    params: ArmParams,
    /// Body masses `[m0, m1, .., mn]` \[kg\].
    mass: Vec<f64>,
    /// Body inertias about their centres of mass `[I0, .., In]` [kg m^2].
    inertia: Vec<f64>,
}

impl ArmModel {
    /// Build from parameters; panics if they are invalid (validate first: misuse).
    pub fn new(params: ArmParams) -> Self {
        params
            .validate()
            .expect("ArmModel::new needs validated parameters");
        let mut mass = vec![params.base.mass];
        let mut inertia = vec![params.base.inertia];
        for l in &params.links {
            mass.push(l.mass);
            inertia.push(l.inertia);
        }
        ArmModel {
            params,
            mass,
            inertia,
        }
    }

    pub fn params(&self) -> &ArmParams {
        &self.params
    }

    /// Number of joints `n`.
    pub fn n(&self) -> usize {
        self.params.links.len()
    }

    /// Number of generalized coordinates of the free-floating system, `n + 3`.
    pub fn dof(&self) -> usize {
        self.n() + BASE_DOF
    }

    /// Total mass of base and links \[kg\].
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// Body masses `[m0, .., mn]`.
    pub fn masses(&self) -> &[f64] {
        &self.mass
    }

    /// Body inertias `[I0, .., In]`.
    pub fn inertias(&self) -> &[f64] {
        &self.inertia
    }

    /// A workspace sized for this model.
    pub fn workspace(&self) -> Workspace {
        Workspace::new(self.n())
    }

    /// End-effector position in the arm's base frame: origin at joint `J1`, axes of the base
    /// body \[m\]. Depends on the joint angles only.
    pub fn end_effector_in_base(&self, q: &[f64]) -> [f64; 2] {
        assert_eq!(q.len(), self.n(), "joint vector length");
        let (mut x, mut y, mut phi) = (0.0, 0.0, 0.0);
        for (l, qi) in self.params.links.iter().zip(q) {
            phi += qi;
            x += l.length() * phi.cos();
            y += l.length() * phi.sin();
        }
        [x, y]
    }

    /// Forward kinematics of every body for generalized coordinates `qs` (length `N`):
    /// fills `ws.phi`, `ws.com`, `ws.pivot`, `ws.ee` and the Jacobians `ws.jac`.
    pub fn kinematics(&self, ws: &mut Workspace, qs: &[f64]) {
        let n = self.n();
        let dof = self.dof();
        assert_eq!(qs.len(), dof, "generalized coordinate length");
        let theta0 = qs[THETA0];
        let (s0, c0) = theta0.sin_cos();
        let b0 = self.params.base.b0;
        ws.phi[0] = theta0;
        ws.com[0] = [qs[0], qs[1]];
        ws.pivot[THETA0] = ws.com[0];
        let mut p = [
            qs[0] + c0 * b0[0] - s0 * b0[1],
            qs[1] + s0 * b0[0] + c0 * b0[1],
        ];
        for i in 1..=n {
            let link = &self.params.links[i - 1];
            ws.pivot[THETA0 + i] = p;
            ws.phi[i] = ws.phi[i - 1] + qs[THETA0 + i];
            let (s, c) = ws.phi[i].sin_cos();
            ws.com[i] = [p[0] + link.a * c, p[1] + link.a * s];
            p = [ws.com[i][0] + link.b * c, ws.com[i][1] + link.b * s];
        }
        ws.ee = p;
        // Jacobians of every centre of mass.
        for b in 0..=n {
            let r = ws.com[b];
            for c in 0..dof {
                let col = match c {
                    0 => [1.0, 0.0],
                    1 => [0.0, 1.0],
                    _ if c <= b + THETA0 => {
                        let pc = ws.pivot[c];
                        [-(r[1] - pc[1]), r[0] - pc[0]]
                    }
                    _ => [0.0, 0.0],
                };
                ws.jac[b * dof + c] = col;
            }
        }
    }

    /// Whether revolute coordinate `c` (>= 2) moves body `b`.
    #[inline]
    fn rotates(c: usize, b: usize) -> bool {
        (THETA0..=b + THETA0).contains(&c)
    }

    /// Full `N x N` inertia matrix `M_s(q_s)` into `ws.m`. Needs [`Self::kinematics`] first.
    fn fill_mass_matrix(&self, ws: &mut Workspace, first: usize) {
        let dof = self.dof();
        let m = ws.m.as_mut_slice();
        m.fill(0.0);
        for b in 0..=self.n() {
            let (mb, ib) = (self.mass[b], self.inertia[b]);
            // Columns past b + THETA0 are zero for body b.
            let last = b + THETA0;
            let jac = &ws.jac[b * dof..b * dof + last + 1];
            for c in first..=last {
                let jc = jac[c];
                for d in c..=last {
                    let jd = jac[d];
                    let mut v = mb * (jc[0] * jd[0] + jc[1] * jd[1]);
                    if c >= THETA0 {
                        v += ib;
                    }
                    m[d * dof + c] += v;
                }
            }
        }
        for c in first..dof {
            for d in first..c {
                m[d * dof + c] = m[c * dof + d];
            }
        }
    }

    /// Coriolis/centrifugal force `h = C(q_s, v_s) v_s` into `ws.h` (length `N`), for the
    /// velocity in `ws.vel`. Needs [`Self::kinematics`] first.
    fn fill_bias(&self, ws: &mut Workspace, first: usize) {
        let n = self.n();
        let dof = self.dof();
        // Centripetal acceleration of each centre of mass at zero accelerations, down the chain.
        let omega0 = ws.vel[THETA0];
        let mut omega = omega0;
        let r0 = ws.com[0];
        let p1 = ws.pivot[THETA0 + 1];
        let mut acc_p = [
            -omega * omega * (p1[0] - r0[0]),
            -omega * omega * (p1[1] - r0[1]),
        ];
        ws.acc_bias[0] = [0.0, 0.0];
        for i in 1..=n {
            omega += ws.vel[THETA0 + i];
            let w2 = omega * omega;
            let p = ws.pivot[THETA0 + i];
            let r = ws.com[i];
            ws.acc_bias[i] = [acc_p[0] - w2 * (r[0] - p[0]), acc_p[1] - w2 * (r[1] - p[1])];
            if i < n {
                let pn = ws.pivot[THETA0 + i + 1];
                acc_p = [
                    acc_p[0] - w2 * (pn[0] - p[0]),
                    acc_p[1] - w2 * (pn[1] - p[1]),
                ];
            }
        }
        let h = ws.h.as_mut_slice();
        h.fill(0.0);
        for b in 0..=n {
            let a = ws.acc_bias[b];
            let mb = self.mass[b];
            let last = b + THETA0;
            for c in first..=last {
                let j = ws.jac[b * dof + c];
                h[c] += mb * (j[0] * a[0] + j[1] * a[1]);
            }
        }
    }

    /// Generalized gravity force `G = -sum_b m_b J_b^T g` into `ws.g` (length `N`).
    fn fill_gravity(&self, ws: &mut Workspace, first: usize) {
        let g = self.params.gravity;
        let dof = self.dof();
        let gv = ws.g.as_mut_slice();
        gv.fill(0.0);
        for b in 0..=self.n() {
            let mb = self.mass[b];
            let last = b + THETA0;
            for c in first..=last {
                let j = ws.jac[b * dof + c];
                gv[c] -= mb * (j[0] * g[0] + j[1] * g[1]);
            }
        }
    }

    /// Evaluate `M`, `h` and `G` at `(qs, vs)`; results in `ws.m`, `ws.h`, `ws.g`. With
    /// `clamp_base` the base rates are taken as zero (the ground model).
    pub fn evaluate(&self, ws: &mut Workspace, qs: &[f64], vs: &[f64], clamp_base: bool) {
        assert_eq!(vs.len(), self.dof(), "generalized velocity length");
        ws.vel.as_mut_slice().copy_from_slice(vs);
        if clamp_base {
            ws.vel.as_mut_slice()[..BASE_DOF].fill(0.0);
        }
        self.kinematics(ws, qs);
        // Clamped: only the arm block is used (forward/inverse ground dynamics).
        let first = if clamp_base { BASE_DOF } else { 0 };
        self.fill_mass_matrix(ws, first);
        self.fill_bias(ws, first);
        if clamp_base {
            self.fill_gravity(ws, first);
        }
    }

    /// Free-floating forward dynamics (Eq. 5/6): `M_s acc = [0,0,0,tau] - h`, no gravity.
    /// Writes `acc` (length `N`). Fails only if `M_s` is not positive definite (never for
    /// validated parameters; a non-finite state can cause it).
    pub fn forward_dynamics_free(
        &self,
        ws: &mut Workspace,
        qs: &[f64],
        vs: &[f64],
        tau: &[f64],
        acc: &mut [f64],
    ) -> Result<(), NotPositiveDefinite> {
        let dof = self.dof();
        assert_eq!(tau.len(), self.n(), "torque length");
        self.evaluate(ws, qs, vs, false);
        for c in 0..dof {
            let applied = if c < BASE_DOF { 0.0 } else { tau[c - BASE_DOF] };
            acc[c] = applied - ws.h[c];
        }
        ws.chol_full.copy_from(&ws.m);
        cholesky_solve(&mut ws.chol_full, acc)
    }

    /// Fixed-base forward dynamics (Eq. 1/2): `M(q) qdd = tau - C qd - G` for the arm block
    /// with the base clamped at `qs[0..3]` and `vs[0..3]` ignored (taken as zero).
    /// Writes `acc` (length `N`, base entries zero).
    pub fn forward_dynamics_ground(
        &self,
        ws: &mut Workspace,
        qs: &[f64],
        vs: &[f64],
        tau: &[f64],
        acc: &mut [f64],
    ) -> Result<(), NotPositiveDefinite> {
        let n = self.n();
        assert_eq!(tau.len(), n, "torque length");
        self.evaluate(ws, qs, vs, true);
        for i in 0..n {
            ws.rhs_arm[i] = tau[i] - ws.h[BASE_DOF + i] - ws.g[BASE_DOF + i];
            for j in 0..n {
                ws.chol_arm[(i, j)] = ws.m[(BASE_DOF + i, BASE_DOF + j)];
            }
        }
        let rhs = ws.rhs_arm.as_mut_slice();
        cholesky_solve(&mut ws.chol_arm, rhs)?;
        acc[..BASE_DOF].fill(0.0);
        acc[BASE_DOF..].copy_from_slice(&ws.rhs_arm.as_slice()[..n]);
        Ok(())
    }

    /// Free-floating inverse dynamics: generalized force `M_s acc + h` (length `N`).
    /// For a physically consistent `acc` its first three entries are zero.
    pub fn inverse_dynamics_free(
        &self,
        ws: &mut Workspace,
        qs: &[f64],
        vs: &[f64],
        acc: &[f64],
        force: &mut [f64],
    ) {
        self.evaluate(ws, qs, vs, false);
        for (c, f) in force.iter_mut().enumerate() {
            *f = ws.h[c] + (0..self.dof()).map(|d| ws.m[(c, d)] * acc[d]).sum::<f64>();
        }
    }

    /// Fixed-base inverse dynamics: joint torques `M(q) qdd + C qd + G` (length `n`), with the
    /// base clamped at `qs[0..3]`; `qdd` and `tau` have length `n`.
    pub fn inverse_dynamics_ground(
        &self,
        ws: &mut Workspace,
        qs: &[f64],
        vs: &[f64],
        qdd: &[f64],
        tau: &mut [f64],
    ) {
        let n = self.n();
        self.evaluate(ws, qs, vs, true);
        for (i, t) in tau.iter_mut().enumerate() {
            *t = ws.h[BASE_DOF + i]
                + ws.g[BASE_DOF + i]
                + (0..n)
                    .map(|j| ws.m[(BASE_DOF + i, BASE_DOF + j)] * qdd[j])
                    .sum::<f64>();
        }
    }

    /// Full inertia matrix `M_s(q_s)` (allocates; for analysis and tests).
    pub fn mass_matrix(&self, qs: &[f64]) -> DMatrix<f64> {
        let mut ws = self.workspace();
        self.kinematics(&mut ws, qs);
        self.fill_mass_matrix(&mut ws, 0);
        ws.m
    }

    /// `h = C v` (allocates; for analysis and tests).
    pub fn bias_force(&self, qs: &[f64], vs: &[f64]) -> DVector<f64> {
        let mut ws = self.workspace();
        self.evaluate(&mut ws, qs, vs, false);
        ws.h
    }

    /// Generalized gravity force `G(q_s)` over all `N` coordinates (allocates).
    pub fn gravity_force(&self, qs: &[f64]) -> DVector<f64> {
        let mut ws = self.workspace();
        self.kinematics(&mut ws, qs);
        self.fill_gravity(&mut ws, 0);
        ws.g
    }

    /// Partial derivatives `dM_s/dq_k` for every `k`, exact (allocates; for analysis).
    pub fn mass_matrix_derivatives(&self, qs: &[f64]) -> Vec<DMatrix<f64>> {
        let dof = self.dof();
        let mut ws = self.workspace();
        self.kinematics(&mut ws, qs);
        let mut out = vec![DMatrix::zeros(dof, dof); dof];
        for (k, dm) in out.iter_mut().enumerate() {
            for b in 0..=self.n() {
                if !Self::rotates(k, b) {
                    continue; // translations and later joints do not change body b's Jacobian
                }
                let mb = self.mass[b];
                let r = ws.com[b];
                // dJ_bc/dq_k = -(r_b - P_max(c,k)) for revolute c rotating b.
                let dj = |c: usize| -> [f64; 2] {
                    if Self::rotates(c, b) {
                        let p = ws.pivot[c.max(k)];
                        [-(r[0] - p[0]), -(r[1] - p[1])]
                    } else {
                        [0.0, 0.0]
                    }
                };
                for c in 0..dof {
                    let jc = ws.jac[b * dof + c];
                    let djc = dj(c);
                    for d in 0..dof {
                        let jd = ws.jac[b * dof + d];
                        let djd = dj(d);
                        dm[(c, d)] += mb
                            * (djc[0] * jd[0] + djc[1] * jd[1] + jc[0] * djd[0] + jc[1] * djd[1]);
                    }
                }
            }
        }
        out
    }

    /// Christoffel-form Coriolis matrix `C_s(q_s, v_s)` (allocates; for analysis).
    pub fn coriolis_matrix(&self, qs: &[f64], vs: &[f64]) -> DMatrix<f64> {
        let dof = self.dof();
        let dm = self.mass_matrix_derivatives(qs);
        DMatrix::from_fn(dof, dof, |i, j| {
            (0..dof)
                .map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * vs[k])
                .sum()
        })
    }

    /// Kinetic energy `1/2 v^T M v` \[J\].
    pub fn kinetic_energy(&self, ws: &mut Workspace, qs: &[f64], vs: &[f64]) -> f64 {
        self.kinematics(ws, qs);
        self.fill_mass_matrix(ws, 0);
        let v = DVector::from_column_slice(vs);
        0.5 * v.dot(&(&ws.m * &v))
    }

    /// Potential energy `-sum_b m_b g . r_b` \[J\] (zero at the inertial origin).
    pub fn potential_energy(&self, ws: &mut Workspace, qs: &[f64]) -> f64 {
        self.kinematics(ws, qs);
        let g = self.params.gravity;
        (0..=self.n())
            .map(|b| -self.mass[b] * (g[0] * ws.com[b][0] + g[1] * ws.com[b][1]))
            .sum()
    }

    /// Linear momentum `[px, py]` [kg m/s] and angular momentum about the system centre of
    /// mass [kg m^2/s], in the inertial frame.
    pub fn momentum(&self, ws: &mut Workspace, qs: &[f64], vs: &[f64]) -> ([f64; 2], f64) {
        let dof = self.dof();
        self.kinematics(ws, qs);
        let mt = self.total_mass();
        let mut rg = [0.0, 0.0];
        for b in 0..=self.n() {
            rg[0] += self.mass[b] * ws.com[b][0] / mt;
            rg[1] += self.mass[b] * ws.com[b][1] / mt;
        }
        let mut p = [0.0, 0.0];
        let mut l = 0.0;
        let mut omega = 0.0;
        for b in 0..=self.n() {
            let mut v = [0.0, 0.0];
            for c in 0..dof {
                let j = ws.jac[b * dof + c];
                v[0] += j[0] * vs[c];
                v[1] += j[1] * vs[c];
            }
            omega += vs[THETA0 + b];
            let mb = self.mass[b];
            p[0] += mb * v[0];
            p[1] += mb * v[1];
            let d = [ws.com[b][0] - rg[0], ws.com[b][1] - rg[1]];
            l += mb * (d[0] * v[1] - d[1] * v[0]) + self.inertia[b] * omega;
        }
        (p, l)
    }
}

/// The inertia matrix was not positive definite (a non-finite state, in practice).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("inertia matrix is not positive definite (pivot {pivot} = {value})")]
pub struct NotPositiveDefinite {
    pub pivot: usize,
    pub value: f64,
}

/// Solve `A x = b` for symmetric positive definite `A` in place: `A` is overwritten by its
/// Cholesky factor, `b` by `x`. No allocation.
pub fn cholesky_solve(a: &mut DMatrix<f64>, b: &mut [f64]) -> Result<(), NotPositiveDefinite> {
    let n = a.nrows();
    debug_assert_eq!(a.ncols(), n);
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= a[(j, k)] * a[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(NotPositiveDefinite { pivot: j, value: d });
        }
        let d = d.sqrt();
        a[(j, j)] = d;
        for i in j + 1..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= a[(i, k)] * a[(j, k)];
            }
            a[(i, j)] = s / d;
        }
    }
    // Forward substitution L y = b, then back substitution L^T x = y.
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[(i, k)] * b[k];
        }
        b[i] = s / a[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[(k, i)] * b[k];
        }
        b[i] = s / a[(i, i)];
    }
    Ok(())
}

/// Preallocated buffers for one [`ArmModel`]; reuse it across steps.
#[derive(Debug, Clone)]
pub struct Workspace {
    /// Absolute angle of each body `[phi_0 = theta0, .., phi_n]` \[rad\].
    pub phi: Vec<f64>,
    /// Centre of mass of each body in the inertial frame \[m\].
    pub com: Vec<[f64; 2]>,
    /// Pivot of each revolute coordinate (index 2 = `C0`, index `2 + j` = joint `J_j`) \[m\].
    pub pivot: Vec<[f64; 2]>,
    /// End-effector position in the inertial frame \[m\].
    pub ee: [f64; 2],
    /// Centre-of-mass Jacobians, body-major: `jac[b * N + c]`.
    pub jac: Vec<[f64; 2]>,
    /// Centripetal acceleration of each centre of mass at zero accelerations [m/s^2].
    pub acc_bias: Vec<[f64; 2]>,
    /// Inertia matrix `M_s` (N x N).
    pub m: DMatrix<f64>,
    /// Coriolis/centrifugal force `C v` (N).
    pub h: DVector<f64>,
    /// Gravity force `G` (N).
    pub g: DVector<f64>,
    chol_full: DMatrix<f64>,
    chol_arm: DMatrix<f64>,
    rhs_arm: DVector<f64>,
    /// Generalized velocity the bias force is evaluated at (base rates zeroed when clamped).
    vel: DVector<f64>,
}

impl Workspace {
    fn new(n: usize) -> Self {
        let dof = n + BASE_DOF;
        Workspace {
            phi: vec![0.0; n + 1],
            com: vec![[0.0; 2]; n + 1],
            pivot: vec![[0.0; 2]; dof + 1],
            ee: [0.0; 2],
            jac: vec![[0.0; 2]; (n + 1) * dof],
            acc_bias: vec![[0.0; 2]; n + 1],
            m: DMatrix::zeros(dof, dof),
            h: DVector::zeros(dof),
            g: DVector::zeros(dof),
            chol_full: DMatrix::zeros(dof, dof),
            chol_arm: DMatrix::zeros(n, n),
            rhs_arm: DVector::zeros(n),
            vel: DVector::zeros(dof),
        }
    }
}
