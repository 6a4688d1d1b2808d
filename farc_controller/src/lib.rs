//! Fuzzy adaptive robust control (FARC) of the paper "Fuzzy adaptive robust control for
//! space robot considering the effect of the gravity", as a pure library: no middleware,
//! no clock, no I/O, no allocation per step. Model-free: nothing here knows the plant.
//!
//! - [`fuzzy`]: the fuzzy basis of Eqs. (9)–(11).
//! - [`law`]: the FARC law, Eqs. (12)–(34), with Table 2 defaults.
//! - [`pd`]: the paper's PD baseline with a gravity term.
//! - [`prediction`]: the live, filtered prediction error of the law's model `U_hat + W_hat tau`.
//! - [`trajectory`]: reference generators (the Table 2 circle via inverse kinematics, ...).
//! - [`period`]: one control period (staleness, trajectory time, `dt`, zero-torque fallback,
//!   monitor cadence) as the node's loops and the offline runner all run it.
//! - [`defaults`]: the controller node's default parameter values.
//! - [`diagnostics`]: the controller's `/diagnostics` keys as one typed struct, written by
//!   the node and read by the bench, `farc_bag` and the tests.
//! - [`node_params`]: the controller node's parameters, declared once (name, type, default,
//!   range, read-only flag, description), and the typed, validated configuration built
//!   from them; the node, its parameter file and the README table are generated from it.
//! - [`Controller`]: either law, stepped by [`period::ControlCore`] through [`period::Law`].

// Index loops mirror the papers' index notation (r_i, tau_cj, theta_w_ij).
#![allow(clippy::needless_range_loop)]

pub mod composite;
pub mod defaults;
pub mod diagnostics;
pub mod error;
pub mod fuzzy;
pub mod law;
pub mod node_params;
pub mod pd;
pub mod period;
pub mod prediction;
pub mod trajectory;

pub use composite::{CompositeParams, SpdBounds};
pub use error::{ConfigError, StepError};
pub use fuzzy::{FuzzyBasis, FuzzyConfig, GaussianSet};
pub use law::{
    Adaptation, AdaptiveNorms, AdaptiveState, FarcLaw, FarcParams, FarcTerms, Robustness,
};
pub use pd::{GravityModel, PdController, PdParams};
pub use period::{ControlCore, Law, PeriodError, PeriodParams, Status, StatusKind, Wake};
pub use trajectory::{Circle, Elbow, RefSample, Trajectory, TrajectoryConfig};

/// Either controller behind one interface.
#[derive(Debug, Clone)]
pub enum Controller {
    Farc(Box<FarcLaw>),
    Pd(Box<PdController>),
}

impl Controller {
    pub fn n(&self) -> usize {
        match self {
            Controller::Farc(l) => l.n(),
            Controller::Pd(p) => p.n(),
        }
    }

    /// Short name: `farc` or `pd`.
    pub fn kind(&self) -> &'static str {
        match self {
            Controller::Farc(_) => "farc",
            Controller::Pd(_) => "pd",
        }
    }
}
