//! Offline closed loop of the FARC paper's Section 5: the `plant_sim` arm driven by a
//! `farc_controller` law at a fixed rate ([`runner`], the same `ControlCore` and plant
//! `Stepper` the nodes run), the scenarios and controllers it is run with ([`cases`]), and
//! the tracking metrics of a run ([`mod@metrics`]). Bags, figures, reports and the command-line
//! tools built on it are in the `farc_tools` crate.

pub mod cases;
pub mod metrics;
pub mod runner;

pub use metrics::{Metrics, MetricsAcc, delay_margin, measure, metrics};
pub use runner::{
    ControllerSpec, Noise, Row, RunError, RunSummary, Scenario, Schedule, run, run_with,
};
