//! Errors of bag writing and reading; each names the file, topic or type that was wrong.

use std::path::PathBuf;

/// What went wrong with a bag, naming the file, topic, type or value involved.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The file could not be created, read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The MCAP library refused a record.
    #[error("{path}: MCAP error: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    /// The file does not start with the MCAP magic.
    #[error("{path}: not an MCAP file (bad magic bytes at the start)")]
    NotMcap { path: PathBuf },
    /// The MCAP header's profile is not `ros2`, so this is not a rosbag2 bag.
    #[error("{path}: MCAP profile is {profile:?}, expected \"ros2\" (not a rosbag2 bag)")]
    NotRos2 { path: PathBuf, profile: String },
    /// The file has no footer: its recorder stopped before `finish()` (killed, crashed, disk full).
    #[error(
        "{path}: the bag is unfinished ({size} bytes, no MCAP footer/summary): its recorder was \
         stopped before finishing the file (process killed?); BagReader::recover (or `zsel_play repair \
         BAG OUT`) reads the complete messages it holds"
    )]
    Unfinished { path: PathBuf, size: u64 },
    /// A record inside the file is malformed.
    #[error("{path}: corrupt bag at byte {offset}: {what}")]
    Corrupt {
        path: PathBuf,
        offset: u64,
        what: String,
    },
    /// A topic was written with a different type than its first message.
    #[error("topic {topic:?} already carries {existing}, cannot write {requested} on it")]
    TopicTypeConflict {
        topic: String,
        existing: String,
        requested: String,
    },
    /// A message was decoded as a type other than the one recorded on its topic.
    #[error("topic {topic:?} carries {recorded}, cannot decode it as {requested}")]
    TypeMismatch {
        topic: String,
        recorded: String,
        requested: String,
    },
    /// A message's CDR bytes did not decode as its type.
    #[error("topic {topic:?}: cannot decode {type_name} from {len} CDR bytes: {reason}")]
    Decode {
        topic: String,
        type_name: String,
        len: usize,
        reason: String,
    },
    /// A message did not serialize to CDR.
    #[error("topic {topic:?}: cannot encode {type_name} as CDR: {reason}")]
    Encode {
        topic: String,
        type_name: String,
        reason: String,
    },
    /// A message type's name or definition is unusable in a rosbag2 schema.
    #[error("message type {type_name:?}: {reason}")]
    BadSchema { type_name: String, reason: String },
    /// The channel metadata `offered_qos_profiles` did not parse.
    #[error("topic {topic:?}: bad offered_qos_profiles: {reason}")]
    BadQos { topic: String, reason: String },
    /// The writer was already finished (e.g. by a shutdown signal).
    #[error("{path}: the bag is already finished; no more messages can be written")]
    Finished { path: PathBuf },
}

impl BagError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        BagError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn mcap(path: &std::path::Path, source: mcap::McapError) -> Self {
        BagError::Mcap {
            path: path.to_path_buf(),
            source,
        }
    }
}
