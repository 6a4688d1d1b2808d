//! Glue to ros2-client (cargo feature `ros2`): `Message` for every type,
//! type and topic names in ros2-client's checked types, and our [`Qos`] as
//! ros2-client's `QosProfile` or RustDDS's `QosPolicies`.
//!
//! ```no_run
//! # fn demo(node: &mut ros2_client::Node) -> Result<(), Box<dyn std::error::Error>> {
//! use msgs::topics::{JointStatesTopic, Topic};
//! let topic = node.create_topic(
//!     &msgs::ros2::topic_name::<JointStatesTopic>()?,
//!     msgs::ros2::message_type_name::<msgs::JointState>(),
//!     &JointStatesTopic::WRITER_QOS.into(),
//! )?;
//! let publisher = node.create_publisher::<msgs::JointState>(
//!     &topic,
//!     Some(JointStatesTopic::WRITER_QOS.into()),
//! )?;
//! # Ok(()) }
//! ```

use ros2_client::ros2::{QosPolicies, QosPolicyBuilder, policy};
use ros2_client::{MessageTypeName, Name, QosProfile, qos};

use crate::RosMessage;
use crate::topics::{Durability, Qos, Reliability, Topic};

macro_rules! impl_message {
    ($ty:ty) => {
        impl ros2_client::Message for $ty {}
    };
}
crate::for_each_message!(impl_message);

/// ros2-client's name of the ROS type of `M`.
pub fn message_type_name<M: RosMessage>() -> MessageTypeName {
    MessageTypeName::new(M::PACKAGE, M::NAME)
}

/// ros2-client's checked form of the topic name of `T`.
///
/// Errors only if a name in [`crate::topics`] were malformed (a unit test
/// parses them all).
pub fn topic_name<T: Topic>() -> Result<Name, ros2_client::names::NameError> {
    Name::parse(T::NAME)
}

impl From<Qos> for QosProfile {
    /// Keep-last `depth`, our reliability and durability, everything else at
    /// ros2-client's defaults. A reliable profile uses ros2-client's default
    /// behaviour when the send window is full (wait up to 100 ms); set
    /// `.reliability_reliable(qos::WhenFull::Fail)` on the result for a loop
    /// that must never block.
    fn from(q: Qos) -> QosProfile {
        let base = QosProfile::subscription_default();
        let base = match q.reliability {
            Reliability::BestEffort => base.reliability_best_effort(),
            Reliability::Reliable => base.reliability_reliable(qos::WhenFull::DEFAULT),
        };
        base.durability(match q.durability {
            Durability::Volatile => qos::Durability::Volatile,
            Durability::TransientLocal => qos::Durability::TransientLocal,
        })
        .history(qos::History::KeepLast { depth: q.depth })
    }
}

impl From<Qos> for QosPolicies {
    /// The same profile for RustDDS directly (e.g. a raw DDS reader in a
    /// test): reliability, durability and keep-last history only.
    fn from(q: Qos) -> QosPolicies {
        QosPolicyBuilder::new()
            .reliability(match q.reliability {
                Reliability::BestEffort => policy::Reliability::BestEffort,
                Reliability::Reliable => policy::Reliability::Reliable {
                    max_blocking_time: ros2_client::ros2::Duration::from_millis(100),
                },
            })
            .durability(match q.durability {
                Durability::Volatile => policy::Durability::Volatile,
                Durability::TransientLocal => policy::Durability::TransientLocal,
            })
            .history(policy::History::KeepLast {
                depth: i32::try_from(q.depth).unwrap_or(i32::MAX),
            })
            .build()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topics::{
        BaseOdometryTopic, ClockTopic, DiagnosticsTopic, EffortCommandsTopic, EndEffectorTopic,
        JointStatesTopic, LATEST_READER, RELIABLE_WRITER, ReferenceTopic, TrackingErrorTopic,
    };

    #[test]
    fn every_topic_name_parses() {
        fn check<T: Topic>() {
            let name = topic_name::<T>().unwrap_or_else(|e| panic!("{}: {e:?}", T::NAME));
            assert!(name.is_absolute(), "{}", T::NAME);
            assert_eq!(name.to_string(), T::NAME);
        }
        check::<JointStatesTopic>();
        check::<EffortCommandsTopic>();
        check::<ReferenceTopic>();
        check::<TrackingErrorTopic>();
        check::<DiagnosticsTopic>();
        check::<ClockTopic>();
        check::<BaseOdometryTopic>();
        check::<EndEffectorTopic>();
    }

    #[test]
    fn type_names_reach_ros2_client() {
        let t = message_type_name::<crate::JointState>();
        assert_eq!(
            (t.package_name(), t.type_name()),
            ("sensor_msgs", "JointState")
        );
        assert_eq!(t.dds_msg_type(), "sensor_msgs::msg::dds_::JointState_");
    }

    #[test]
    fn qos_converts() {
        let w: QosProfile = RELIABLE_WRITER.into();
        assert!(matches!(w.reliability, qos::Reliability::Reliable { .. }));
        assert_eq!(w.durability, qos::Durability::Volatile);
        assert_eq!(w.history, qos::History::KeepLast { depth: 10 });

        let r: QosProfile = LATEST_READER.into();
        assert_eq!(r.reliability, qos::Reliability::BestEffort);
        assert_eq!(r.history, qos::History::KeepLast { depth: 1 });

        let p: QosPolicies = LATEST_READER.into();
        assert_eq!(p.reliability(), Some(policy::Reliability::BestEffort));
        assert_eq!(p.history(), Some(policy::History::KeepLast { depth: 1 }));
        assert_eq!(p.durability(), Some(policy::Durability::Volatile));
        // Both routes give RustDDS the same reliability/durability/history.
        let via_profile: QosPolicies = QosProfile::from(RELIABLE_WRITER).into();
        let direct: QosPolicies = RELIABLE_WRITER.into();
        assert_eq!(via_profile.reliability(), direct.reliability());
        assert_eq!(via_profile.durability(), direct.durability());
        assert_eq!(via_profile.history(), direct.history());
    }
}
