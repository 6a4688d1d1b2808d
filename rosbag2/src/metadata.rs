//! `metadata.yaml`, rosbag2's description of a bag: storage, files, time
//! range and the topics with their types, QoS and counts. Reads versions 4–9
//! (`ros2 bag record` of Humble to Kilted, rosbags 0.9–0.11); writes version 9.

use std::path::Path;

use yaml_rust2::yaml::Hash;
use yaml_rust2::{Yaml, YamlEmitter, YamlLoader};

use crate::BagError;
use crate::qos::{QosProfile, parse_profiles};

/// One topic as `topics_with_message_count` lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicMetadata {
    /// Topic name, e.g. `/joint_states`.
    pub name: String,
    /// Message type, e.g. `sensor_msgs/msg/JointState`.
    pub type_name: String,
    /// `cdr` for every ROS 2 bag.
    pub serialization_format: String,
    /// The publishers' QoS, as recorded.
    pub offered_qos: Vec<QosProfile>,
    /// RIHS01 hash (version 8 and later), empty when absent.
    pub type_hash: String,
    /// Messages recorded on the topic.
    pub message_count: u64,
}

/// The whole of `metadata.yaml`.
#[derive(Clone, Debug, PartialEq)]
pub struct BagMetadata {
    /// rosbag2 metadata version.
    pub version: u32,
    /// `mcap` or `sqlite3`.
    pub storage_identifier: String,
    /// Storage files, relative to the bag directory, in order.
    pub relative_file_paths: Vec<String>,
    /// First message's receive time [ns since the epoch].
    pub starting_time_ns: i64,
    /// Last minus first receive time \[ns\].
    pub duration_ns: i64,
    /// All messages.
    pub message_count: u64,
    /// The topics.
    pub topics: Vec<TopicMetadata>,
    /// `""` when not compressed.
    pub compression_format: String,
    /// `""`, `file` or `message`.
    pub compression_mode: String,
    /// Free key/value pairs (rosbag2's `custom_data`).
    pub custom_data: Vec<(String, String)>,
    /// Who wrote the bag (`kilted`, `rosbags`, …).
    pub ros_distro: String,
}

fn s(y: &Yaml) -> Option<String> {
    match y {
        Yaml::String(v) => Some(v.clone()),
        Yaml::Integer(i) => Some(i.to_string()),
        Yaml::Real(r) => Some(r.clone()),
        Yaml::Boolean(b) => Some(b.to_string()),
        _ => None,
    }
}

impl BagMetadata {
    /// Reads and parses `path` (a `metadata.yaml`).
    pub fn read(path: &Path) -> Result<BagMetadata, BagError> {
        let text = std::fs::read_to_string(path).map_err(|e| BagError::io(path, e))?;
        BagMetadata::parse(&text).map_err(|reason| BagError::Metadata {
            path: path.to_path_buf(),
            reason,
        })
    }

    /// Parses the text of a `metadata.yaml`.
    pub fn parse(text: &str) -> Result<BagMetadata, String> {
        let docs = YamlLoader::load_from_str(text).map_err(|e| format!("not YAML: {e}"))?;
        let doc = docs.first().ok_or("empty file")?;
        let info = &doc["rosbag2_bagfile_information"];
        if info.is_badvalue() {
            return Err("no `rosbag2_bagfile_information` map".into());
        }
        let version = info["version"].as_i64().ok_or("no `version`")?;
        let storage_identifier = s(&info["storage_identifier"]).ok_or("no `storage_identifier`")?;
        let relative_file_paths = info["relative_file_paths"]
            .as_vec()
            .ok_or("no `relative_file_paths` list")?
            .iter()
            .map(|p| s(p).ok_or_else(|| format!("bad file path {p:?}")))
            .collect::<Result<Vec<_>, _>>()?;
        let mut topics = Vec::new();
        if let Some(list) = info["topics_with_message_count"].as_vec() {
            for (i, t) in list.iter().enumerate() {
                let m = &t["topic_metadata"];
                let name = s(&m["name"]).ok_or_else(|| format!("topic {i}: no name"))?;
                let type_name = s(&m["type"]).ok_or_else(|| format!("topic {name}: no type"))?;
                let offered_qos = parse_profiles(&m["offered_qos_profiles"])
                    .map_err(|e| format!("topic {name}: {e}"))?;
                topics.push(TopicMetadata {
                    serialization_format: s(&m["serialization_format"])
                        .unwrap_or_else(|| "cdr".into()),
                    type_hash: s(&m["type_description_hash"]).unwrap_or_default(),
                    message_count: t["message_count"].as_i64().unwrap_or(0).max(0) as u64,
                    offered_qos,
                    name,
                    type_name,
                });
            }
        }
        let custom_data = match &info["custom_data"] {
            Yaml::Hash(h) => h
                .iter()
                .filter_map(|(k, v)| Some((s(k)?, s(v).unwrap_or_default())))
                .collect(),
            _ => Vec::new(),
        };
        Ok(BagMetadata {
            version: u32::try_from(version).map_err(|_| format!("bad version {version}"))?,
            storage_identifier,
            relative_file_paths,
            starting_time_ns: info["starting_time"]["nanoseconds_since_epoch"]
                .as_i64()
                .unwrap_or(0),
            duration_ns: info["duration"]["nanoseconds"].as_i64().unwrap_or(0),
            message_count: info["message_count"].as_i64().unwrap_or(0).max(0) as u64,
            topics,
            compression_format: s(&info["compression_format"]).unwrap_or_default(),
            compression_mode: s(&info["compression_mode"]).unwrap_or_default(),
            custom_data,
            ros_distro: s(&info["ros_distro"]).unwrap_or_default(),
        })
    }

    /// The text of this metadata as version 9 `metadata.yaml`.
    pub fn to_yaml_string(&self) -> String {
        let key = |k: &str| Yaml::String(k.into());
        let map = |pairs: Vec<(&str, Yaml)>| {
            let mut h = Hash::new();
            for (k, v) in pairs {
                h.insert(key(k), v);
            }
            Yaml::Hash(h)
        };
        let ns = |k: &str, v: i64| map(vec![(k, Yaml::Integer(v))]);
        let topics = self
            .topics
            .iter()
            .map(|t| {
                map(vec![
                    (
                        "topic_metadata",
                        map(vec![
                            ("name", Yaml::String(t.name.clone())),
                            ("type", Yaml::String(t.type_name.clone())),
                            (
                                "serialization_format",
                                Yaml::String(t.serialization_format.clone()),
                            ),
                            (
                                "offered_qos_profiles",
                                Yaml::Array(
                                    t.offered_qos.iter().map(QosProfile::to_yaml).collect(),
                                ),
                            ),
                            ("type_description_hash", Yaml::String(t.type_hash.clone())),
                        ]),
                    ),
                    ("message_count", Yaml::Integer(t.message_count as i64)),
                ])
            })
            .collect();
        let files = self
            .relative_file_paths
            .iter()
            .map(|p| {
                map(vec![
                    ("path", Yaml::String(p.clone())),
                    (
                        "starting_time",
                        ns("nanoseconds_since_epoch", self.starting_time_ns),
                    ),
                    ("duration", ns("nanoseconds", self.duration_ns)),
                    ("message_count", Yaml::Integer(self.message_count as i64)),
                ])
            })
            .collect();
        let custom = if self.custom_data.is_empty() {
            Yaml::Null
        } else {
            let mut h = Hash::new();
            for (k, v) in &self.custom_data {
                h.insert(key(k), Yaml::String(v.clone()));
            }
            Yaml::Hash(h)
        };
        let info = map(vec![
            ("version", Yaml::Integer(i64::from(self.version))),
            (
                "storage_identifier",
                Yaml::String(self.storage_identifier.clone()),
            ),
            (
                "relative_file_paths",
                Yaml::Array(
                    self.relative_file_paths
                        .iter()
                        .map(|p| Yaml::String(p.clone()))
                        .collect(),
                ),
            ),
            ("duration", ns("nanoseconds", self.duration_ns)),
            (
                "starting_time",
                ns("nanoseconds_since_epoch", self.starting_time_ns),
            ),
            ("message_count", Yaml::Integer(self.message_count as i64)),
            ("topics_with_message_count", Yaml::Array(topics)),
            (
                "compression_format",
                Yaml::String(self.compression_format.clone()),
            ),
            (
                "compression_mode",
                Yaml::String(self.compression_mode.clone()),
            ),
            ("files", Yaml::Array(files)),
            ("custom_data", custom),
            ("ros_distro", Yaml::String(self.ros_distro.clone())),
        ]);
        let mut out = emit(&map(vec![("rosbag2_bagfile_information", info)]));
        out.push('\n');
        out
    }
}

/// YAML text of `y` (block style, no `---` line).
pub(crate) fn emit(y: &Yaml) -> String {
    let mut out = String::new();
    YamlEmitter::new(&mut out)
        .dump(y)
        .expect("writing YAML into a String cannot fail");
    out.strip_prefix("---\n")
        .or_else(|| out.strip_prefix("---"))
        .unwrap_or(&out)
        .to_string()
}
