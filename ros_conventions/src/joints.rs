//! Joint-space input checking, ros2_control style.
//!
//! - [`JointStateMapper`]: takes a `sensor_msgs/JointState` whose joints may come in any
//!   order and with extra joints, and writes `q`, `qd` in *our* joint order, matched **by
//!   name**. Rejects (and says why) a message with a missing joint, arrays of the wrong
//!   length, or a non-finite value. Missing velocities (empty `velocity`) are estimated by
//!   a backward difference of positions over the header stamps; the first such sample has
//!   no estimate and is rejected as [`Rejection::NoVelocityYet`].
//! - [`check_command`]: a `std_msgs/Float64MultiArray` command, `data[i]` for `joints[i]`
//!   as forward_command_controller expects: wrong length or non-finite values are rejected.
//! - [`Throttle`]: at most one warning per period, counting what it suppressed.

use std::time::{Duration, Instant};

use msgs::{Float64MultiArray, JointState};

/// Why an input was dropped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    #[error("joint '{0}' is missing from the JointState")]
    MissingJoint(String),
    #[error("JointState {field} has {len} values for {names} names")]
    Length {
        field: &'static str,
        len: usize,
        names: usize,
    },
    #[error("JointState has no positions")]
    NoPositions,
    #[error("{field} of joint '{joint}' is not finite ({value})")]
    NonFinite {
        field: &'static str,
        joint: String,
        value: f64,
    },
    #[error("no velocities in the message and no earlier sample to estimate them from")]
    NoVelocityYet,
    #[error("stamp does not advance ({stamp_ns} ns after {prev_ns} ns), cannot estimate velocity")]
    StampNotIncreasing { stamp_ns: i64, prev_ns: i64 },
    #[error("command has {got} values, expected {expected} (one per joint, in `joints` order)")]
    CommandLength { got: usize, expected: usize },
    #[error("command value {index} is not finite ({value})")]
    CommandNonFinite { index: usize, value: f64 },
}

/// What a [`Rejection`] is counted as (each node keeps one counter per kind).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RejectionKind {
    MissingJoint,
    BadLength,
    NonFinite,
    NoVelocity,
}

impl RejectionKind {
    /// The counter's key in `/diagnostics` (`dropped_<key>`).
    pub fn as_str(self) -> &'static str {
        match self {
            RejectionKind::MissingJoint => "missing_joint",
            RejectionKind::BadLength => "bad_length",
            RejectionKind::NonFinite => "non_finite",
            RejectionKind::NoVelocity => "no_velocity",
        }
    }
}

impl Rejection {
    /// Which counter counts it.
    pub fn kind(&self) -> RejectionKind {
        match self {
            Rejection::MissingJoint(_) => RejectionKind::MissingJoint,
            Rejection::Length { .. } | Rejection::NoPositions => RejectionKind::BadLength,
            Rejection::NonFinite { .. } => RejectionKind::NonFinite,
            Rejection::NoVelocityYet | Rejection::StampNotIncreasing { .. } => {
                RejectionKind::NoVelocity
            }
            Rejection::CommandLength { .. } => RejectionKind::BadLength,
            Rejection::CommandNonFinite { .. } => RejectionKind::NonFinite,
        }
    }
}

/// A joint state in our joint order.
#[derive(Debug, Clone, PartialEq)]
pub struct MappedState {
    /// Header stamp \[ns\].
    pub stamp_ns: i64,
    /// Positions \[rad\].
    pub q: Vec<f64>,
    /// Velocities [rad/s] (measured or estimated).
    pub qd: Vec<f64>,
    /// Efforts if the message had them, else zeros.
    pub effort: Vec<f64>,
    /// Whether `qd` was estimated from positions.
    pub qd_estimated: bool,
}

impl MappedState {
    pub fn zeros(n: usize) -> Self {
        MappedState {
            stamp_ns: 0,
            q: vec![0.0; n],
            qd: vec![0.0; n],
            effort: vec![0.0; n],
            qd_estimated: false,
        }
    }
}

/// Maps JointState messages onto a fixed joint list.
#[derive(Debug, Clone)]
pub struct JointStateMapper {
    joints: Vec<String>,
    index: Vec<usize>,
    prev: Option<(i64, Vec<f64>)>,
}

impl JointStateMapper {
    pub fn new(joints: Vec<String>) -> Self {
        let n = joints.len();
        JointStateMapper {
            joints,
            index: vec![0; n],
            prev: None,
        }
    }

    pub fn joints(&self) -> &[String] {
        &self.joints
    }

    /// Map `msg` into `out` (whose vectors have our joint count). On error `out` is
    /// unchanged.
    pub fn map(&mut self, msg: &JointState, out: &mut MappedState) -> Result<(), Rejection> {
        let names = msg.name.len();
        for (field, len) in [
            ("position", msg.position.len()),
            ("velocity", msg.velocity.len()),
            ("effort", msg.effort.len()),
        ] {
            if len != 0 && len != names {
                return Err(Rejection::Length { field, len, names });
            }
        }
        if msg.position.is_empty() {
            return Err(Rejection::NoPositions);
        }
        for (k, joint) in self.joints.iter().enumerate() {
            match msg.name.iter().position(|n| n == joint) {
                Some(i) => self.index[k] = i,
                None => return Err(Rejection::MissingJoint(joint.clone())),
            }
        }
        for (k, &i) in self.index.iter().enumerate() {
            for (field, arr) in [
                ("position", &msg.position),
                ("velocity", &msg.velocity),
                ("effort", &msg.effort),
            ] {
                if let Some(&v) = arr.get(i)
                    && !v.is_finite()
                {
                    return Err(Rejection::NonFinite {
                        field,
                        joint: self.joints[k].clone(),
                        value: v,
                    });
                }
            }
        }
        let stamp_ns = msg.header.stamp.to_nanos();
        let estimated = msg.velocity.is_empty();
        if estimated {
            match &self.prev {
                None => {
                    self.remember(stamp_ns, msg);
                    return Err(Rejection::NoVelocityYet);
                }
                Some((prev_ns, _)) if stamp_ns <= *prev_ns => {
                    return Err(Rejection::StampNotIncreasing {
                        stamp_ns,
                        prev_ns: *prev_ns,
                    });
                }
                Some(_) => {}
            }
        }
        let dt = self
            .prev
            .as_ref()
            .map(|(p, _)| (stamp_ns - p) as f64 * 1e-9);
        for (k, &i) in self.index.iter().enumerate() {
            let q = msg.position[i];
            out.qd[k] = if estimated {
                let (_, prev_q) = self.prev.as_ref().expect("checked above");
                (q - prev_q[k]) / dt.expect("checked above")
            } else {
                msg.velocity[i]
            };
            out.q[k] = q;
            out.effort[k] = msg.effort.get(i).copied().unwrap_or(0.0);
        }
        out.stamp_ns = stamp_ns;
        out.qd_estimated = estimated;
        self.remember(stamp_ns, msg);
        Ok(())
    }

    fn remember(&mut self, stamp_ns: i64, msg: &JointState) {
        let n = self.joints.len();
        let prev = self.prev.get_or_insert_with(|| (0, vec![0.0; n]));
        prev.0 = stamp_ns;
        for (k, &i) in self.index.iter().enumerate() {
            prev.1[k] = msg.position[i];
        }
    }
}

/// Check a command for `n` joints; returns its data.
pub fn check_command(msg: &Float64MultiArray, n: usize) -> Result<&[f64], Rejection> {
    if msg.data.len() != n {
        return Err(Rejection::CommandLength {
            got: msg.data.len(),
            expected: n,
        });
    }
    if let Some((index, &value)) = msg.data.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Rejection::CommandNonFinite { index, value });
    }
    Ok(&msg.data)
}

/// Rate limit for warnings.
#[derive(Debug, Clone)]
pub struct Throttle {
    period: Duration,
    last: Option<Instant>,
    /// Events suppressed since the last one let through.
    pub suppressed: u64,
}

impl Throttle {
    pub fn new(period: Duration) -> Self {
        Throttle {
            period,
            last: None,
            suppressed: 0,
        }
    }

    /// Whether to emit now; returns the number suppressed since the last emission.
    pub fn ready(&mut self, now: Instant) -> Option<u64> {
        match self.last {
            Some(t) if now.duration_since(t) < self.period => {
                self.suppressed += 1;
                None
            }
            _ => {
                self.last = Some(now);
                Some(std::mem::take(&mut self.suppressed))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::{Header, Time};

    fn js(names: &[&str], pos: &[f64], vel: &[f64], stamp_ns: i64) -> JointState {
        JointState {
            header: Header::new(Time::from_nanos(stamp_ns), ""),
            name: names.iter().map(|s| s.to_string()).collect(),
            position: pos.to_vec(),
            velocity: vel.to_vec(),
            effort: vec![],
        }
    }

    fn mapper() -> (JointStateMapper, MappedState) {
        (
            JointStateMapper::new(vec!["joint1".into(), "joint2".into()]),
            MappedState::zeros(2),
        )
    }

    #[test]
    fn matches_by_name_ignoring_order_and_extra_joints() {
        let (mut m, mut out) = mapper();
        let msg = js(
            &["gripper", "joint2", "joint1"],
            &[9.0, 2.0, 1.0],
            &[9.0, 0.2, 0.1],
            5,
        );
        m.map(&msg, &mut out).unwrap();
        assert_eq!(out.q, vec![1.0, 2.0]);
        assert_eq!(out.qd, vec![0.1, 0.2]);
        assert!(!out.qd_estimated);
    }

    #[test]
    fn rejects_missing_joint_bad_lengths_and_non_finite_leaving_output_unchanged() {
        let (mut m, mut out) = mapper();
        let before = out.clone();
        assert_eq!(
            m.map(&js(&["joint1"], &[1.0], &[0.0], 1), &mut out),
            Err(Rejection::MissingJoint("joint2".into()))
        );
        assert!(matches!(
            m.map(&js(&["joint1", "joint2"], &[1.0], &[0.0, 0.0], 1), &mut out),
            Err(Rejection::Length {
                field: "position",
                ..
            })
        ));
        assert!(matches!(
            m.map(&js(&["joint1", "joint2"], &[1.0, 2.0], &[0.0], 1), &mut out),
            Err(Rejection::Length {
                field: "velocity",
                ..
            })
        ));
        assert!(matches!(
            m.map(
                &js(&["joint1", "joint2"], &[1.0, f64::NAN], &[0.0, 0.0], 1),
                &mut out
            ),
            Err(Rejection::NonFinite {
                field: "position",
                ..
            })
        ));
        assert!(matches!(
            m.map(
                &js(&["joint1", "joint2"], &[1.0, 2.0], &[f64::INFINITY, 0.0], 1),
                &mut out
            ),
            Err(Rejection::NonFinite {
                field: "velocity",
                ..
            })
        ));
        // A NaN on a joint we do not use does not matter.
        m.map(
            &js(
                &["joint1", "joint2", "x"],
                &[1.0, 2.0, f64::NAN],
                &[0.0, 0.0, 0.0],
                1,
            ),
            &mut out,
        )
        .unwrap();
        let mut out2 = before.clone();
        assert!(m.map(&js(&[], &[], &[], 1), &mut out2).is_err());
        assert_eq!(out2, before);
    }

    #[test]
    fn estimates_missing_velocities_from_positions() {
        let (mut m, mut out) = mapper();
        assert_eq!(
            m.map(
                &js(&["joint2", "joint1"], &[2.0, 1.0], &[], 1_000_000),
                &mut out
            ),
            Err(Rejection::NoVelocityYet)
        );
        m.map(
            &js(&["joint2", "joint1"], &[2.002, 0.999], &[], 2_000_000),
            &mut out,
        )
        .unwrap();
        assert!(out.qd_estimated);
        assert!(
            (out.qd[0] + 1.0).abs() < 1e-9 && (out.qd[1] - 2.0).abs() < 1e-9,
            "{:?}",
            out.qd
        );
        assert!(matches!(
            m.map(
                &js(&["joint2", "joint1"], &[2.0, 1.0], &[], 2_000_000),
                &mut out
            ),
            Err(Rejection::StampNotIncreasing { .. })
        ));
    }

    #[test]
    fn command_checks() {
        let ok = Float64MultiArray::from_data(vec![1.0, 2.0]);
        assert_eq!(check_command(&ok, 2).unwrap(), &[1.0, 2.0]);
        assert_eq!(
            check_command(&Float64MultiArray::from_data(vec![1.0]), 2),
            Err(Rejection::CommandLength {
                got: 1,
                expected: 2
            })
        );
        assert!(matches!(
            check_command(&Float64MultiArray::from_data(vec![1.0, f64::NAN]), 2),
            Err(Rejection::CommandNonFinite { index: 1, .. })
        ));
    }

    #[test]
    fn throttle_lets_one_through_per_period_and_counts_the_rest() {
        let mut t = Throttle::new(Duration::from_secs(1));
        let t0 = Instant::now();
        assert_eq!(t.ready(t0), Some(0));
        assert_eq!(t.ready(t0 + Duration::from_millis(10)), None);
        assert_eq!(t.ready(t0 + Duration::from_millis(20)), None);
        assert_eq!(t.ready(t0 + Duration::from_millis(1100)), Some(2));
    }
}
