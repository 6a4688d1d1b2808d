//! Allocation-free forms of the controller's outgoing messages.
//!
//! ros2-client's `Publisher::publish` takes the message by value, so publishing
//! `msgs::Float64MultiArray` or `msgs::JointState` every period means building `Vec`s (and
//! cloning the joint names) every period. These types hold their numbers in fixed arrays
//! and the names behind an `Arc`, are `Clone` without allocating, and serialize to exactly
//! the CDR bytes of the `msgs` types (tests below), so the wire and the ROS type names are
//! unchanged: `std_msgs/msg/Float64MultiArray` and `sensor_msgs/msg/JointState`.

use std::sync::Arc;

use msgs::Time;
use serde::ser::{Serialize, SerializeStruct, Serializer};

use crate::control::MAX_JOINTS;

/// Up to [`MAX_JOINTS`] doubles, serialized as a CDR sequence (`float64[]`: a `u32` length,
/// then the elements).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FixedSeq {
    len: usize,
    buf: [f64; MAX_JOINTS],
}

impl FixedSeq {
    /// `len` zeros (panics if `len > MAX_JOINTS`; the node checks the joint count first).
    pub fn zeros(len: usize) -> Self {
        assert!(len <= MAX_JOINTS, "at most {MAX_JOINTS} elements");
        FixedSeq {
            len,
            buf: [0.0; MAX_JOINTS],
        }
    }

    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.buf[..self.len]
    }

    pub fn as_slice(&self) -> &[f64] {
        &self.buf[..self.len]
    }
}

impl Serialize for FixedSeq {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.as_slice())
    }
}

/// `std_msgs/Float64MultiArray` with an empty layout (`dim = []`, `data_offset = 0`), as
/// `msgs::Float64MultiArray::from_data` builds it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CommandMsg {
    pub data: FixedSeq,
}

impl Serialize for CommandMsg {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        struct EmptyLayout;
        impl Serialize for EmptyLayout {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut st = s.serialize_struct("MultiArrayLayout", 2)?;
                st.serialize_field("dim", &[] as &[u32])?;
                st.serialize_field("data_offset", &0u32)?;
                st.end()
            }
        }
        let mut st = s.serialize_struct("Float64MultiArray", 2)?;
        st.serialize_field("layout", &EmptyLayout)?;
        st.serialize_field("data", &self.data)?;
        st.end()
    }
}

/// Joint names shared by every message (cloning is a reference-count increment).
#[derive(Clone, Debug, PartialEq)]
pub struct Names(pub Arc<[String]>);

impl Serialize for Names {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter())
    }
}

/// `sensor_msgs/JointState` with an empty `frame_id`, positions and velocities, and no
/// efforts: the reference and the tracking error.
#[derive(Clone, Debug, PartialEq)]
pub struct MonitorMsg {
    pub stamp: Time,
    pub name: Names,
    pub position: FixedSeq,
    pub velocity: FixedSeq,
}

impl MonitorMsg {
    pub fn new(name: Names) -> Self {
        let n = name.0.len();
        MonitorMsg {
            stamp: Time::default(),
            name,
            position: FixedSeq::zeros(n),
            velocity: FixedSeq::zeros(n),
        }
    }
}

impl Serialize for MonitorMsg {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        struct HeaderRef<'a>(&'a Time);
        impl Serialize for HeaderRef<'_> {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut st = s.serialize_struct("Header", 2)?;
                st.serialize_field("stamp", self.0)?;
                st.serialize_field("frame_id", "")?;
                st.end()
            }
        }
        let mut st = s.serialize_struct("JointState", 5)?;
        st.serialize_field("header", &HeaderRef(&self.stamp))?;
        st.serialize_field("name", &self.name)?;
        st.serialize_field("position", &self.position)?;
        st.serialize_field("velocity", &self.velocity)?;
        st.serialize_field("effort", &[] as &[f64])?;
        st.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::{Float64MultiArray, Header, JointState, to_cdr_le};

    #[test]
    fn command_bytes_equal_float64_multi_array() {
        for n in [0, 1, 2, 7, MAX_JOINTS] {
            let mut c = CommandMsg {
                data: FixedSeq::zeros(n),
            };
            for (i, v) in c.data.as_mut_slice().iter_mut().enumerate() {
                *v = -1.5 + i as f64 * 0.25;
            }
            let reference = Float64MultiArray::from_data(c.data.as_slice().to_vec());
            assert_eq!(
                to_cdr_le(&c).unwrap(),
                to_cdr_le(&reference).unwrap(),
                "n = {n}"
            );
        }
    }

    #[test]
    fn monitor_bytes_equal_joint_state() {
        let names: Vec<String> = vec!["joint1".into(), "a_longer_joint_name".into(), "j".into()];
        let mut m = MonitorMsg::new(Names(names.clone().into()));
        m.stamp = Time::from_nanos(1_234_567_890_123);
        m.position.as_mut_slice().copy_from_slice(&[0.1, -0.2, 0.3]);
        m.velocity.as_mut_slice().copy_from_slice(&[1.0, 2.0, -3.0]);
        let reference = JointState {
            header: Header::new(Time::from_nanos(1_234_567_890_123), ""),
            name: names,
            position: vec![0.1, -0.2, 0.3],
            velocity: vec![1.0, 2.0, -3.0],
            effort: vec![],
        };
        assert_eq!(to_cdr_le(&m).unwrap(), to_cdr_le(&reference).unwrap());
    }
}
