//! Physical parameters of the planar arm and its base (paper Table 1), loaded from TOML
//! and validated on construction.
//!
//! Geometry (paper Fig. 1, planar case): body `B0` is the base with centre of mass `C0`;
//! link `B_i` (i = 1..n) turns about joint `J_i`. `a_i` is the distance from `J_i` to the
//! link's centre of mass `C_i`, `b_i` from `C_i` to the next joint `J_{i+1}` (or to the end
//! effector for the last link); both lie on the link's axis, so the link length is
//! `a_i + b_i`. `b0` is the vector from `C0` to `J1`, in the base frame.
//!
//! The default is the paper's two-link arm (Table 1); [`ArmParams::from_toml_str`] reads
//! the same structure from a file (see `plant_sim/config/paper_arm.toml`).

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Largest number of links accepted. The dynamics are O(n^3) per step; the bound keeps a
/// mistyped config from allocating absurd workspaces.
pub const MAX_LINKS: usize = 16;

/// Joint angles \[rad\] at the start (t = 0) of the paper's Table 2 circle for Table 1's arm
/// (inverse kinematics, elbow-positive branch): the plant node's default initial state, so
/// that a run starts on the reference. Checked against the trajectory generator in
/// `closed_loop`'s tests.
pub const PAPER_CIRCLE_START_Q: [f64; 2] = [-0.9581921787462743, 1.9163843574925483];

/// Joint rates [rad/s] at the start of the Table 2 circle (see [`PAPER_CIRCLE_START_Q`]).
pub const PAPER_CIRCLE_START_QD: [f64; 2] = [0.40977295481605996, 0.0];

/// Errors from loading or validating arm parameters.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum ParamsError {
    #[error("arm must have at least one link")]
    NoLinks,
    #[error("arm has {0} links; at most {MAX_LINKS} are supported")]
    TooManyLinks(usize),
    #[error("{what} must be finite and > 0, got {value}")]
    NotPositive { what: String, value: f64 },
    #[error("{what} must be finite and >= 0, got {value}")]
    Negative { what: String, value: f64 },
    #[error("{what} must be finite, got {value}")]
    NotFinite { what: String, value: f64 },
    #[error("link {index}: length a + b must be > 0 (a = {a}, b = {b})")]
    ZeroLength { index: usize, a: f64, b: f64 },
    #[error("cannot parse arm parameters: {0}")]
    Parse(String),
}

/// The base body `B0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseParams {
    /// Vector from the base centre of mass `C0` to joint `J1`, in the base frame \[m\].
    /// Table 1: b0 = 0.5 m, taken along the base x axis.
    pub b0: [f64; 2],
    /// Base mass `m0` \[kg\]. Table 1: 40 kg.
    pub mass: f64,
    /// Base moment of inertia about `C0` (z axis) [kg m^2]. Table 1: 6.667.
    pub inertia: f64,
    /// Pose `[x0 (m), y0 (m), theta0 (rad)]` of `C0` in the inertial frame where the ground
    /// model clamps the base, and where the free-floating model starts it. Default zero.
    #[serde(default)]
    pub mount_pose: [f64; 3],
}

/// One link `B_i`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkParams {
    /// Distance from joint `J_i` to the link centre of mass `C_i` \[m\], typically 0.1–2.
    pub a: f64,
    /// Distance from `C_i` to joint `J_{i+1}` (or the end effector) \[m\].
    pub b: f64,
    /// Link mass `m_i` \[kg\].
    pub mass: f64,
    /// Link moment of inertia about `C_i` (z axis) [kg m^2].
    pub inertia: f64,
}

impl LinkParams {
    /// Link length `a + b` \[m\].
    pub fn length(&self) -> f64 {
        self.a + self.b
    }
}

/// The whole arm: base, links and the gravity the ground model applies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmParams {
    /// Gravity acceleration vector in the inertial frame [m/s^2], used by the ground
    /// model only. Default `[0, -9.81]`; the Moon `[0, -1.62]`, Mars `[0, -3.71]`.
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 2],
    pub base: BaseParams,
    pub links: Vec<LinkParams>,
}

fn default_gravity() -> [f64; 2] {
    [0.0, -9.81]
}

impl Default for ArmParams {
    /// The paper's two-link arm, Table 1.
    fn default() -> Self {
        Self::paper()
    }
}

impl ArmParams {
    /// The paper's two-link arm on its base, Table 1, with Earth gravity along -y.
    pub fn paper() -> Self {
        ArmParams {
            gravity: default_gravity(),
            base: BaseParams {
                b0: [0.5, 0.0],
                mass: 40.0,
                inertia: 6.667,
                mount_pose: [0.0; 3],
            },
            links: vec![
                LinkParams {
                    a: 0.5,
                    b: 0.5,
                    mass: 4.0,
                    inertia: 0.333,
                },
                LinkParams {
                    a: 0.5,
                    b: 0.5,
                    mass: 3.0,
                    inertia: 0.250,
                },
            ],
        }
    }

    /// Number of links (= actuated joints) `n`.
    pub fn n(&self) -> usize {
        self.links.len()
    }

    /// Parse and validate a TOML document (format: `plant_sim/config/paper_arm.toml`).
    pub fn from_toml_str(text: &str) -> Result<Self, ParamsError> {
        let p: ArmParams = toml::from_str(text).map_err(|e| ParamsError::Parse(e.to_string()))?;
        p.validate()?;
        Ok(p)
    }

    /// Check every value; returns the first offending one.
    pub fn validate(&self) -> Result<(), ParamsError> {
        fn positive(what: String, value: f64) -> Result<(), ParamsError> {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ParamsError::NotPositive { what, value })
            }
        }
        fn non_negative(what: String, value: f64) -> Result<(), ParamsError> {
            if value.is_finite() && value >= 0.0 {
                Ok(())
            } else {
                Err(ParamsError::Negative { what, value })
            }
        }
        fn finite(what: String, value: f64) -> Result<(), ParamsError> {
            if value.is_finite() {
                Ok(())
            } else {
                Err(ParamsError::NotFinite { what, value })
            }
        }
        if self.links.is_empty() {
            return Err(ParamsError::NoLinks);
        }
        if self.links.len() > MAX_LINKS {
            return Err(ParamsError::TooManyLinks(self.links.len()));
        }
        for (k, g) in self.gravity.iter().enumerate() {
            finite(format!("gravity[{k}]"), *g)?;
        }
        for (k, v) in self.base.b0.iter().enumerate() {
            finite(format!("base.b0[{k}]"), *v)?;
        }
        for (k, v) in self.base.mount_pose.iter().enumerate() {
            finite(format!("base.mount_pose[{k}]"), *v)?;
        }
        positive("base.mass".into(), self.base.mass)?;
        positive("base.inertia".into(), self.base.inertia)?;
        for (i, l) in self.links.iter().enumerate() {
            let idx = i + 1;
            non_negative(format!("links[{idx}].a"), l.a)?;
            non_negative(format!("links[{idx}].b"), l.b)?;
            positive(format!("links[{idx}].mass"), l.mass)?;
            positive(format!("links[{idx}].inertia"), l.inertia)?;
            if l.length() <= 0.0 {
                return Err(ParamsError::ZeroLength {
                    index: idx,
                    a: l.a,
                    b: l.b,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_config_is_the_paper_arm() {
        let text = include_str!("../config/paper_arm.toml");
        assert_eq!(ArmParams::from_toml_str(text).unwrap(), ArmParams::paper());
    }

    #[test]
    fn rejects_bad_values_with_the_offending_number() {
        let mut p = ArmParams::paper();
        p.links[1].mass = -3.0;
        assert_eq!(
            p.validate(),
            Err(ParamsError::NotPositive {
                what: "links[2].mass".into(),
                value: -3.0
            })
        );
        let mut p = ArmParams::paper();
        p.gravity[1] = f64::NAN;
        assert!(matches!(p.validate(), Err(ParamsError::NotFinite { .. })));
        let mut p = ArmParams::paper();
        p.links.clear();
        assert_eq!(p.validate(), Err(ParamsError::NoLinks));
        let mut p = ArmParams::paper();
        p.links[0].a = 0.0;
        p.links[0].b = 0.0;
        assert!(matches!(
            p.validate(),
            Err(ParamsError::ZeroLength { index: 1, .. })
        ));
    }

    #[test]
    fn rejects_unknown_keys_and_missing_fields() {
        let err = ArmParams::from_toml_str(
            "gravity = [0.0, -9.81]\n[base]\nb0=[0.5,0]\nmass=1\ninertia=1\nfoo=2\nlinks=[]",
        )
        .unwrap_err();
        assert!(matches!(err, ParamsError::Parse(_)), "{err}");
        let err = ArmParams::from_toml_str("[base]\nb0=[0.5,0]\nmass=1\n").unwrap_err();
        assert!(matches!(err, ParamsError::Parse(_)), "{err}");
    }
}
