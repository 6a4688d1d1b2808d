//! Simulated planar space manipulator of the FARC paper ("Fuzzy adaptive robust control
//! for space robot considering the effect of the gravity"), as a pure library: no
//! middleware, no clock, no I/O.
//!
//! - [`params`]: the arm's physical parameters (Table 1), validated, from TOML.
//! - [`model`]: exact kinematics and dynamics of the fixed-base (Eq. 1) and
//!   free-floating (Eq. 5) models.
//! - [`plant`]: state, mode switch (ground <-> space) and the RK4 integrator.
//! - [`defaults`]: the plant node's default parameter values.
//! - [`node_params`]: the plant node's parameters, declared once, and its typed, validated
//!   configuration (the arm file read through the node's reader, once).
//! - [`stepper`]: the held torque, command timeout, sub-steps and divergence stop, as the
//!   plant node and the offline runner step the arm.

pub mod defaults;
pub mod model;
pub mod node_params;
pub mod params;
pub mod plant;
pub mod stepper;

pub use model::{ArmModel, BASE_DOF, Workspace};
pub use params::{
    ArmParams, BaseParams, LinkParams, PAPER_CIRCLE_START_Q, PAPER_CIRCLE_START_QD, ParamsError,
};
pub use plant::{Mode, Plant, PlantError, PlantState};
