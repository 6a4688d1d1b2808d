//! Writing a rosbag2 bag with MCAP storage, as the Python rosbags library's
//! `Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)` does: a
//! directory `<name>/` holding `<name>.mcap` (profile `ros2`, one `ros2msg`
//! schema per type, one `cdr` channel per topic with its offered QoS and type
//! hash in the channel metadata, uncompressed chunks with indexes and a
//! summary) and `metadata.yaml` version 9.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use msgs::Recorded;

use crate::BagError;
use crate::metadata::{BagMetadata, TopicMetadata};
use crate::qos::{QosProfile, profiles_to_string};

/// A topic added to a [`McapBagWriter`], typed by its message.
#[derive(Debug)]
pub struct TopicId<T> {
    index: usize,
    _t: PhantomData<fn(&T)>,
}

impl<T> Clone for TopicId<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for TopicId<T> {}

struct WrittenTopic {
    meta: TopicMetadata,
    channel: u16,
}

/// Writes one MCAP rosbag2 bag. Call [`McapBagWriter::finish`] at the end:
/// it writes the MCAP summary and `metadata.yaml`; a writer dropped without
/// it leaves a bag without them (readable by [`crate::Bag::open`] up to the
/// last complete chunk, as after a killed recorder).
pub struct McapBagWriter {
    dir: PathBuf,
    file_name: String,
    mcap: mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<&'static str, u16>,
    topics: Vec<WrittenTopic>,
    first_ns: u64,
    last_ns: u64,
    count: u64,
    custom_data: Vec<(String, String)>,
}

impl McapBagWriter {
    /// Creates the bag directory `dir` (which must not exist, like rosbags and
    /// `ros2 bag record`) and its `.mcap` file.
    pub fn create(dir: impl AsRef<Path>) -> Result<McapBagWriter, BagError> {
        let dir = dir.as_ref().to_path_buf();
        let werr = |reason: String| BagError::Write {
            path: dir.clone(),
            reason,
        };
        if dir.exists() {
            return Err(werr("exists already; a bag is never overwritten".into()));
        }
        let name = dir
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| werr("the bag path needs a UTF-8 final component".into()))?
            .to_string();
        std::fs::create_dir_all(&dir).map_err(|e| BagError::io(&dir, e))?;
        let file_name = format!("{name}.mcap");
        let path = dir.join(&file_name);
        let file = File::create_new(&path).map_err(|e| BagError::io(&path, e))?;
        let mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("farc rosbag2 ", env!("CARGO_PKG_VERSION")))
            .compression(None)
            .create(BufWriter::new(file))
            .map_err(|e| werr(e.to_string()))?;
        Ok(McapBagWriter {
            dir,
            file_name,
            mcap,
            schemas: BTreeMap::new(),
            topics: Vec::new(),
            first_ns: u64::MAX,
            last_ns: 0,
            count: 0,
            custom_data: Vec::new(),
        })
    }

    fn werr(&self, e: impl ToString) -> BagError {
        BagError::Write {
            path: self.dir.clone(),
            reason: e.to_string(),
        }
    }

    /// Adds the topic `name` carrying `T`, offered with `qos` (one profile per
    /// publisher; ours have one).
    pub fn add_topic<T: Recorded>(
        &mut self,
        name: &str,
        qos: &[QosProfile],
    ) -> Result<TopicId<T>, BagError> {
        if self.topics.iter().any(|t| t.meta.name == name) {
            return Err(self.werr(format!("topic {name} added twice")));
        }
        let schema = match self.schemas.get(T::TYPE_NAME) {
            Some(&id) => id,
            None => {
                let id = self
                    .mcap
                    .add_schema(T::TYPE_NAME, "ros2msg", T::DEFINITION.as_bytes())
                    .map_err(|e| self.werr(e))?;
                self.schemas.insert(T::TYPE_NAME, id);
                id
            }
        };
        let qos_text = profiles_to_string(qos);
        let metadata = BTreeMap::from([
            ("offered_qos_profiles".to_string(), qos_text),
            ("topic_type_hash".to_string(), T::TYPE_HASH.to_string()),
        ]);
        let channel = self
            .mcap
            .add_channel(schema, name, "cdr", &metadata)
            .map_err(|e| self.werr(e))?;
        self.topics.push(WrittenTopic {
            meta: TopicMetadata {
                name: name.into(),
                type_name: T::TYPE_NAME.into(),
                serialization_format: "cdr".into(),
                offered_qos: qos.to_vec(),
                type_hash: T::TYPE_HASH.into(),
                message_count: 0,
            },
            channel,
        });
        Ok(TopicId {
            index: self.topics.len() - 1,
            _t: PhantomData,
        })
    }

    /// Records a free key/value pair in `metadata.yaml`'s `custom_data`.
    pub fn set_custom_data(&mut self, key: &str, value: &str) {
        self.custom_data.retain(|(k, _)| k != key);
        self.custom_data.push((key.into(), value.into()));
    }

    /// Writes `msg` on `topic`, received at `log_time_ns`.
    pub fn write<T: Recorded>(
        &mut self,
        topic: TopicId<T>,
        log_time_ns: u64,
        msg: &T,
    ) -> Result<(), BagError> {
        let data = msgs::to_cdr_le(msg).map_err(|e| self.werr(e))?;
        self.write_raw(topic.index, log_time_ns, &data)
    }

    /// Writes an already serialized message (CDR with its encapsulation header) on
    /// `topic`, as a recorder forwarding what it received does. The bytes are not checked.
    pub fn write_serialized<T: Recorded>(
        &mut self,
        topic: TopicId<T>,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        self.write_raw(topic.index, log_time_ns, data)
    }

    fn write_raw(&mut self, index: usize, log_time_ns: u64, data: &[u8]) -> Result<(), BagError> {
        let t = &mut self.topics[index];
        let header = mcap::records::MessageHeader {
            channel_id: t.channel,
            sequence: t.meta.message_count as u32,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        t.meta.message_count += 1;
        self.count += 1;
        self.first_ns = self.first_ns.min(log_time_ns);
        self.last_ns = self.last_ns.max(log_time_ns);
        self.mcap
            .write_to_known_channel(&header, data)
            .map_err(|e| BagError::Write {
                path: self.dir.clone(),
                reason: e.to_string(),
            })
    }

    /// Closes the MCAP file and writes `metadata.yaml`; returns the metadata.
    pub fn finish(mut self) -> Result<BagMetadata, BagError> {
        self.mcap.finish().map_err(|e| self.werr(e))?;
        let start = if self.count == 0 { 0 } else { self.first_ns };
        let meta = BagMetadata {
            version: 9,
            storage_identifier: "mcap".into(),
            relative_file_paths: vec![self.file_name.clone()],
            starting_time_ns: start as i64,
            duration_ns: self.last_ns.saturating_sub(start) as i64,
            message_count: self.count,
            topics: self.topics.iter().map(|t| t.meta.clone()).collect(),
            compression_format: String::new(),
            compression_mode: String::new(),
            custom_data: std::mem::take(&mut self.custom_data),
            ros_distro: "kilted".into(),
        };
        let path = self.dir.join("metadata.yaml");
        std::fs::write(&path, meta.to_yaml_string()).map_err(|e| BagError::io(&path, e))?;
        Ok(meta)
    }
}
