//! Allocation-free, fixed-capacity forms of messages a real-time loop publishes every
//! period.
//!
//! ros2-client's `Publisher::publish` takes the message by value. Publishing a
//! [`Float64MultiArray`] or a [`JointState`] every period would therefore build `Vec`s, and
//! clone the joint names, every period. The types here hold their numbers in fixed arrays
//! of capacity `N`, and the names behind an `Arc`. They are `Clone` without allocating.
//! They are serialize-only, and they serialize to exactly the CDR bytes of the message they
//! stand for (tests below). That link is the trait [`SameBytesAs`], so a publisher of a
//! fixed form keeps the real message's ROS type name and topic.

use std::sync::Arc;

use serde::ser::{Serialize, SerializeStruct, Serializer};

use crate::{Float64MultiArray, JointState, RosMessage, Time};

/// `Self` serializes to the same CDR bytes as the message `M`, so it can be published on an
/// `M` topic under `M`'s type name. Implement it only with a test that compares the bytes.
pub trait SameBytesAs<M: RosMessage>: Serialize {}

/// Every message is its own wire form.
impl<M: RosMessage> SameBytesAs<M> for M {}

/// Up to `N` doubles, serialized as a CDR sequence (`float64[]`: a `u32` length, then the
/// elements).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FixedSeq<const N: usize> {
    len: usize,
    buf: [f64; N],
}

impl<const N: usize> FixedSeq<N> {
    /// `len` zeros; panics if `len > N` (callers check their sizes at configuration).
    pub fn zeros(len: usize) -> Self {
        assert!(len <= N, "at most {N} elements");
        FixedSeq { len, buf: [0.0; N] }
    }

    /// The elements, for writing in place.
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.buf[..self.len]
    }

    /// The elements.
    pub fn as_slice(&self) -> &[f64] {
        &self.buf[..self.len]
    }
}

impl<const N: usize> Serialize for FixedSeq<N> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.as_slice())
    }
}

/// [`Float64MultiArray`] with an empty layout (`dim = []`, `data_offset = 0`), as
/// [`Float64MultiArray::from_data`] builds it: e.g. ros2_control's `/<controller>/commands`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Float64MultiArrayFixed<const N: usize> {
    /// The array's data.
    pub data: FixedSeq<N>,
}

impl<const N: usize> Float64MultiArrayFixed<N> {
    /// `len` zeros.
    pub fn zeros(len: usize) -> Self {
        Float64MultiArrayFixed {
            data: FixedSeq::zeros(len),
        }
    }
}

impl<const N: usize> Serialize for Float64MultiArrayFixed<N> {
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

impl<const N: usize> SameBytesAs<Float64MultiArray> for Float64MultiArrayFixed<N> {}

/// Joint names shared by every message (cloning is a reference-count increment).
#[derive(Clone, Debug, PartialEq)]
pub struct SharedNames(pub Arc<[String]>);

impl Serialize for SharedNames {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter())
    }
}

/// [`JointState`] with an empty `frame_id`, positions and velocities, and no efforts.
#[derive(Clone, Debug, PartialEq)]
pub struct JointStateFixed<const N: usize> {
    /// `header.stamp`.
    pub stamp: Time,
    /// `name`, one per joint.
    pub name: SharedNames,
    /// `position`, one per joint.
    pub position: FixedSeq<N>,
    /// `velocity`, one per joint.
    pub velocity: FixedSeq<N>,
}

impl<const N: usize> JointStateFixed<N> {
    /// Zero positions and velocities for `name`'s joints, stamp 0.
    pub fn new(name: SharedNames) -> Self {
        let n = name.0.len();
        JointStateFixed {
            stamp: Time::default(),
            name,
            position: FixedSeq::zeros(n),
            velocity: FixedSeq::zeros(n),
        }
    }
}

impl<const N: usize> Serialize for JointStateFixed<N> {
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

impl<const N: usize> SameBytesAs<JointState> for JointStateFixed<N> {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Header, to_cdr_le};

    #[test]
    fn float64_multi_array_bytes_are_the_messages() {
        for n in [0, 1, 2, 7, 16] {
            let mut c = Float64MultiArrayFixed::<16>::zeros(n);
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
    fn joint_state_bytes_are_the_messages() {
        let names: Vec<String> = vec!["joint1".into(), "a_longer_joint_name".into(), "j".into()];
        let mut m = JointStateFixed::<4>::new(SharedNames(names.clone().into()));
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

    #[test]
    #[should_panic(expected = "at most 2 elements")]
    fn more_than_the_capacity_is_refused() {
        let _ = FixedSeq::<2>::zeros(3);
    }
}
