//! Opening a bag and streaming its messages.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use mcap::McapError;
use mcap::read::{ChunkFlattener, MessageStream, Summary};
use mcap::records::Record;

use crate::BagError;
use crate::metadata::BagMetadata;
use crate::qos::{QosProfile, parse_profiles_str};

/// The storage plugin of a bag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Storage {
    /// `rosbag2_storage_mcap`: `.mcap` files.
    Mcap,
    /// `rosbag2_storage_default_plugins` sqlite3: `.db3` files.
    Sqlite3,
}

impl Storage {
    /// rosbag2's `storage_identifier`.
    pub fn identifier(self) -> &'static str {
        match self {
            Storage::Mcap => "mcap",
            Storage::Sqlite3 => "sqlite3",
        }
    }
}

/// A topic of a bag, from the storage files and `metadata.yaml` together.
#[derive(Clone, Debug, PartialEq)]
pub struct Topic {
    /// Topic name.
    pub name: String,
    /// Message type, e.g. `sensor_msgs/msg/JointState`.
    pub type_name: String,
    /// `cdr` for every ROS 2 bag.
    pub serialization_format: String,
    /// The recorded publishers' QoS.
    pub offered_qos: Vec<QosProfile>,
    /// RIHS01 hash, empty when the bag has none.
    pub type_hash: String,
    /// Message definition stored in the bag (`ros2msg` text), empty when none.
    pub definition: String,
    /// Messages the bag says it holds (metadata or storage index).
    pub message_count: u64,
}

/// One stored message, borrowed from the storage while it is visited.
#[derive(Clone, Copy, Debug)]
pub struct Message<'a> {
    /// Index of its topic in [`Bag::topics`].
    pub topic: usize,
    /// Receive time at the recorder [ns since the epoch] (rosbag2's `timestamp`).
    pub log_time_ns: u64,
    /// Serialized message (CDR with its 4-byte encapsulation header).
    pub data: &'a [u8],
}

/// An opened bag: its topics are known, messages are read on demand.
#[derive(Debug)]
pub struct Bag {
    path: PathBuf,
    storage: Storage,
    metadata: Option<BagMetadata>,
    files: Vec<PathBuf>,
    topics: Vec<Topic>,
}

/// An MCAP channel: topic, type, message encoding, schema data, channel metadata.
type ChannelInfo = (String, String, String, Vec<u8>, HashMap<String, String>);

const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";
const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

fn storage_of_file(path: &Path) -> Result<Storage, BagError> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("mcap") => return Ok(Storage::Mcap),
        Some("db3") => return Ok(Storage::Sqlite3),
        _ => {}
    }
    let mut head = [0u8; 16];
    let n = std::io::Read::read(
        &mut std::fs::File::open(path).map_err(|e| BagError::io(path, e))?,
        &mut head,
    )
    .map_err(|e| BagError::io(path, e))?;
    if head[..n].starts_with(MCAP_MAGIC) {
        Ok(Storage::Mcap)
    } else if head[..n].starts_with(SQLITE_MAGIC) {
        Ok(Storage::Sqlite3)
    } else {
        Err(BagError::NotABag(path.to_path_buf()))
    }
}

impl Bag {
    /// Opens a bag: a rosbag2 directory (with `metadata.yaml`, or without one
    /// when the recorder was killed: then its `.mcap`/`.db3` files are read
    /// directly), or a single `.mcap` or `.db3` file.
    pub fn open(path: impl AsRef<Path>) -> Result<Bag, BagError> {
        let path = path.as_ref();
        if !path.exists() {
            return Err(BagError::NotFound(path.to_path_buf()));
        }
        let (storage, metadata, files) = if path.is_dir() {
            let meta_path = path.join("metadata.yaml");
            if meta_path.exists() {
                let meta = BagMetadata::read(&meta_path)?;
                let storage = match meta.storage_identifier.as_str() {
                    "mcap" => Storage::Mcap,
                    "sqlite3" => Storage::Sqlite3,
                    other => {
                        return Err(BagError::Unsupported {
                            path: path.to_path_buf(),
                            reason: format!(
                                "storage `{other}` is not supported (only mcap and sqlite3)"
                            ),
                        });
                    }
                };
                if !meta.compression_mode.is_empty() {
                    return Err(BagError::Unsupported {
                        path: path.to_path_buf(),
                        reason: format!(
                            "compressed bag (compression_mode: {}, format: {}); decompress it first, e.g. `ros2 bag decompress`",
                            meta.compression_mode, meta.compression_format
                        ),
                    });
                }
                let files: Vec<PathBuf> = meta
                    .relative_file_paths
                    .iter()
                    .map(|f| path.join(f))
                    .collect();
                if let Some(missing) = files.iter().find(|f| !f.exists()) {
                    return Err(BagError::MissingFile {
                        path: missing.clone(),
                    });
                }
                (storage, Some(meta), files)
            } else {
                let mut files: Vec<PathBuf> = std::fs::read_dir(path)
                    .map_err(|e| BagError::io(path, e))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| {
                        matches!(p.extension().and_then(|e| e.to_str()), Some("mcap" | "db3"))
                    })
                    .collect();
                files.sort();
                let Some(first) = files.first() else {
                    return Err(BagError::NotABag(path.to_path_buf()));
                };
                let storage = storage_of_file(first)?;
                files.retain(|f| storage_of_file(f).ok() == Some(storage));
                (storage, None, files)
            }
        } else {
            (storage_of_file(path)?, None, vec![path.to_path_buf()])
        };
        let mut bag = Bag {
            path: path.to_path_buf(),
            storage,
            metadata,
            files,
            topics: Vec::new(),
        };
        bag.load_topics()?;
        Ok(bag)
    }

    /// The path the bag was opened from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Its storage plugin.
    pub fn storage(&self) -> Storage {
        self.storage
    }

    /// Its `metadata.yaml`, if it has one.
    pub fn metadata(&self) -> Option<&BagMetadata> {
        self.metadata.as_ref()
    }

    /// Its storage files, in order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Its topics.
    pub fn topics(&self) -> &[Topic] {
        &self.topics
    }

    /// Index and description of the topic `name`.
    pub fn topic(&self, name: &str) -> Option<(usize, &Topic)> {
        self.topics.iter().enumerate().find(|(_, t)| t.name == name)
    }

    fn topic_index(&mut self, name: &str, type_name: &str) -> usize {
        if let Some(i) = self
            .topics
            .iter()
            .position(|t| t.name == name && t.type_name == type_name)
        {
            return i;
        }
        self.topics.push(Topic {
            name: name.into(),
            type_name: type_name.into(),
            serialization_format: "cdr".into(),
            offered_qos: Vec::new(),
            type_hash: String::new(),
            definition: String::new(),
            message_count: 0,
        });
        self.topics.len() - 1
    }

    fn load_topics(&mut self) -> Result<(), BagError> {
        if let Some(meta) = self.metadata.clone() {
            for t in &meta.topics {
                let i = self.topic_index(&t.name, &t.type_name);
                let topic = &mut self.topics[i];
                topic.serialization_format = t.serialization_format.clone();
                topic.offered_qos = t.offered_qos.clone();
                topic.type_hash = t.type_hash.clone();
                topic.message_count = t.message_count;
            }
        }
        let files = self.files.clone();
        let from_metadata = self.metadata.is_some();
        for file in &files {
            match self.storage {
                Storage::Mcap => self.load_mcap_topics(file, from_metadata)?,
                Storage::Sqlite3 => self.load_sqlite_topics(file, from_metadata)?,
            }
        }
        Ok(())
    }

    fn load_mcap_topics(&mut self, file: &Path, from_metadata: bool) -> Result<(), BagError> {
        let buf = std::fs::read(file).map_err(|e| BagError::io(file, e))?;
        if !buf.starts_with(MCAP_MAGIC) {
            return Err(mcap_error(file, 0, McapError::BadMagic));
        }
        let mut channels: Vec<ChannelInfo> = Vec::new();
        match Summary::read(&buf) {
            Ok(Some(summary)) => {
                let mut ids: Vec<_> = summary.channels.keys().copied().collect();
                ids.sort_unstable();
                for id in ids {
                    let c = &summary.channels[&id];
                    let (ty, data) = c
                        .schema
                        .as_ref()
                        .map(|s| (s.name.clone(), s.data.to_vec()))
                        .unwrap_or_default();
                    channels.push((
                        c.topic.clone(),
                        ty,
                        c.message_encoding.clone(),
                        data,
                        c.metadata.clone().into_iter().collect(),
                    ));
                }
            }
            // No summary (the writer stopped before writing it): scan the records
            // up to the first damage; the message pass reports the damage.
            Ok(None) | Err(_) => {
                let mut schemas: HashMap<u16, (String, Vec<u8>)> = HashMap::new();
                let Ok(reader) = ChunkFlattener::new(&buf) else {
                    return Ok(());
                };
                for rec in reader {
                    match rec {
                        Ok(Record::Schema { header, data }) => {
                            schemas.insert(header.id, (header.name, data.to_vec()));
                        }
                        Ok(Record::Channel(c)) => {
                            let (ty, data) = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                            channels.push((
                                c.topic,
                                ty,
                                c.message_encoding,
                                data,
                                c.metadata.into_iter().collect(),
                            ));
                        }
                        Ok(_) => {}
                        Err(_) => break,
                    }
                }
            }
        }
        for (topic, ty, encoding, data, meta) in channels {
            let i = self.topic_index(&topic, &ty);
            let t = &mut self.topics[i];
            t.serialization_format = encoding;
            if t.definition.is_empty() {
                t.definition = String::from_utf8_lossy(&data).into_owned();
            }
            if !from_metadata && let Some(q) = meta.get("offered_qos_profiles") {
                t.offered_qos = parse_profiles_str(q).unwrap_or_default();
            }
            if t.type_hash.is_empty()
                && let Some(h) = meta.get("topic_type_hash")
            {
                t.type_hash = h.clone();
            }
        }
        Ok(())
    }

    fn load_sqlite_topics(&mut self, file: &Path, from_metadata: bool) -> Result<(), BagError> {
        let err = |e: rusqlite::Error| BagError::Sqlite {
            path: file.to_path_buf(),
            messages_read: 0,
            reason: e.to_string(),
        };
        let conn = open_sqlite(file)?;
        let has_table = |name: &str| -> Result<bool, BagError> {
            conn.query_row(
                "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = ?1",
                [name],
                |r| r.get::<_, i64>(0),
            )
            .map(|n| n > 0)
            .map_err(err)
        };
        if !has_table("topics")? || !has_table("messages")? {
            return Err(BagError::Sqlite {
                path: file.to_path_buf(),
                messages_read: 0,
                reason: "not a rosbag2 database (no `topics` and `messages` tables)".into(),
            });
        }
        let columns: Vec<String> = conn
            .prepare("PRAGMA table_info(topics)")
            .and_then(|mut s| {
                s.query_map([], |r| r.get::<_, String>(1))?
                    .collect::<Result<Vec<_>, _>>()
            })
            .map_err(err)?;
        let has = |c: &str| columns.iter().any(|x| x == c);
        let sql = format!(
            "SELECT topics.id, name, type, serialization_format, {}, {}, \
             (SELECT count(*) FROM messages WHERE messages.topic_id = topics.id) \
             FROM topics ORDER BY topics.id",
            if has("offered_qos_profiles") {
                "offered_qos_profiles"
            } else {
                "''"
            },
            if has("type_description_hash") {
                "type_description_hash"
            } else {
                "''"
            },
        );
        let rows: Vec<(i64, String, String, String, String, String, i64)> = conn
            .prepare(&sql)
            .and_then(|mut s| {
                s.query_map([], |r| {
                    Ok((
                        r.get(0)?,
                        r.get(1)?,
                        r.get(2)?,
                        r.get(3)?,
                        r.get(4)?,
                        r.get(5)?,
                        r.get(6)?,
                    ))
                })?
                .collect::<Result<Vec<_>, _>>()
            })
            .map_err(err)?;
        let mut definitions: HashMap<String, String> = HashMap::new();
        if has_table("message_definitions")? {
            let defs: Vec<(String, String)> = conn
                .prepare("SELECT topic_type, encoded_message_definition FROM message_definitions")
                .and_then(|mut s| {
                    s.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
                        .collect::<Result<Vec<_>, _>>()
                })
                .map_err(err)?;
            definitions.extend(defs);
        }
        for (_id, name, ty, fmt, qos, hash, count) in rows {
            let i = self.topic_index(&name, &ty);
            let t = &mut self.topics[i];
            t.serialization_format = fmt;
            if !from_metadata {
                t.offered_qos = parse_profiles_str(&qos).unwrap_or_default();
                t.message_count += count.max(0) as u64;
            }
            if t.type_hash.is_empty() {
                t.type_hash = hash;
            }
            if t.definition.is_empty() {
                t.definition = definitions.get(&ty).cloned().unwrap_or_default();
            }
        }
        Ok(())
    }

    /// Visits every message, file by file, in storage order (for sqlite3: by
    /// receive time). Returns the number of messages visited. On damage (a
    /// truncated or corrupted file) the messages before it have been visited
    /// and the error says how many.
    pub fn for_each_message(&self, mut visit: impl FnMut(Message<'_>)) -> Result<u64, BagError> {
        let mut count = 0u64;
        for file in &self.files {
            match self.storage {
                Storage::Mcap => self.mcap_messages(file, &mut count, &mut visit)?,
                Storage::Sqlite3 => self.sqlite_messages(file, &mut count, &mut visit)?,
            }
        }
        Ok(count)
    }

    fn mcap_messages(
        &self,
        file: &Path,
        count: &mut u64,
        visit: &mut impl FnMut(Message<'_>),
    ) -> Result<(), BagError> {
        let buf = std::fs::read(file).map_err(|e| BagError::io(file, e))?;
        let stream = MessageStream::new(&buf).map_err(|e| mcap_error(file, *count, e))?;
        let mut by_channel: HashMap<u16, usize> = HashMap::new();
        for m in stream {
            let m = m.map_err(|e| mcap_error(file, *count, e))?;
            let topic = match by_channel.get(&m.channel.id) {
                Some(&i) => i,
                None => {
                    let ty = m
                        .channel
                        .schema
                        .as_ref()
                        .map(|s| s.name.as_str())
                        .unwrap_or("");
                    let Some(i) = self
                        .topics
                        .iter()
                        .position(|t| t.name == m.channel.topic && t.type_name == ty)
                    else {
                        return Err(BagError::UnknownTopic {
                            path: file.to_path_buf(),
                            id: i64::from(m.channel.id),
                        });
                    };
                    by_channel.insert(m.channel.id, i);
                    i
                }
            };
            visit(Message {
                topic,
                log_time_ns: m.log_time,
                data: &m.data,
            });
            *count += 1;
        }
        Ok(())
    }

    fn sqlite_messages(
        &self,
        file: &Path,
        count: &mut u64,
        visit: &mut impl FnMut(Message<'_>),
    ) -> Result<(), BagError> {
        let conn = open_sqlite(file)?;
        let err = |e: rusqlite::Error, n: u64| BagError::Sqlite {
            path: file.to_path_buf(),
            messages_read: n,
            reason: e.to_string(),
        };
        let mut ids: HashMap<i64, usize> = HashMap::new();
        {
            let mut s = conn
                .prepare("SELECT id, name, type FROM topics")
                .map_err(|e| err(e, *count))?;
            let rows = s
                .query_map([], |r| {
                    Ok((
                        r.get::<_, i64>(0)?,
                        r.get::<_, String>(1)?,
                        r.get::<_, String>(2)?,
                    ))
                })
                .map_err(|e| err(e, *count))?;
            for row in rows {
                let (id, name, ty) = row.map_err(|e| err(e, *count))?;
                if let Some(i) = self
                    .topics
                    .iter()
                    .position(|t| t.name == name && t.type_name == ty)
                {
                    ids.insert(id, i);
                }
            }
        }
        let mut s = conn
            .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
            .map_err(|e| err(e, *count))?;
        let mut rows = s.query([]).map_err(|e| err(e, *count))?;
        loop {
            let row = match rows.next() {
                Ok(Some(row)) => row,
                Ok(None) => break,
                Err(e) => return Err(err(e, *count)),
            };
            let id: i64 = row.get(0).map_err(|e| err(e, *count))?;
            let ts: i64 = row.get(1).map_err(|e| err(e, *count))?;
            let data = row.get_ref(2).map_err(|e| err(e, *count))?;
            let data = data.as_blob().map_err(|e| {
                err(
                    rusqlite::Error::FromSqlConversionFailure(
                        2,
                        rusqlite::types::Type::Blob,
                        Box::new(e),
                    ),
                    *count,
                )
            })?;
            let Some(&topic) = ids.get(&id) else {
                return Err(BagError::UnknownTopic {
                    path: file.to_path_buf(),
                    id,
                });
            };
            visit(Message {
                topic,
                log_time_ns: ts.max(0) as u64,
                data,
            });
            *count += 1;
        }
        Ok(())
    }
}

fn open_sqlite(file: &Path) -> Result<rusqlite::Connection, BagError> {
    rusqlite::Connection::open_with_flags(
        file,
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| BagError::Sqlite {
        path: file.to_path_buf(),
        messages_read: 0,
        reason: e.to_string(),
    })
}

fn mcap_error(file: &Path, messages_read: u64, e: McapError) -> BagError {
    let truncated = matches!(
        e,
        McapError::UnexpectedEof | McapError::UnexpectedEoc | McapError::BadFooter
    ) || matches!(&e, McapError::Io(io) if io.kind() == std::io::ErrorKind::UnexpectedEof);
    BagError::Mcap {
        path: file.to_path_buf(),
        messages_read,
        truncated,
        reason: e.to_string(),
    }
}
