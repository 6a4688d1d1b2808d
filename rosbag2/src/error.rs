use std::path::PathBuf;

/// Why a bag cannot be read or written. Every variant names the file and says
/// what is wrong in terms a user can act on.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The path does not exist.
    #[error("{0}: no such file or directory")]
    NotFound(PathBuf),
    /// The path is neither a bag directory nor a `.mcap` / `.db3` file.
    #[error(
        "{0}: not a rosbag2 bag (expected a directory with metadata.yaml, or a .mcap or .db3 file)"
    )]
    NotABag(PathBuf),
    /// `metadata.yaml` cannot be parsed or lacks a required field.
    #[error("{path}: bad metadata.yaml: {reason}")]
    Metadata {
        /// The `metadata.yaml`.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A storage plugin other than `mcap` and `sqlite3`, or a compressed bag.
    #[error("{path}: {reason}")]
    Unsupported {
        /// The bag or file.
        path: PathBuf,
        /// What is not supported.
        reason: String,
    },
    /// A storage file named by the metadata is missing.
    #[error("{path}: storage file missing (named in metadata.yaml)")]
    MissingFile {
        /// The missing file.
        path: PathBuf,
    },
    /// The MCAP file cannot be parsed: truncated, or corrupted.
    #[error(
        "{path}: corrupt or truncated MCAP file after {messages_read} messages: {reason}{hint}",
        hint = if *truncated { " (the file ends early: was the recorder killed before it closed the bag?)" } else { "" }
    )]
    Mcap {
        /// The `.mcap` file.
        path: PathBuf,
        /// Messages read before the error.
        messages_read: u64,
        /// The file ends before its records do.
        truncated: bool,
        /// The parser's words.
        reason: String,
    },
    /// The sqlite3 database cannot be read: not a database, corrupted, or
    /// missing rosbag2's tables.
    #[error("{path}: unreadable sqlite3 bag after {messages_read} messages: {reason}")]
    Sqlite {
        /// The `.db3` file.
        path: PathBuf,
        /// Messages read before the error.
        messages_read: u64,
        /// SQLite's words.
        reason: String,
    },
    /// A message is stored under a topic the bag does not declare.
    #[error("{path}: message on undeclared channel/topic id {id}")]
    UnknownTopic {
        /// The storage file.
        path: PathBuf,
        /// The channel or topic id.
        id: i64,
    },
    /// Writing failed.
    #[error("{path}: cannot write bag: {reason}")]
    Write {
        /// The bag directory.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// Filesystem error.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

impl BagError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> BagError {
        BagError::Io {
            path: path.into(),
            source,
        }
    }
}
