//! Named controllers and the standard cases of the paper reproduction, shared by the
//! command line, the study and the tests.

use farc_controller::{FarcParams, PdParams};
use serde::{Deserialize, Serialize};

use crate::runner::ControllerSpec;

/// The controllers the study compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Named {
    /// FARC, the default variant (Table 2, eps = 0.1, projections; docs/paper-notes.md).
    Farc,
    /// FARC exactly as printed with Table 2 (eps = 0.001, no projections).
    FarcPrinted,
    /// The paper's PD: kp = 250, kd = 25, ground gravity term.
    Pd,
    /// A plain PD with FARC's effective gains kp = beta Lambda = 25000, kd = beta = 500.
    PdEffective,
}

impl Named {
    pub const ALL: [Named; 4] = [
        Named::Farc,
        Named::FarcPrinted,
        Named::Pd,
        Named::PdEffective,
    ];

    pub fn label(self) -> &'static str {
        match self {
            Named::Farc => "FARC (default)",
            Named::FarcPrinted => "FARC (as printed)",
            Named::Pd => "PD + gravity (paper)",
            Named::PdEffective => "PD kp=25000 kd=500",
        }
    }

    pub fn slug(self) -> &'static str {
        match self {
            Named::Farc => "farc",
            Named::FarcPrinted => "farc_printed",
            Named::Pd => "pd",
            Named::PdEffective => "pd_effective",
        }
    }

    /// The controller with an optional per-joint torque limit [N m].
    pub fn spec(self, torque_limit: Option<f64>) -> ControllerSpec {
        let lim = torque_limit.unwrap_or(f64::INFINITY);
        match self {
            Named::Farc | Named::FarcPrinted => {
                let mut p = if self == Named::Farc {
                    FarcParams::paper(2)
                } else {
                    FarcParams::paper_as_printed(2)
                };
                p.torque_limit = vec![lim; 2];
                ControllerSpec::Farc(Box::new(p))
            }
            Named::Pd | Named::PdEffective => {
                let mut p = if self == Named::Pd {
                    PdParams::paper()
                } else {
                    let f = FarcParams::table2(2);
                    PdParams::plain(f.beta * f.lambda[0], f.beta, 2)
                };
                p.torque_limit = vec![lim; 2];
                ControllerSpec::Pd(p)
            }
        }
    }
}
