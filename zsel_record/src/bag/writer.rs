//! Writing a rosbag2-compatible MCAP bag, finished (summary, statistics, footer) by
//! `finish()` or on drop; a killed recorder leaves complete messages that `recover` reads.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use zsel_msgs::RosMessage;

use super::cdr::encode_cdr;
use super::schema::{Schema, MESSAGE_ENCODING, SCHEMA_ENCODING};
use super::{BagError, Qos, RosDistro};

/// Chunk compression of a bag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// Uncompressed chunks (rosbag2's default): a cut chunk's messages stay recoverable.
    None,
    /// Zstandard chunks (rosbag2's `zstd_fast` preset is the same format).
    Zstd,
    /// LZ4 chunks.
    Lz4,
}

/// How a bag is written.
#[derive(Clone, Debug)]
pub struct BagOptions {
    /// Chunk compression.
    pub compression: Compression,
    /// Target uncompressed chunk size in bytes (rosbag2 uses 768 KiB).
    pub chunk_size: u64,
    /// Each chunk is closed and flushed to disk at least this often, bounding what a killed
    /// recorder can lose.
    pub flush_interval: Duration,
    /// Which rosbag2 QoS YAML form to write (see [`RosDistro`]).
    pub distro: RosDistro,
}

impl Default for BagOptions {
    fn default() -> Self {
        BagOptions {
            compression: Compression::None,
            chunk_size: 768 * 1024,
            flush_interval: Duration::from_secs(1),
            distro: RosDistro::Jazzy,
        }
    }
}

/// What a finished bag holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BagSummary {
    /// The bag file.
    pub path: PathBuf,
    /// Messages written, all topics.
    pub message_count: u64,
    /// Messages per topic, by topic name.
    pub topics: BTreeMap<String, u64>,
}

/// A registered topic: its MCAP channel and the type it carries.
struct Channel {
    id: u16,
    type_name: String,
    sequence: u32,
    count: u64,
}

/// A rosbag2 MCAP bag being written. Not thread-safe by itself; share it as a [`Recorder`].
pub struct BagWriter {
    path: PathBuf,
    options: BagOptions,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    schemas: HashMap<String, u16>,
    channels: HashMap<String, Channel>,
    last_flush: Instant,
    summary: Option<BagSummary>,
}

/// Nanoseconds since the Unix epoch now, the clock rosbag2 records with.
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

impl BagWriter {
    /// Creates (or truncates) `path` as a bag with the default options.
    pub fn create(path: impl AsRef<Path>) -> Result<BagWriter, BagError> {
        BagWriter::create_with(path, BagOptions::default())
    }

    /// Creates (or truncates) `path` as a bag with the given options.
    pub fn create_with(path: impl AsRef<Path>, options: BagOptions) -> Result<BagWriter, BagError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|e| BagError::io(&path, e))?;
        let compression = match options.compression {
            Compression::None => None,
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
        };
        let mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!(
                "zsel_record/",
                env!("CARGO_PKG_VERSION"),
                " (mcap-rust)"
            ))
            .compression(compression)
            .chunk_size(Some(options.chunk_size))
            // Single-threaded zstd: a recorder must not take the cores the agent runs on.
            .compression_threads(0)
            .create(BufWriter::new(file))
            .map_err(|e| BagError::mcap(&path, e))?;
        Ok(BagWriter {
            path,
            options,
            mcap: Some(mcap),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            last_flush: Instant::now(),
            summary: None,
        })
    }

    /// The bag file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `msg` on `topic` at `time_ns` (log and publish time, ns since the epoch);
    /// the topic is registered with `qos` by its first message.
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        msg: &M,
        time_ns: u64,
        qos: &Qos,
    ) -> Result<(), BagError> {
        let data = encode_cdr(msg).map_err(|reason| BagError::Encode {
            topic: topic.to_string(),
            type_name: M::TYPE_NAME.to_string(),
            reason,
        })?;
        self.write_cdr(
            topic,
            M::TYPE_NAME,
            M::DEFINITION,
            &data,
            time_ns,
            time_ns,
            qos,
        )
    }

    /// Writes already-serialized CDR (with its encapsulation header), e.g. a message copied
    /// from another bag or taken raw from DDS.
    #[allow(clippy::too_many_arguments)]
    pub fn write_cdr(
        &mut self,
        topic: &str,
        type_name: &str,
        definition: &str,
        cdr: &[u8],
        log_time_ns: u64,
        publish_time_ns: u64,
        qos: &Qos,
    ) -> Result<(), BagError> {
        if self.mcap.is_none() {
            return Err(BagError::Finished {
                path: self.path.clone(),
            });
        }
        let channel_id = self.channel(topic, type_name, definition, qos)?;
        let channel = self
            .channels
            .get_mut(topic)
            .expect("channel registered above");
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: channel.sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        channel.sequence = channel.sequence.wrapping_add(1);
        channel.count += 1;
        let path = &self.path;
        let mcap = self.mcap.as_mut().expect("checked above");
        mcap.write_to_known_channel(&header, cdr)
            .map_err(|e| BagError::mcap(path, e))?;
        if self.last_flush.elapsed() >= self.options.flush_interval {
            mcap.flush().map_err(|e| BagError::mcap(path, e))?;
            self.last_flush = Instant::now();
        }
        Ok(())
    }

    /// The channel of `topic`, registering its schema and channel on first use.
    fn channel(
        &mut self,
        topic: &str,
        type_name: &str,
        definition: &str,
        qos: &Qos,
    ) -> Result<u16, BagError> {
        if let Some(channel) = self.channels.get(topic) {
            if channel.type_name != type_name {
                return Err(BagError::TopicTypeConflict {
                    topic: topic.to_string(),
                    existing: channel.type_name.clone(),
                    requested: type_name.to_string(),
                });
            }
            return Ok(channel.id);
        }
        if topic.is_empty() {
            return Err(BagError::BadSchema {
                type_name: type_name.to_string(),
                reason: "empty topic name".into(),
            });
        }
        let path = &self.path;
        let mcap = self.mcap.as_mut().expect("caller checked");
        let schema_id = match self.schemas.get(type_name) {
            Some(&id) => id,
            None => {
                let schema = Schema::new(type_name, definition)?;
                let id = mcap
                    .add_schema(
                        &schema.type_name,
                        SCHEMA_ENCODING,
                        schema.definition.as_bytes(),
                    )
                    .map_err(|e| BagError::mcap(path, e))?;
                self.schemas.insert(type_name.to_string(), id);
                id
            }
        };
        let metadata = BTreeMap::from([(
            "offered_qos_profiles".to_string(),
            qos.to_rosbag2_yaml(self.options.distro),
        )]);
        let id = mcap
            .add_channel(schema_id, topic, MESSAGE_ENCODING, &metadata)
            .map_err(|e| BagError::mcap(path, e))?;
        self.channels.insert(
            topic.to_string(),
            Channel {
                id,
                type_name: type_name.to_string(),
                sequence: 0,
                count: 0,
            },
        );
        Ok(id)
    }

    /// Closes the bag: last chunk, summary (schemas, channels, statistics, indexes), footer.
    pub fn finish(mut self) -> Result<BagSummary, BagError> {
        self.finish_in_place()
    }

    /// Finishes the bag without consuming the writer (later writes return
    /// [`BagError::Finished`]); a second call returns the same summary.
    pub fn finish_in_place(&mut self) -> Result<BagSummary, BagError> {
        if let Some(summary) = &self.summary {
            return Ok(summary.clone());
        }
        let Some(mut mcap) = self.mcap.take() else {
            return Err(BagError::Finished {
                path: self.path.clone(),
            });
        };
        mcap.finish().map_err(|e| BagError::mcap(&self.path, e))?;
        let file = mcap
            .into_inner()
            .into_inner()
            .map_err(|e| BagError::io(&self.path, e.into_error()))?;
        file.sync_all().map_err(|e| BagError::io(&self.path, e))?;
        let topics: BTreeMap<String, u64> = self
            .channels
            .iter()
            .map(|(t, c)| (t.clone(), c.count))
            .collect();
        let summary = BagSummary {
            path: self.path.clone(),
            message_count: topics.values().sum(),
            topics,
        };
        self.summary = Some(summary.clone());
        Ok(summary)
    }
}

impl Drop for BagWriter {
    /// A dropped writer still leaves a complete bag (errors cannot be reported here).
    fn drop(&mut self) {
        if self.mcap.is_some() {
            let _ = self.finish_in_place();
        }
    }
}

/// A bag writer shared between threads (node callbacks, a shutdown handler): clone it freely.
#[derive(Clone)]
pub struct Recorder {
    inner: Arc<Mutex<BagWriter>>,
}

impl Recorder {
    /// Shares `writer`.
    pub fn new(writer: BagWriter) -> Recorder {
        Recorder {
            inner: Arc::new(Mutex::new(writer)),
        }
    }

    /// Creates a bag at `path` with default options and shares it.
    pub fn create(path: impl AsRef<Path>) -> Result<Recorder, BagError> {
        Ok(Recorder::new(BagWriter::create(path)?))
    }

    /// Writes a message (see [`BagWriter::write`]).
    pub fn write<M: RosMessage>(
        &self,
        topic: &str,
        msg: &M,
        time_ns: u64,
        qos: &Qos,
    ) -> Result<(), BagError> {
        self.lock().write(topic, msg, time_ns, qos)
    }

    /// Finishes the bag; later writes through any clone return [`BagError::Finished`].
    pub fn finish(&self) -> Result<BagSummary, BagError> {
        self.lock().finish_in_place()
    }

    /// The bag file.
    pub fn path(&self) -> PathBuf {
        self.lock().path.clone()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, BagWriter> {
        // A panic while holding the lock leaves a writer that can still finish its file.
        self.inner
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}
