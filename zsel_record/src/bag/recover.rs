//! Record-by-record scanning of MCAP bytes without the summary: how a bag whose recorder was
//! killed (no footer, a chunk cut mid-way) still yields every message that was fully written.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::Arc;

use mcap::records::{self, Record};

use super::reader::{BagMessage, TopicInfo};
use super::{BagError, Qos};

const OP_HEADER: u8 = 0x01;
const OP_CHUNK: u8 = 0x06;

/// What a bag scan found, in file order.
pub(crate) enum ScanEvent<'a> {
    Schema {
        id: u16,
        name: String,
        encoding: String,
        data: Cow<'a, [u8]>,
    },
    Channel(records::Channel),
    Message {
        header: records::MessageHeader,
        data: Cow<'a, [u8]>,
    },
    Statistics(records::Statistics),
}

/// Where a scan ended.
pub(crate) struct ScanEnd {
    /// File offset up to which every record was complete.
    pub complete_until: u64,
    /// Why the scan stopped before the end, if it did.
    pub stop: Option<String>,
    /// Whether the footer was reached (the bag was finished).
    pub footer: bool,
}

/// The messages recovered from a bag, finished or not, and what was lost.
#[derive(Debug)]
pub struct Recovered {
    /// Every complete message, in file order.
    pub messages: Vec<BagMessage>,
    /// Topics seen (message counts are the recovered messages).
    pub topics: Vec<TopicInfo>,
    /// Whether the file had its footer (then nothing was lost).
    pub finished: bool,
    /// File size in bytes.
    pub file_size: u64,
    /// Bytes from the start up to the end of the last complete record.
    pub complete_bytes: u64,
    /// Why reading stopped early (a cut record), if it did.
    pub stop_reason: Option<String>,
}

/// Checks the magic, the header record and the `ros2` profile.
pub(crate) fn check_header(path: &Path, head: &[u8]) -> Result<(), BagError> {
    if head.len() < 8 || &head[..8] != mcap::MAGIC {
        return Err(BagError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    let unfinished = || BagError::Unfinished {
        path: path.to_path_buf(),
        size: head.len() as u64,
    };
    if head.len() < 17 {
        return Err(unfinished());
    }
    let len = u64::from_le_bytes(head[9..17].try_into().expect("8 bytes")) as usize;
    if head[8] != OP_HEADER {
        return Err(BagError::Corrupt {
            path: path.to_path_buf(),
            offset: 8,
            what: "first record is not a header".into(),
        });
    }
    let body = head
        .get(17..17usize.saturating_add(len))
        .ok_or_else(unfinished)?;
    match mcap::parse_record(OP_HEADER, body) {
        Ok(Record::Header(h)) if h.profile == "ros2" => Ok(()),
        Ok(Record::Header(h)) => Err(BagError::NotRos2 {
            path: path.to_path_buf(),
            profile: h.profile,
        }),
        Ok(_) | Err(_) => Err(BagError::Corrupt {
            path: path.to_path_buf(),
            offset: 8,
            what: "header record does not parse".into(),
        }),
    }
}

/// Scans a whole file's bytes (magic, header, records).
pub(crate) fn scan(
    path: &Path,
    buf: &[u8],
    on: &mut dyn FnMut(ScanEvent<'_>),
) -> Result<ScanEnd, BagError> {
    check_header(path, buf)?;
    Ok(scan_records(path, &buf[8..], 8, on))
}

/// Scans consecutive records in `buf` (which starts at file offset `base`), reporting the
/// complete ones; a record cut off ends the scan, except that the complete records inside a
/// cut uncompressed chunk are still reported.
pub(crate) fn scan_records(
    _path: &Path,
    buf: &[u8],
    base: u64,
    on: &mut dyn FnMut(ScanEvent<'_>),
) -> ScanEnd {
    let mut pos = 0usize;
    let mut end = ScanEnd {
        complete_until: base,
        stop: None,
        footer: false,
    };
    while pos < buf.len() {
        let offset = base + pos as u64;
        if buf.len() - pos < 9 {
            end.stop = Some(format!("record header at byte {offset} cut off"));
            return end;
        }
        let op = buf[pos];
        let len = u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().expect("8 bytes"));
        let body_start = pos + 9;
        let available = (buf.len() - body_start) as u64;
        if len > available {
            if op == OP_CHUNK {
                end.stop = Some(partial_chunk(&buf[body_start..], offset, on));
            } else {
                end.stop = Some(format!(
                    "record (opcode 0x{op:02x}) at byte {offset} cut off after {available} of {len} bytes"
                ));
            }
            return end;
        }
        let body = &buf[body_start..body_start + len as usize];
        pos = body_start + len as usize;
        match mcap::parse_record(op, body) {
            Ok(Record::Chunk { header, data }) => {
                let records = match mcap::read::ChunkReader::new(header, &data) {
                    Ok(records) => records,
                    Err(e) => {
                        end.stop
                            .get_or_insert(format!("chunk at byte {offset} cannot be read: {e}"));
                        end.complete_until = base + pos as u64;
                        continue;
                    }
                };
                for record in records {
                    match record {
                        Ok(record) => emit(record, on),
                        Err(e) => {
                            // The chunk's framing is intact: skip its damaged rest, keep going.
                            end.stop
                                .get_or_insert(format!("chunk at byte {offset} is damaged: {e}"));
                            break;
                        }
                    }
                }
            }
            Ok(Record::Footer(_)) => {
                end.footer = true;
                end.complete_until = base + pos as u64;
                return end;
            }
            Ok(record) => emit(record, on),
            Err(e) => {
                end.stop = Some(format!(
                    "record (opcode 0x{op:02x}) at byte {offset} does not parse: {e}"
                ));
                return end;
            }
        }
        end.complete_until = base + pos as u64;
    }
    end
}

/// Reports the complete records of a chunk cut off mid-way (`body` = what remains of it);
/// returns why the scan ends here.
fn partial_chunk(body: &[u8], offset: u64, on: &mut dyn FnMut(ScanEvent<'_>)) -> String {
    // Chunk body: start time u64, end time u64, uncompressed size u64, CRC u32,
    // compression (u32 length + bytes), records length u64, records.
    let cut = |what: &str| format!("chunk at byte {offset} cut off ({what})");
    if body.len() < 32 {
        return cut("inside its header");
    }
    let name_len = u32::from_le_bytes(body[28..32].try_into().expect("4 bytes")) as usize;
    let Some(name) = body.get(32..32 + name_len) else {
        return cut("inside its header");
    };
    let records_start = 32 + name_len + 8;
    if body.len() < records_start {
        return cut("inside its header");
    }
    if !name.is_empty() {
        return cut(&format!(
            "its {} compression stream is incomplete; its messages are lost",
            String::from_utf8_lossy(name)
        ));
    }
    let records = &body[records_start..];
    let mut pos = 0usize;
    let mut count = 0usize;
    while records.len() - pos >= 9 {
        let op = records[pos];
        let len = u64::from_le_bytes(records[pos + 1..pos + 9].try_into().expect("8 bytes"));
        let Some(rec) = records.get(pos + 9..(pos + 9).saturating_add(len as usize)) else {
            break;
        };
        match mcap::parse_record(op, rec) {
            Ok(record) => emit(record.into_owned(), on),
            Err(_) => break,
        }
        count += 1;
        pos += 9 + len as usize;
    }
    cut(&format!(
        "{count} complete records read from it, the rest is lost"
    ))
}

fn emit(record: Record<'_>, on: &mut dyn FnMut(ScanEvent<'_>)) {
    match record {
        Record::Schema { header, data } => on(ScanEvent::Schema {
            id: header.id,
            name: header.name,
            encoding: header.encoding,
            data,
        }),
        Record::Channel(channel) => on(ScanEvent::Channel(channel)),
        Record::Message { header, data } => on(ScanEvent::Message { header, data }),
        Record::Statistics(stats) => on(ScanEvent::Statistics(stats)),
        _ => {}
    }
}

/// Schemas, channels and counts gathered by a scan.
#[derive(Default)]
pub(crate) struct Index {
    schemas: HashMap<u16, (String, String, String)>,
    channels: BTreeMap<u16, records::Channel>,
    counts: HashMap<u16, u64>,
    pub statistics: Option<records::Statistics>,
    pub time_range: Option<(u64, u64)>,
}

impl Index {
    /// Takes in one scan event (messages are counted, not kept).
    pub fn record(&mut self, event: ScanEvent<'_>) {
        match event {
            ScanEvent::Schema {
                id,
                name,
                encoding,
                data,
            } => {
                self.schemas.insert(
                    id,
                    (name, encoding, String::from_utf8_lossy(&data).into_owned()),
                );
            }
            ScanEvent::Channel(channel) => {
                self.channels.insert(channel.id, channel);
            }
            ScanEvent::Message { header, .. } => {
                *self.counts.entry(header.channel_id).or_default() += 1;
                let t = header.log_time;
                self.time_range = Some(match self.time_range {
                    None => (t, t),
                    Some((a, b)) => (a.min(t), b.max(t)),
                });
            }
            ScanEvent::Statistics(stats) => self.statistics = Some(stats),
        }
    }

    /// The topic and type names of a channel.
    fn names(&self, channel_id: u16) -> Option<(&str, &str)> {
        let channel = self.channels.get(&channel_id)?;
        let type_name = self
            .schemas
            .get(&channel.schema_id)
            .map(|s| s.0.as_str())
            .unwrap_or("");
        Some((channel.topic.as_str(), type_name))
    }

    /// One [`TopicInfo`] per channel, counts from the statistics if present.
    pub fn topics(&self) -> Result<Vec<TopicInfo>, BagError> {
        self.channels
            .values()
            .map(|channel| {
                let (type_name, schema_encoding, definition) = self
                    .schemas
                    .get(&channel.schema_id)
                    .cloned()
                    .unwrap_or_default();
                let offered_qos = match channel.metadata.get("offered_qos_profiles") {
                    Some(yaml) => {
                        Qos::parse_rosbag2_yaml(yaml).map_err(|reason| BagError::BadQos {
                            topic: channel.topic.clone(),
                            reason,
                        })?
                    }
                    None => Vec::new(),
                };
                let message_count = match &self.statistics {
                    Some(stats) => stats
                        .channel_message_counts
                        .get(&channel.id)
                        .copied()
                        .unwrap_or(0),
                    None => self.counts.get(&channel.id).copied().unwrap_or(0),
                };
                Ok(TopicInfo {
                    name: channel.topic.clone(),
                    type_name,
                    schema_encoding,
                    definition,
                    message_encoding: channel.message_encoding.clone(),
                    offered_qos,
                    message_count,
                })
            })
            .collect()
    }
}

/// Reads every complete message of the bag at `path` (see [`super::BagReader::recover`]).
pub(crate) fn recover_file(path: &Path) -> Result<Recovered, BagError> {
    let buf = std::fs::read(path).map_err(|e| BagError::io(path, e))?;
    let mut index = Index::default();
    let mut messages = Vec::new();
    let mut names: HashMap<u16, (Arc<str>, Arc<str>)> = HashMap::new();
    let mut orphans = 0usize;
    let end = scan(path, &buf, &mut |event| {
        if let ScanEvent::Message { header, data } = &event {
            let known = names.get(&header.channel_id).cloned().or_else(|| {
                let (topic, type_name) = index.names(header.channel_id)?;
                let entry = (Arc::<str>::from(topic), Arc::<str>::from(type_name));
                names.insert(header.channel_id, entry.clone());
                Some(entry)
            });
            match known {
                Some((topic, type_name)) => messages.push(BagMessage {
                    topic,
                    type_name,
                    log_time_ns: header.log_time,
                    publish_time_ns: header.publish_time,
                    sequence: header.sequence,
                    data: data.to_vec(),
                }),
                None => orphans += 1,
            }
        }
        // Recovered counts are what was read, not what a (possibly stale) summary claims.
        if !matches!(event, ScanEvent::Statistics(_)) {
            index.record(event);
        }
    })?;
    let mut stop_reason = end.stop;
    if orphans > 0 {
        let note = format!("{orphans} messages skipped: their channel record is missing");
        stop_reason = Some(match stop_reason {
            Some(s) => format!("{s}; {note}"),
            None => note,
        });
    }
    Ok(Recovered {
        messages,
        topics: index.topics()?,
        finished: end.footer,
        file_size: buf.len() as u64,
        complete_bytes: end.complete_until,
        stop_reason,
    })
}
