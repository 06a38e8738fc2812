//! Reading a finished rosbag2 MCAP bag: its topics (type, definition, offered QoS, counts)
//! from the summary, and its messages streamed in file order as raw CDR or decoded types.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use zsel_msgs::RosMessage;

use super::cdr::decode_cdr;
use super::recover;
use super::{BagError, Qos};

/// Bytes of the footer record (opcode, length, summary start, summary offset start, CRC) and
/// the closing magic.
const FOOTER_AND_MAGIC_LEN: u64 = 1 + 8 + 8 + 8 + 4 + 8;

/// One topic of a bag.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicInfo {
    /// Topic name as recorded (`camera/image_raw`, `/robot/camera/image_raw`).
    pub name: String,
    /// `package/msg/Name`.
    pub type_name: String,
    /// Schema encoding (`ros2msg` or `ros2idl`).
    pub schema_encoding: String,
    /// The schema text (full `.msg` with dependencies).
    pub definition: String,
    /// Message encoding (`cdr`).
    pub message_encoding: String,
    /// QoS each recorded publisher offered (channel metadata `offered_qos_profiles`).
    pub offered_qos: Vec<Qos>,
    /// Messages on this topic.
    pub message_count: u64,
}

/// One recorded message: where and when, and its CDR bytes (with encapsulation header).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BagMessage {
    /// Topic name.
    pub topic: Arc<str>,
    /// `package/msg/Name` of the topic.
    pub type_name: Arc<str>,
    /// When it was recorded (ns since the epoch): the time playback follows.
    pub log_time_ns: u64,
    /// When it was published (ns), as the recorder saw it.
    pub publish_time_ns: u64,
    /// Per-channel sequence number.
    pub sequence: u32,
    /// CDR bytes with the 4-byte encapsulation header.
    pub data: Vec<u8>,
}

impl BagMessage {
    /// Decodes the message as `M`; the recorded type must be `M`'s.
    pub fn decode<M: RosMessage>(&self) -> Result<M, BagError> {
        if &*self.type_name != M::TYPE_NAME {
            return Err(BagError::TypeMismatch {
                topic: self.topic.to_string(),
                recorded: self.type_name.to_string(),
                requested: M::TYPE_NAME.to_string(),
            });
        }
        decode_cdr(&self.data).map_err(|reason| BagError::Decode {
            topic: self.topic.to_string(),
            type_name: M::TYPE_NAME.to_string(),
            len: self.data.len(),
            reason,
        })
    }
}

/// A finished bag opened for reading.
#[derive(Debug)]
pub struct BagReader {
    path: PathBuf,
    topics: Vec<TopicInfo>,
    message_count: u64,
    time_range: Option<(u64, u64)>,
}

impl BagReader {
    /// Opens a finished bag. A bag without footer (recorder killed) gives
    /// [`BagError::Unfinished`]; read it with [`BagReader::recover`].
    pub fn open(path: impl AsRef<Path>) -> Result<BagReader, BagError> {
        let path = path.as_ref().to_path_buf();
        let mut file = File::open(&path).map_err(|e| BagError::io(&path, e))?;
        let size = file.metadata().map_err(|e| BagError::io(&path, e))?.len();
        let mut head = vec![0u8; (size.min(4096)) as usize];
        file.read_exact(&mut head)
            .map_err(|e| BagError::io(&path, e))?;
        recover::check_header(&path, &head)?;

        if size < 8 + FOOTER_AND_MAGIC_LEN {
            return Err(BagError::Unfinished { path, size });
        }
        let mut tail = [0u8; FOOTER_AND_MAGIC_LEN as usize];
        file.seek(SeekFrom::Start(size - FOOTER_AND_MAGIC_LEN))
            .map_err(|e| BagError::io(&path, e))?;
        file.read_exact(&mut tail)
            .map_err(|e| BagError::io(&path, e))?;
        if &tail[29..] != mcap::MAGIC || tail[0] != 0x02 {
            return Err(BagError::Unfinished { path, size });
        }
        let summary_start = u64::from_le_bytes(tail[9..17].try_into().expect("8 bytes"));
        let footer_start = size - FOOTER_AND_MAGIC_LEN;

        let mut index = recover::Index::default();
        if summary_start == 0 {
            // A finished bag without summary (rosbag2 `noSummary`): scan it once for its topics.
            let mut buf = Vec::new();
            file.seek(SeekFrom::Start(0))
                .map_err(|e| BagError::io(&path, e))?;
            file.read_to_end(&mut buf)
                .map_err(|e| BagError::io(&path, e))?;
            recover::scan(&path, &buf, &mut |event| index.record(event))?;
        } else {
            if summary_start < 8 || summary_start > footer_start {
                return Err(BagError::Corrupt {
                    path,
                    offset: size - FOOTER_AND_MAGIC_LEN,
                    what: format!(
                        "footer points its summary at byte {summary_start}, outside the file"
                    ),
                });
            }
            let mut summary = vec![0u8; (footer_start - summary_start) as usize];
            file.seek(SeekFrom::Start(summary_start))
                .map_err(|e| BagError::io(&path, e))?;
            file.read_exact(&mut summary)
                .map_err(|e| BagError::io(&path, e))?;
            let end = recover::scan_records(&path, &summary, summary_start, &mut |event| {
                index.record(event)
            });
            if let Some(what) = end.stop {
                return Err(BagError::Corrupt {
                    path,
                    offset: end.complete_until,
                    what: format!("summary section: {what}"),
                });
            }
        }
        let topics = index.topics()?;
        let (message_count, time_range) = match &index.statistics {
            Some(stats) => (
                stats.message_count,
                (stats.message_count > 0)
                    .then_some((stats.message_start_time, stats.message_end_time)),
            ),
            None => (
                topics.iter().map(|t| t.message_count).sum(),
                index.time_range,
            ),
        };
        Ok(BagReader {
            path,
            topics,
            message_count,
            time_range,
        })
    }

    /// Reads every complete message of a bag, finished or not (a recorder killed mid-chunk,
    /// bytes cut off): scans records from the start without the summary.
    pub fn recover(path: impl AsRef<Path>) -> Result<super::Recovered, BagError> {
        recover::recover_file(path.as_ref())
    }

    /// The bag file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Its topics, ordered by channel id (recording order).
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// The topic called `name`, if recorded.
    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// Messages in the bag (all topics).
    pub fn message_count(&self) -> u64 {
        self.message_count
    }

    /// First and last log time (ns), if it holds messages.
    pub fn time_range(&self) -> Option<(u64, u64)> {
        self.time_range
    }

    /// Streams the messages in file order (memory bounded by one chunk).
    pub fn messages(&self) -> Result<BagMessages, BagError> {
        let file = File::open(&self.path).map_err(|e| BagError::io(&self.path, e))?;
        Ok(BagMessages {
            path: self.path.clone(),
            inner: mcap::io::MessageReader::new(BufReader::new(file)),
            names: HashMap::new(),
        })
    }
}

/// Iterator over a bag's messages (see [`BagReader::messages`]).
pub struct BagMessages {
    path: PathBuf,
    inner: mcap::io::MessageReader<BufReader<File>>,
    // Topic and type names shared by all messages of a channel.
    names: HashMap<u16, (Arc<str>, Arc<str>)>,
}

impl Iterator for BagMessages {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        let message = match self.inner.next()? {
            Ok(m) => m,
            Err(e) => return Some(Err(BagError::mcap(&self.path, e))),
        };
        let (topic, type_name) = self
            .names
            .entry(message.channel.id)
            .or_insert_with(|| {
                let type_name = message
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.as_str())
                    .unwrap_or("");
                (
                    Arc::from(message.channel.topic.as_str()),
                    Arc::from(type_name),
                )
            })
            .clone();
        Some(Ok(BagMessage {
            topic,
            type_name,
            log_time_ns: message.log_time,
            publish_time_ns: message.publish_time,
            sequence: message.sequence,
            data: message.data.into_owned(),
        }))
    }
}
