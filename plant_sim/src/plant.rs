//! The simulated plant: an [`ArmModel`] in one of two modes, its state, and a fixed-step
//! RK4 integrator (`dt` and the number of sub-steps passed in, torque held constant over
//! the step: a zero-order hold).
//!
//! - [`Mode::Ground`]: fixed base, gravity (Eq. 1). The base stays clamped at its pose.
//! - [`Mode::Space`]: free-floating base, no gravity, no external force (Eq. 5); the
//!   generalized force is `[0, 0, 0, tau]`.
//!
//! [`Plant::set_mode`] switches at run time. Ground -> space (launch to orbit) keeps `q`
//! and `qd` and releases the base at rest at its clamped pose. Space -> ground clamps the
//! base where it is (its twist drops to zero) and keeps `q` and `qd`.

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::model::{ArmModel, BASE_DOF, NotPositiveDefinite, Workspace};
use crate::params::{ArmParams, ParamsError};

/// Which dynamic model the plant integrates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Fixed base with gravity: the ground alignment model, Eq. (1).
    Ground,
    /// Free-floating base without gravity: the on-orbit model, Eq. (5).
    Space,
}

impl Mode {
    /// The name used in parameters and files: `ground` or `space`.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Ground => "ground",
            Mode::Space => "space",
        }
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Mode {
    type Err = PlantError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "ground" => Ok(Mode::Ground),
            "space" => Ok(Mode::Space),
            other => Err(PlantError::UnknownMode(other.to_string())),
        }
    }
}

/// Errors from the plant.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlantError {
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error("expected {expected} values for {what}, got {got}")]
    Length {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{what}[{index}] is not finite ({value})")]
    NonFinite {
        what: &'static str,
        index: usize,
        value: f64,
    },
    #[error("time step must be finite and > 0, got {0}")]
    BadStep(f64),
    #[error("unknown gravity mode '{0}' (expected 'ground' or 'space')")]
    UnknownMode(String),
    #[error("simulation diverged: {0}")]
    Diverged(#[from] NotPositiveDefinite),
    #[error("simulation diverged: state is not finite at t = {t} s")]
    NonFiniteState { t: f64 },
}

fn check(what: &'static str, v: &[f64], expected: usize) -> Result<(), PlantError> {
    if v.len() != expected {
        return Err(PlantError::Length {
            what,
            expected,
            got: v.len(),
        });
    }
    if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(PlantError::NonFinite { what, index, value });
    }
    Ok(())
}

/// Plant state in generalized coordinates `[x0, y0, theta0, q_1..q_n]` and their rates.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantState {
    /// Simulation time \[s\].
    pub t: f64,
    /// Generalized position, length `n + 3` [m, m, rad, rad..].
    pub qs: DVector<f64>,
    /// Generalized velocity, length `n + 3` [m/s, m/s, rad/s, rad/s..].
    pub vs: DVector<f64>,
}

/// RK4 stage buffers.
#[derive(Debug, Clone)]
struct Rk4 {
    k_q: [DVector<f64>; 4],
    k_v: [DVector<f64>; 4],
    q_tmp: DVector<f64>,
    v_tmp: DVector<f64>,
}

/// The simulated arm: model, mode, state and preallocated buffers. `step` allocates nothing.
#[derive(Debug, Clone)]
pub struct Plant {
    model: ArmModel,
    ws: Workspace,
    mode: Mode,
    state: PlantState,
    rk: Rk4,
}

impl Plant {
    /// A plant at rest with `q = 0`, the base at its mount pose.
    pub fn new(params: ArmParams, mode: Mode) -> Result<Self, PlantError> {
        params.validate()?;
        let model = ArmModel::new(params);
        let dof = model.dof();
        let z = || DVector::zeros(dof);
        let mut plant = Plant {
            ws: model.workspace(),
            mode,
            state: PlantState {
                t: 0.0,
                qs: z(),
                vs: z(),
            },
            rk: Rk4 {
                k_q: [z(), z(), z(), z()],
                k_v: [z(), z(), z(), z()],
                q_tmp: z(),
                v_tmp: z(),
            },
            model,
        };
        let n = plant.n();
        plant.reset(&vec![0.0; n], &vec![0.0; n])?;
        Ok(plant)
    }

    /// Put the arm at `q`, `qd` with the base at rest at its mount pose, time zero.
    pub fn reset(&mut self, q: &[f64], qd: &[f64]) -> Result<(), PlantError> {
        let n = self.n();
        check("q", q, n)?;
        check("qd", qd, n)?;
        let pose = self.model.params().base.mount_pose;
        self.state.t = 0.0;
        self.state.qs.as_mut_slice()[..BASE_DOF].copy_from_slice(&pose);
        self.state.qs.as_mut_slice()[BASE_DOF..].copy_from_slice(q);
        self.state.vs.fill(0.0);
        self.state.vs.as_mut_slice()[BASE_DOF..].copy_from_slice(qd);
        Ok(())
    }

    /// Set the whole generalized state (for tests and restores). In ground mode the base
    /// rates are zeroed.
    pub fn set_state(&mut self, state: PlantState) -> Result<(), PlantError> {
        let dof = self.model.dof();
        check("qs", state.qs.as_slice(), dof)?;
        check("vs", state.vs.as_slice(), dof)?;
        self.state = state;
        if self.mode == Mode::Ground {
            self.state.vs.as_mut_slice()[..BASE_DOF].fill(0.0);
        }
        Ok(())
    }

    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// Number of joints.
    pub fn n(&self) -> usize {
        self.model.n()
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// Simulation time \[s\].
    pub fn t(&self) -> f64 {
        self.state.t
    }

    /// Joint angles \[rad\].
    pub fn q(&self) -> &[f64] {
        &self.state.qs.as_slice()[BASE_DOF..]
    }

    /// Joint rates [rad/s].
    pub fn qd(&self) -> &[f64] {
        &self.state.vs.as_slice()[BASE_DOF..]
    }

    /// Base pose `[x0 (m), y0 (m), theta0 (rad)]` of `C0` in the inertial frame.
    pub fn base_pose(&self) -> [f64; 3] {
        let s = self.state.qs.as_slice();
        [s[0], s[1], s[2]]
    }

    /// Base twist `[vx0, vy0 (m/s), omega0 (rad/s)]` in the inertial frame.
    pub fn base_twist(&self) -> [f64; 3] {
        let s = self.state.vs.as_slice();
        [s[0], s[1], s[2]]
    }

    /// End effector in the arm's base frame (origin `J1`, base axes) \[m\].
    pub fn end_effector_in_base(&self) -> [f64; 2] {
        self.model.end_effector_in_base(self.q())
    }

    /// End effector in the inertial frame \[m\].
    pub fn end_effector_inertial(&mut self) -> [f64; 2] {
        self.model
            .kinematics(&mut self.ws, self.state.qs.as_slice());
        self.ws.ee
    }

    /// Switch the dynamic model (see the module docs for what is carried over).
    pub fn set_mode(&mut self, mode: Mode) {
        if mode != self.mode {
            // Ground -> space: the base is released at rest. Space -> ground: clamped in place.
            self.state.vs.as_mut_slice()[..BASE_DOF].fill(0.0);
            self.mode = mode;
        }
    }

    /// Total mechanical energy \[J\]: kinetic plus, on the ground, gravitational potential.
    pub fn energy(&mut self) -> f64 {
        let (qs, vs) = (self.state.qs.as_slice(), self.state.vs.as_slice());
        let t = self.model.kinetic_energy(&mut self.ws, qs, vs);
        match self.mode {
            Mode::Ground => t + self.model.potential_energy(&mut self.ws, qs),
            Mode::Space => t,
        }
    }

    /// Linear momentum and angular momentum about the system centre of mass.
    pub fn momentum(&mut self) -> ([f64; 2], f64) {
        let (qs, vs) = (self.state.qs.as_slice(), self.state.vs.as_slice());
        self.model.momentum(&mut self.ws, qs, vs)
    }

    /// The true joint-space model `qdd = U(x) + W(x) tau` at the current state (Eqs. 4
    /// and 8): on the ground `W = M^-1`, `U = -M^-1 (C qd + G)`; in orbit `W` is the arm
    /// block of `M_s^-1` and `U` the arm rows of `-M_s^-1 C_s v_s`. The controller never
    /// sees these; they measure how well its fuzzy estimates learn. Allocation-free.
    pub fn true_u_w(&mut self, u: &mut [f64], w: &mut DMatrix<f64>) -> Result<(), PlantError> {
        let n = self.n();
        let dof = self.model.dof();
        assert!(
            u.len() == n && w.nrows() == n && w.ncols() == n,
            "U/W sizes"
        );
        let zero = &mut self.rk.k_q[0];
        zero.fill(0.0);
        let acc = &mut self.rk.k_v[0];
        let tau0 = &zero.as_slice()[..n];
        let (qs, vs) = (self.state.qs.as_slice(), self.state.vs.as_slice());
        match self.mode {
            Mode::Ground => self.model.forward_dynamics_ground(
                &mut self.ws,
                qs,
                vs,
                tau0,
                acc.as_mut_slice(),
            )?,
            Mode::Space => {
                self.model
                    .forward_dynamics_free(&mut self.ws, qs, vs, tau0, acc.as_mut_slice())?
            }
        }
        u.copy_from_slice(&acc.as_slice()[BASE_DOF..]);
        // W = (d qdd / d tau): the dynamics are affine in tau, so one solve per column.
        let unit = &mut self.rk.k_q[1];
        for j in 0..n {
            unit.fill(0.0);
            unit[j] = 1.0;
            let tau = &unit.as_slice()[..n];
            match self.mode {
                Mode::Ground => self.model.forward_dynamics_ground(
                    &mut self.ws,
                    qs,
                    vs,
                    tau,
                    acc.as_mut_slice(),
                )?,
                Mode::Space => self.model.forward_dynamics_free(
                    &mut self.ws,
                    qs,
                    vs,
                    tau,
                    acc.as_mut_slice(),
                )?,
            }
            for i in 0..n {
                w[(i, j)] = acc[BASE_DOF + i] - u[i];
            }
        }
        let _ = dof;
        Ok(())
    }

    /// Generalized accelerations for the current mode.
    fn accel(
        model: &ArmModel,
        ws: &mut Workspace,
        mode: Mode,
        qs: &[f64],
        vs: &[f64],
        tau: &[f64],
        acc: &mut [f64],
    ) -> Result<(), NotPositiveDefinite> {
        match mode {
            Mode::Ground => model.forward_dynamics_ground(ws, qs, vs, tau, acc),
            Mode::Space => model.forward_dynamics_free(ws, qs, vs, tau, acc),
        }
    }

    /// Advance by `dt` seconds in `substeps` equal RK4 steps, holding the joint torque `tau`
    /// [N m] constant. Rejects a wrong length, a non-finite torque or a bad `dt` before
    /// touching the state; reports divergence (non-finite state) after the step, leaving
    /// the state as it was before the step.
    pub fn step(&mut self, tau: &[f64], dt: f64, substeps: u32) -> Result<(), PlantError> {
        check("tau", tau, self.n())?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PlantError::BadStep(dt));
        }
        let substeps = substeps.max(1);
        let h = dt / f64::from(substeps);
        let t0 = self.state.t;
        for _ in 0..substeps {
            if let Err(e) = self.rk4(tau, h) {
                self.state.t = t0;
                return Err(e);
            }
        }
        self.state.t = t0 + dt;
        Ok(())
    }

    fn rk4(&mut self, tau: &[f64], h: f64) -> Result<(), PlantError> {
        let Plant {
            model,
            ws,
            mode,
            state,
            rk,
        } = self;
        let dof = model.dof();
        let Rk4 {
            k_q,
            k_v,
            q_tmp,
            v_tmp,
        } = rk;
        // Stage 1 at the current state.
        k_q[0].copy_from(&state.vs);
        Self::accel(
            model,
            ws,
            *mode,
            state.qs.as_slice(),
            state.vs.as_slice(),
            tau,
            k_v[0].as_mut_slice(),
        )?;
        // Stages 2..4.
        for s in 1..4 {
            let a = if s == 3 { h } else { 0.5 * h };
            for i in 0..dof {
                q_tmp[i] = state.qs[i] + a * k_q[s - 1][i];
                v_tmp[i] = state.vs[i] + a * k_v[s - 1][i];
            }
            k_q[s].copy_from(v_tmp);
            Self::accel(
                model,
                ws,
                *mode,
                q_tmp.as_slice(),
                v_tmp.as_slice(),
                tau,
                k_v[s].as_mut_slice(),
            )?;
        }
        // Combine into the temporaries first so a non-finite result leaves the state intact.
        for i in 0..dof {
            q_tmp[i] =
                state.qs[i] + h / 6.0 * (k_q[0][i] + 2.0 * k_q[1][i] + 2.0 * k_q[2][i] + k_q[3][i]);
            v_tmp[i] =
                state.vs[i] + h / 6.0 * (k_v[0][i] + 2.0 * k_v[1][i] + 2.0 * k_v[2][i] + k_v[3][i]);
        }
        if q_tmp.iter().chain(v_tmp.iter()).any(|x| !x.is_finite()) {
            return Err(PlantError::NonFiniteState { t: state.t });
        }
        state.qs.copy_from(q_tmp);
        state.vs.copy_from(v_tmp);
        state.t += h;
        Ok(())
    }
}
