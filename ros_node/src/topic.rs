//! Creating publishers and subscriptions for the project's topics ([`msgs::topics`]) with
//! their declared QoS, under a (possibly remapped) name.

use msgs::topics::{Qos, Reliability, Topic};
use ros2_client::{Name, Node, Publisher, QosProfile, Subscription, qos};

/// Errors creating an endpoint.
#[derive(Debug, thiserror::Error)]
pub enum TopicError {
    #[error("invalid topic name '{name}': {reason}")]
    Name { name: String, reason: String },
    #[error("cannot create {what} on '{name}': {source}")]
    Create {
        what: &'static str,
        name: String,
        #[source]
        source: ros2_client::CreateError,
    },
}

fn profile(q: Qos, never_block: bool) -> QosProfile {
    let p = QosProfile::from(q);
    if never_block && q.reliability == Reliability::Reliable {
        // A control loop must not wait on DDS: a full send window is reported instead.
        p.reliability_reliable(qos::WhenFull::Fail)
    } else {
        p
    }
}

/// A publisher of `T` on `name` (the topic's name after remapping) with the topic's writer
/// QoS. `never_block`: a full reliable send window returns an error instead of waiting.
pub fn publisher<T: Topic>(
    node: &mut Node,
    name: &str,
    never_block: bool,
) -> Result<Publisher<T::Msg>, TopicError>
where
    T::Msg: ros2_client::Message + serde::Serialize,
{
    publisher_as::<T, T::Msg>(node, name, never_block)
}

/// A publisher on `T`'s topic (type name, writer QoS) of another Rust type `M` that
/// serializes to the same CDR bytes as `T::Msg`: a fixed-size form of the message, built
/// without allocating (`msgs::fixed`, where the bytes are tested equal).
pub fn publisher_as<T: Topic, M: msgs::fixed::SameBytesAs<T::Msg>>(
    node: &mut Node,
    name: &str,
    never_block: bool,
) -> Result<Publisher<M>, TopicError>
where
    T::Msg: ros2_client::Message + serde::Serialize,
{
    let n = Name::parse(name).map_err(|e| TopicError::Name {
        name: name.to_string(),
        reason: format!("{e:?}"),
    })?;
    let q = profile(T::WRITER_QOS, never_block);
    let create = |source| TopicError::Create {
        what: "publisher",
        name: name.to_string(),
        source,
    };
    let topic = node
        .create_topic(&n, msgs::ros2::message_type_name::<T::Msg>(), &q)
        .map_err(create)?;
    node.create_publisher::<M>(&topic, Some(q)).map_err(create)
}

/// A subscription to `T` on `name` with QoS `q` (normally `T::READER_QOS`).
pub fn subscription<T: Topic>(
    node: &mut Node,
    name: &str,
    q: Qos,
) -> Result<Subscription<T::Msg>, TopicError>
where
    T::Msg: ros2_client::Message + serde::de::DeserializeOwned + 'static,
{
    let n = Name::parse(name).map_err(|e| TopicError::Name {
        name: name.to_string(),
        reason: format!("{e:?}"),
    })?;
    let q = profile(q, false);
    let create = |source| TopicError::Create {
        what: "subscription",
        name: name.to_string(),
        source,
    };
    let topic = node
        .create_topic(&n, msgs::ros2::message_type_name::<T::Msg>(), &q)
        .map_err(create)?;
    node.create_subscription::<T::Msg>(&topic, Some(q))
        .map_err(create)
}
