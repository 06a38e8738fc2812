//! Bag round trips, type checks and recovery of bags whose recorder was killed.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use zsel_msgs::RosMessage;

use super::*;

/// A stand-in for std_msgs/String (also used by the tap's tests).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(super) struct Text {
    pub(super) data: String,
}

impl RosMessage for Text {
    const TYPE_NAME: &'static str = "std_msgs/msg/String";
    const DEFINITION: &'static str = "string data\n";
}

/// A message with nested types, arrays and alignment padding.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(super) struct Sample {
    stamp_sec: i32,
    stamp_nanosec: u32,
    flag: u8,
    value: f64,
    probs: Vec<f32>,
    pixels: Vec<u8>,
}

impl RosMessage for Sample {
    const TYPE_NAME: &'static str = "zsel_test/msg/Sample";
    const DEFINITION: &'static str =
        "int32 stamp_sec\nuint32 stamp_nanosec\nuint8 flag\nfloat64 value\nfloat32[] probs\nuint8[] pixels\n";
}

pub(super) fn sample(i: usize, pixels: usize) -> Sample {
    Sample {
        stamp_sec: i as i32,
        stamp_nanosec: 7 * i as u32,
        flag: (i % 3) as u8,
        value: i as f64 * 0.5,
        probs: vec![0.25, 0.5, i as f32],
        pixels: (0..pixels).map(|p| (p + i) as u8).collect(),
    }
}

pub(super) fn temp_bag(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("zsel_bag_tests_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

const T0: u64 = 1_700_000_000_000_000_000;

/// Writes `n` samples on `camera` and a text every 10th, returns what was written in order.
fn write_bag(
    writer: &mut BagWriter,
    n: usize,
    pixels: usize,
) -> Vec<(String, u64, Option<Sample>, Option<Text>)> {
    let mut written = Vec::new();
    for i in 0..n {
        let t = T0 + i as u64 * 33_000_000;
        let s = sample(i, pixels);
        writer.write("camera", &s, t, &Qos::SENSOR_DATA).unwrap();
        written.push(("camera".to_string(), t, Some(s), None));
        if i % 10 == 0 {
            let text = Text {
                data: format!("goal {i}"),
            };
            writer
                .write("/goal/label", &text, t + 1, &Qos::LATCHED)
                .unwrap();
            written.push(("/goal/label".to_string(), t + 1, None, Some(text)));
        }
    }
    written
}

fn check_prefix(messages: &[BagMessage], written: &[(String, u64, Option<Sample>, Option<Text>)]) {
    assert!(messages.len() <= written.len());
    for (m, (topic, t, s, text)) in messages.iter().zip(written) {
        assert_eq!((&*m.topic, m.log_time_ns), (topic.as_str(), *t));
        match (s, text) {
            (Some(s), _) => assert_eq!(&m.decode::<Sample>().unwrap(), s),
            (_, Some(text)) => assert_eq!(&m.decode::<Text>().unwrap(), text),
            _ => unreachable!(),
        }
    }
}

#[test]
fn write_then_read_back_every_message() {
    for compression in [Compression::None, Compression::Zstd, Compression::Lz4] {
        let path = temp_bag(&format!("roundtrip_{compression:?}.mcap"));
        let options = BagOptions {
            compression,
            chunk_size: 16 * 1024,
            ..BagOptions::default()
        };
        let mut writer = BagWriter::create_with(&path, options).unwrap();
        let written = write_bag(&mut writer, 120, 500);
        let summary = writer.finish().unwrap();
        assert_eq!(summary.message_count, 132);
        assert_eq!(summary.topics["camera"], 120);

        let reader = BagReader::open(&path).unwrap();
        assert_eq!(reader.message_count(), 132);
        assert_eq!(reader.time_range(), Some((T0, T0 + 119 * 33_000_000)));
        let camera = reader.topic("camera").unwrap();
        assert_eq!(
            (
                camera.type_name.as_str(),
                camera.definition.as_str(),
                camera.message_count
            ),
            ("zsel_test/msg/Sample", Sample::DEFINITION, 120)
        );
        assert_eq!(
            (
                camera.schema_encoding.as_str(),
                camera.message_encoding.as_str()
            ),
            ("ros2msg", "cdr")
        );
        assert_eq!(camera.offered_qos, vec![Qos::SENSOR_DATA]);
        assert_eq!(
            reader.topic("/goal/label").unwrap().offered_qos,
            vec![Qos::LATCHED]
        );
        let messages: Vec<BagMessage> = reader
            .messages()
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(messages.len(), written.len(), "{compression:?}");
        check_prefix(&messages, &written);
        assert!(messages.iter().all(|m| m.data[..4] == CDR_LE_HEADER));

        let recovered = BagReader::recover(&path).unwrap();
        assert!(
            recovered.finished && recovered.stop_reason.is_none(),
            "{:?}",
            recovered.stop_reason
        );
        assert_eq!(recovered.messages, messages);
    }
}

#[test]
fn dropping_the_writer_finishes_the_bag() {
    let path = temp_bag("dropped.mcap");
    {
        let mut writer = BagWriter::create(&path).unwrap();
        writer
            .write(
                "chatter",
                &Text {
                    data: "hello".into(),
                },
                T0,
                &Qos::DEFAULT,
            )
            .unwrap();
    }
    let reader = BagReader::open(&path).unwrap();
    let m = reader.messages().unwrap().next().unwrap().unwrap();
    assert_eq!(m.decode::<Text>().unwrap().data, "hello");
}

#[test]
fn shared_recorder_refuses_writes_after_finish() {
    let path = temp_bag("recorder.mcap");
    let recorder = Recorder::create(&path).unwrap();
    let clone = recorder.clone();
    clone
        .write("chatter", &Text { data: "a".into() }, T0, &Qos::DEFAULT)
        .unwrap();
    assert_eq!(recorder.finish().unwrap().message_count, 1);
    assert_eq!(
        recorder.finish().unwrap().message_count,
        1,
        "finishing twice is harmless"
    );
    let err = clone
        .write("chatter", &Text { data: "b".into() }, T0, &Qos::DEFAULT)
        .unwrap_err();
    assert!(matches!(err, BagError::Finished { .. }), "{err}");
    assert_eq!(BagReader::open(&path).unwrap().message_count(), 1);
}

#[test]
fn type_errors_name_the_topic_and_types() {
    let path = temp_bag("types.mcap");
    let mut writer = BagWriter::create(&path).unwrap();
    writer
        .write("chatter", &Text { data: "x".into() }, T0, &Qos::DEFAULT)
        .unwrap();
    let err = writer
        .write("chatter", &sample(0, 1), T0, &Qos::DEFAULT)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("chatter")
            && err.contains("std_msgs/msg/String")
            && err.contains("zsel_test/msg/Sample"),
        "{err}"
    );
    writer.finish().unwrap();
    let reader = BagReader::open(&path).unwrap();
    let m = reader.messages().unwrap().next().unwrap().unwrap();
    let err = m.decode::<Sample>().unwrap_err().to_string();
    assert!(
        err.contains("chatter") && err.contains("cannot decode it as zsel_test/msg/Sample"),
        "{err}"
    );
    // Garbage CDR of the right type is a decode error, not a panic.
    let bad = BagMessage {
        data: vec![0, 1, 0, 0, 200, 0, 0, 0],
        ..m
    };
    let err = bad.decode::<Text>().unwrap_err().to_string();
    assert!(err.contains("cannot decode std_msgs/msg/String"), "{err}");
}

#[test]
fn non_bags_are_refused_clearly() {
    let path = temp_bag("not_a_bag.mcap");
    std::fs::write(&path, b"hello world, definitely not mcap").unwrap();
    assert!(matches!(
        BagReader::open(&path).unwrap_err(),
        BagError::NotMcap { .. }
    ));
    assert!(matches!(
        BagReader::recover(&path).unwrap_err(),
        BagError::NotMcap { .. }
    ));

    let path = temp_bag("foxglove.mcap");
    let mut plain = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    plain.finish().unwrap();
    drop(plain);
    let err = BagReader::open(&path).unwrap_err().to_string();
    assert!(err.contains("profile") && err.contains("ros2"), "{err}");

    let missing = BagReader::open(temp_bag("missing.mcap"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("missing.mcap"), "{missing}");
}

#[test]
fn bytes_cut_off_give_a_clear_error_and_the_complete_messages() {
    let path = temp_bag("full.mcap");
    let options = BagOptions {
        chunk_size: 8 * 1024,
        ..BagOptions::default()
    };
    let mut writer = BagWriter::create_with(&path, options).unwrap();
    let written = write_bag(&mut writer, 200, 300);
    writer.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();

    let mut previous = 0;
    for percent in [10, 35, 60, 85, 99] {
        let cut_path = temp_bag(&format!("cut_{percent}.mcap"));
        let cut = bytes.len() * percent / 100;
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let err = BagReader::open(&cut_path).unwrap_err();
        assert!(
            matches!(err, BagError::Unfinished { .. }),
            "{percent}%: {err}"
        );
        assert!(
            err.to_string().contains("unfinished") && err.to_string().contains("recover"),
            "{err}"
        );

        let recovered = BagReader::recover(&cut_path).unwrap();
        assert!(!recovered.finished);
        check_prefix(&recovered.messages, &written);
        // Uncompressed chunks: all but the message the cut went through survive, so the
        // recovered payload is most of the bytes kept (CDR is ~88% of this bag's bytes).
        let data_bytes = recovered
            .messages
            .iter()
            .map(|m| m.data.len())
            .sum::<usize>();
        assert!(
            data_bytes + 1000 >= cut * 75 / 100,
            "{percent}%: {} messages, {data_bytes} bytes of {cut}",
            recovered.messages.len()
        );
        assert!(recovered.messages.len() >= previous, "{percent}%");
        previous = recovered.messages.len();
        assert!(recovered.stop_reason.is_some());
        let camera = recovered
            .topics
            .iter()
            .find(|t| t.name == "camera")
            .unwrap();
        assert_eq!(camera.offered_qos, vec![Qos::SENSOR_DATA]);
    }
    assert!(
        previous >= 190,
        "the 99% cut keeps nearly all messages: {previous}"
    );
}

#[test]
fn a_killed_recorder_leaves_recoverable_messages() {
    // A writer that is never finished or dropped (as under SIGKILL): one long open chunk,
    // only what its buffer already spilled reached the file.
    for compression in [Compression::None, Compression::Zstd] {
        let path = temp_bag(&format!("killed_{compression:?}.mcap"));
        let options = BagOptions {
            compression,
            chunk_size: 1 << 20,
            flush_interval: std::time::Duration::from_secs(3600),
            ..BagOptions::default()
        };
        let mut writer = BagWriter::create_with(&path, options).unwrap();
        let written = write_bag(&mut writer, 100, 1000);
        std::mem::forget(writer);

        let err = BagReader::open(&path).unwrap_err();
        assert!(matches!(err, BagError::Unfinished { .. }), "{err}");
        let recovered = BagReader::recover(&path).unwrap();
        check_prefix(&recovered.messages, &written);
        match compression {
            // ~100 KB written, at most one 8 KiB buffer lost.
            Compression::None => assert!(
                recovered.messages.len() >= 95,
                "{}",
                recovered.messages.len()
            ),
            // A cut compressed chunk cannot be decoded; the error says so.
            _ => assert!(
                recovered
                    .stop_reason
                    .as_deref()
                    .unwrap_or("")
                    .contains("compression"),
                "{:?}",
                recovered.stop_reason
            ),
        }
    }
}

#[test]
fn a_periodically_flushed_recorder_loses_little_even_compressed() {
    let path = temp_bag("flushed.mcap");
    let options = BagOptions {
        compression: Compression::Zstd,
        flush_interval: std::time::Duration::ZERO,
        ..BagOptions::default()
    };
    let mut writer = BagWriter::create_with(&path, options).unwrap();
    let written = write_bag(&mut writer, 50, 1000);
    std::mem::forget(writer);
    let recovered = BagReader::recover(&path).unwrap();
    check_prefix(&recovered.messages, &written);
    // Each message closed its own chunk; only the BufWriter's unspilled tail (< 8 KiB) is lost.
    assert!(
        recovered.messages.len() >= written.len() - 10,
        "{} of {}",
        recovered.messages.len(),
        written.len()
    );
}
