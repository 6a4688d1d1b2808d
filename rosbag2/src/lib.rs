//! rosbag2 bags without ROS: read what `ros2 bag record` or the Python
//! `rosbags` library wrote (MCAP or sqlite3 storage, metadata versions 4–9),
//! and write MCAP bags that both read back.
//!
//! * [`Bag::open`] takes a bag directory, or one `.mcap`/`.db3` file, lists
//!   its [`Topic`]s (type, RIHS01 hash, message definition, offered QoS,
//!   count), and [`Bag::for_each_message`] streams the serialized messages
//!   with their receive times. Decode them with `msgs::from_cdr`.
//! * [`McapBagWriter`] writes a bag of [`msgs::Recorded`] messages with the
//!   definitions and type hashes rosbags computes.
//! * Every failure is a [`BagError`] naming the file and what is wrong: a
//!   missing or unparsable `metadata.yaml`, a missing storage file, an
//!   unsupported storage or compression, a truncated or corrupted file.
//!
//! Not supported: compressed bags (`compression_mode` file or message) and
//! storage plugins other than mcap and sqlite3.

mod error;
pub mod metadata;
pub mod qos;
mod reader;
mod writer;

pub use error::BagError;
pub use metadata::{BagMetadata, TopicMetadata};
pub use qos::{QosProfile, QosTime};
pub use reader::{Bag, Message, Storage, Topic};
pub use writer::{McapBagWriter, TopicId};
