//! Creating publishers and subscriptions for the project's topics ([`msgs::topics`]) with
//! their declared QoS, under a (possibly remapped) name.

use msgs::topics::{Qos, Reliability, Topic};
use ros2_client::{Name, Node, Publisher, QosProfile, Subscription, qos};

use ros_conventions::writes::{WriteFailure, WriteFailures};

/// Why `Publisher::publish` failed, as counted in diagnostics.
pub fn failure_reason<D>(e: &ros2_client::WriteError<D>) -> WriteFailure {
    use ros2_client::WriteError as E;
    match e {
        E::WouldBlock { .. } => WriteFailure::WouldBlock,
        E::Serialization { .. } => WriteFailure::Serialization,
        E::Poisoned { .. } => WriteFailure::Poisoned,
        E::Io(_) => WriteFailure::Io,
        E::Internal { .. } => WriteFailure::Internal,
        E::Middleware { .. } => WriteFailure::Middleware,
    }
}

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

/// A publisher that counts every failed write by reason ([`WriteFailures`]) and logs the
/// first of each second as a warning; nothing published is lost uncounted. Publishing
/// allocates nothing here beyond what the DDS write does.
pub struct CountedPublisher<M: serde::Serialize> {
    publisher: Publisher<M>,
    topic: String,
    failures: WriteFailures,
    log: ros_conventions::joints::Throttle,
}

impl<M: serde::Serialize> CountedPublisher<M> {
    /// Wraps `publisher`, which writes to `topic` (the name after remapping).
    pub fn new(publisher: Publisher<M>, topic: &str) -> Self {
        CountedPublisher {
            publisher,
            topic: topic.to_string(),
            failures: WriteFailures::default(),
            log: ros_conventions::joints::Throttle::new(std::time::Duration::from_secs(1)),
        }
    }

    /// Writes `msg`; on failure counts it and returns false.
    pub fn publish(&mut self, msg: M) -> bool {
        match self.publisher.publish(msg) {
            Ok(()) => true,
            Err(e) => {
                self.failures.add(failure_reason(&e));
                if let Some(s) = self.log.ready(std::time::Instant::now()) {
                    log::warn!("write to {} failed: {e} ({s} more suppressed)", self.topic);
                }
                false
            }
        }
    }

    /// The topic written (after remapping).
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Failed writes so far.
    pub fn failures(&self) -> WriteFailures {
        self.failures
    }
}

/// [`publisher`], counted.
pub fn counted_publisher<T: Topic>(
    node: &mut Node,
    name: &str,
    never_block: bool,
) -> Result<CountedPublisher<T::Msg>, TopicError>
where
    T::Msg: ros2_client::Message + serde::Serialize,
{
    Ok(CountedPublisher::new(
        publisher::<T>(node, name, never_block)?,
        name,
    ))
}

/// [`publisher_as`], counted.
pub fn counted_publisher_as<T: Topic, M: msgs::fixed::SameBytesAs<T::Msg>>(
    node: &mut Node,
    name: &str,
    never_block: bool,
) -> Result<CountedPublisher<M>, TopicError>
where
    T::Msg: ros2_client::Message + serde::Serialize,
{
    Ok(CountedPublisher::new(
        publisher_as::<T, M>(node, name, never_block)?,
        name,
    ))
}
