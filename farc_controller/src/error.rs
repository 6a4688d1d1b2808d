//! Typed errors of the controller library.

use thiserror::Error;

/// An invalid configuration value: which parameter, and why.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("invalid {name}: {reason}")]
pub struct ConfigError {
    /// Parameter name as the node declares it (e.g. `beta`, `fuzzy.sets`).
    pub name: String,
    pub reason: String,
}

impl ConfigError {
    pub fn invalid(name: impl Into<String>, reason: impl Into<String>) -> Self {
        ConfigError {
            name: name.into(),
            reason: reason.into(),
        }
    }
}

/// Why a control step produced no torque.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StepError {
    #[error("expected {expected} values for {what}, got {got}")]
    Length {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{what}[{index}] is not finite ({value})")]
    NonFiniteInput {
        what: &'static str,
        index: usize,
        value: f64,
    },
    #[error("time step must be finite and > 0, got {0}")]
    BadStep(f64),
    /// The law itself produced a non-finite value (e.g. the printed law once its robust
    /// term's denominator ||r||^2 + delta reaches zero). The adaptive state is left as it
    /// was before the step.
    #[error("control law produced a non-finite {what}")]
    NonFiniteOutput { what: &'static str },
    /// A model-based law's matrix is singular at this state (the offline runner's
    /// computed torque: `W(x)`).
    #[error("{what} is singular")]
    Singular { what: &'static str },
}

pub(crate) fn check_input(what: &'static str, v: &[f64], n: usize) -> Result<(), StepError> {
    if v.len() != n {
        return Err(StepError::Length {
            what,
            expected: n,
            got: v.len(),
        });
    }
    if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(StepError::NonFiniteInput { what, index, value });
    }
    Ok(())
}
