//! Offline closed loop of the FARC paper's Section 5: the `plant_sim` arm driven by a
//! `farc_controller` law at a fixed rate, with scenarios (ground, space, switch), initial
//! error, measurement noise, transport delay, CSV output, figures and studies.

pub mod analysis;
pub mod bag;
pub mod cases;
pub mod csv;
pub mod learning_report;
pub mod metrics;
pub mod plots;
pub mod runner;
pub mod study;

pub use metrics::{Metrics, MetricsAcc, metrics};
pub use runner::{ControllerSpec, Noise, Row, RunSummary, Scenario, Schedule, run, run_with};
