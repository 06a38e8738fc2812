//! rosbag2 bags written by zsel, checked by independent readers from PyPI (`rosbags`, strict,
//! and `mcap` + `mcap-ros2-support`), and bags cut short by a killed or signalled recorder.
//! Needs ZSEL_PYTHON (scripts/test.sh sets it to the venv scripts/setup_python.sh creates).

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde_json::json;
use zsel_e2e::run_python_check;
use zsel_msgs::builtin_interfaces::Time;
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::std_msgs::{Header, String as RosString};
use zsel_msgs::{Action, AudioClip, GoalModality, NavAction, RosMessage};
use zsel_node::bag::{
    BagError, BagOptions, BagReader, BagWriter, Qos, Recorder, RosDistro, Shutdown,
};

const T0: u64 = 1_765_000_000_000_000_000;

fn out_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("zsel_bag_python_{}_{test}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// What a test wrote, in the JSON form check_bag.py compares against.
#[derive(Default)]
struct Expected {
    topics: BTreeMap<String, serde_json::Value>,
    counts: BTreeMap<String, u64>,
    messages: Vec<serde_json::Value>,
}

impl Expected {
    fn add<M: RosMessage>(&mut self, topic: &str, msg: &M, time: u64, qos: &Qos) {
        let depth = match qos.history {
            zsel_node::bag::History::KeepLast(n) => n,
            zsel_node::bag::History::KeepAll => 0,
        };
        let reliability = match qos.reliability {
            zsel_node::bag::Reliability::Reliable => "reliable",
            zsel_node::bag::Reliability::BestEffort => "best_effort",
        };
        let durability = match qos.durability {
            zsel_node::bag::Durability::Volatile => "volatile",
            zsel_node::bag::Durability::TransientLocal => "transient_local",
        };
        *self.counts.entry(topic.to_string()).or_default() += 1;
        self.topics.insert(
            topic.to_string(),
            json!({"type": M::TYPE_NAME, "count": self.counts[topic], "reliability": reliability,
                   "durability": durability, "depth": depth}),
        );
        self.messages.push(
            json!({"topic": topic, "type": M::TYPE_NAME, "log_time": time,
                                  "value": serde_json::to_value(msg).unwrap()}),
        );
    }

    /// The expectation for the first `n` messages only (a recovered prefix).
    fn prefix(&self, n: usize) -> Expected {
        let mut out = Expected::default();
        for m in &self.messages[..n] {
            let topic = m["topic"].as_str().unwrap().to_string();
            *out.counts.entry(topic.clone()).or_default() += 1;
            let mut t = self.topics[&topic].clone();
            t["count"] = json!(out.counts[&topic]);
            out.topics.insert(topic, t);
            out.messages.push(m.clone());
        }
        out
    }

    fn save(&self, path: &Path) {
        let doc = json!({"topics": self.topics, "messages": self.messages});
        std::fs::write(path, serde_json::to_vec(&doc).unwrap()).unwrap();
    }
}

/// Writes and records a message.
fn put<M: RosMessage>(
    bag: &mut BagWriter,
    exp: &mut Expected,
    topic: &str,
    msg: &M,
    time: u64,
    qos: &Qos,
) {
    bag.write(topic, msg, time, qos).unwrap();
    exp.add(topic, msg, time, qos);
}

fn header(time: u64, frame: &str) -> Header {
    Header::new(
        Time {
            sec: (time / 1_000_000_000) as i32,
            nanosec: (time % 1_000_000_000) as u32,
        },
        frame,
    )
}

fn frame(i: usize, time: u64) -> Image {
    let (w, h) = (16u32, 12u32);
    let data = (0..w * h * 3).map(|p| (p as usize * 7 + i) as u8).collect();
    Image::rgb8(header(time, "camera"), w, h, data)
}

/// A bag like a node's recording: camera frames, goals of each kind, actions.
fn write_sample_bag(path: &Path, distro: RosDistro) -> Expected {
    let options = BagOptions {
        distro,
        chunk_size: 32 * 1024,
        ..BagOptions::default()
    };
    let mut bag = BagWriter::create_with(path, options).unwrap();
    let mut exp = Expected::default();
    let t = |i: usize| T0 + i as u64 * 100_000_000;
    put(
        &mut bag,
        &mut exp,
        "/goal/label",
        &RosString::new("chair"),
        t(0),
        &Qos::LATCHED,
    );
    let mut goal = frame(99, t(0));
    goal.encoding = "bgr8".into();
    put(
        &mut bag,
        &mut exp,
        "/goal/image",
        &goal,
        t(0) + 1,
        &Qos::LATCHED,
    );
    let clip = AudioClip {
        header: header(t(0), "mic"),
        sample_rate: 16_000,
        channels: 1,
        samples: (0..1600).map(|i| (i as f32 * 0.05).sin() * 0.5).collect(),
    };
    put(
        &mut bag,
        &mut exp,
        "/goal/audio",
        &clip,
        t(0) + 2,
        &Qos::LATCHED,
    );
    for i in 1..=40 {
        let image = frame(i, t(i));
        put(
            &mut bag,
            &mut exp,
            "/camera/image_raw",
            &image,
            t(i),
            &Qos::SENSOR_DATA,
        );
        let action = Action::ALL[i % 4];
        let probs = [0.1, 0.2 + i as f32 * 0.001, 0.3, 0.4 - i as f32 * 0.001];
        let nav = NavAction::new(
            image.header.clone(),
            action,
            probs,
            -0.5 + i as f32 * 0.01,
            i as u32,
            GoalModality::Label,
        );
        put(
            &mut bag,
            &mut exp,
            "/action",
            &nav,
            t(i) + 5_000_000,
            &Qos::DEFAULT,
        );
    }
    bag.finish().unwrap();
    exp
}

/// Runs check_bag.py; returns (success, output).
fn check_bag(mode: &str, bag: &Path, exp: &Expected) -> (bool, String) {
    let json = bag.with_extension(format!("{mode}.expected.json"));
    exp.save(&json);
    run_python_check(
        "check_bag.py",
        &[mode.as_ref(), bag.as_os_str(), json.as_os_str()],
    )
}

#[test]
fn independent_readers_decode_every_message() {
    for distro in [RosDistro::Jazzy, RosDistro::Humble] {
        let bag = out_dir("readers").join(format!("sample_{distro:?}.mcap"));
        let exp = write_sample_bag(&bag, distro);
        for mode in ["rosbags", "mcap"] {
            let (ok, out) = check_bag(mode, &bag, &exp);
            assert!(ok, "{mode} on {distro:?} bag:\n{out}");
            assert!(
                out.contains(&format!(
                    "{} messages decoded to the values written",
                    exp.messages.len()
                )),
                "{out}"
            );
        }
    }
}

#[test]
fn our_reader_decodes_the_real_message_types() {
    let bag = out_dir("ours").join("sample.mcap");
    let exp = write_sample_bag(&bag, RosDistro::Jazzy);
    let reader = BagReader::open(&bag).unwrap();
    assert_eq!(reader.message_count(), exp.messages.len() as u64);
    assert_eq!(
        reader.topic("/camera/image_raw").unwrap().definition,
        Image::DEFINITION
    );
    assert_eq!(
        reader.topic("/goal/label").unwrap().offered_qos,
        vec![Qos::LATCHED]
    );
    let mut images = 0;
    for (m, want) in reader.messages().unwrap().zip(&exp.messages) {
        let m = m.unwrap();
        let value = match &*m.type_name {
            "sensor_msgs/msg/Image" => serde_json::to_value(m.decode::<Image>().unwrap()).unwrap(),
            "zsel_msgs/msg/NavAction" => {
                serde_json::to_value(m.decode::<NavAction>().unwrap()).unwrap()
            }
            "zsel_msgs/msg/AudioClip" => {
                serde_json::to_value(m.decode::<AudioClip>().unwrap()).unwrap()
            }
            "std_msgs/msg/String" => {
                serde_json::to_value(m.decode::<RosString>().unwrap()).unwrap()
            }
            other => panic!("unexpected type {other}"),
        };
        images += (&*m.type_name == "sensor_msgs/msg/Image") as usize;
        assert_eq!(value, want["value"], "{}", m.topic);
    }
    assert_eq!(images, 41);
}

/// Rewrites the recovered messages into a finished bag (what `zsel_play --recover` does).
fn repair(recovered: &zsel_node::bag::Recovered, path: &Path) -> u64 {
    let mut out = BagWriter::create(path).unwrap();
    for m in &recovered.messages {
        let topic = recovered
            .topics
            .iter()
            .find(|t| *t.name == *m.topic)
            .unwrap();
        let qos = topic.offered_qos.first().copied().unwrap_or(Qos::DEFAULT);
        out.write_cdr(
            &m.topic,
            &m.type_name,
            &topic.definition,
            &m.data,
            m.log_time_ns,
            m.publish_time_ns,
            &qos,
        )
        .unwrap();
    }
    out.finish().unwrap().message_count
}

#[test]
fn a_cut_bag_is_refused_clearly_and_its_complete_messages_recovered() {
    let dir = out_dir("cut");
    let full = dir.join("full.mcap");
    let exp = write_sample_bag(&full, RosDistro::Jazzy);
    let bytes = std::fs::read(&full).unwrap();
    let cut_path = dir.join("cut.mcap");
    std::fs::write(&cut_path, &bytes[..bytes.len() * 2 / 3]).unwrap();

    let err = BagReader::open(&cut_path).unwrap_err();
    assert!(matches!(err, BagError::Unfinished { .. }), "{err}");
    let message = err.to_string();
    assert!(
        message.contains("cut.mcap")
            && message.contains("unfinished")
            && message.contains("recover"),
        "{message}"
    );
    // The strict independent reader refuses it too (no footer).
    let (ok, out) = check_bag("rosbags", &cut_path, &exp);
    assert!(
        !ok && out.contains("magic"),
        "rosbags accepted a cut bag:\n{out}"
    );

    let recovered = BagReader::recover(&cut_path).unwrap();
    let n = recovered.messages.len();
    assert!(!recovered.finished && recovered.stop_reason.is_some());
    // Two thirds of the bytes: most of the 83 messages survive, never a damaged one.
    assert!(n >= 45 && n < exp.messages.len(), "{n} recovered");
    let repaired = dir.join("repaired.mcap");
    assert_eq!(repair(&recovered, &repaired), n as u64);
    for mode in ["rosbags", "mcap"] {
        let (ok, out) = check_bag(mode, &repaired, &exp.prefix(n));
        assert!(ok, "{mode} on the repaired bag:\n{out}");
    }
}

/// Child side of the process tests: records frames until killed or signalled.
#[test]
fn child_recorder() {
    let Some(path) = std::env::var_os("ZSEL_BAG_CHILD") else {
        return;
    };
    let with_shutdown = std::env::var_os("ZSEL_BAG_CHILD_SHUTDOWN").is_some();
    let recorder = Recorder::create(&path).unwrap();
    let shutdown = with_shutdown.then(|| {
        let s = Shutdown::install().unwrap();
        s.register(recorder.clone());
        s
    });
    for i in 0.. {
        if shutdown.as_ref().is_some_and(|s| s.requested()) {
            break;
        }
        let t = T0 + i as u64 * 10_000_000;
        match recorder.write("/camera/image_raw", &frame(i, t), t, &Qos::SENSOR_DATA) {
            Ok(()) => println!("wrote {}", i + 1),
            Err(BagError::Finished { .. }) => break,
            Err(e) => panic!("{e}"),
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    println!("child done");
}

/// Starts the child recorder and waits until it reports `n` messages written.
fn start_child(path: &Path, shutdown: bool, n: usize) -> (std::process::Child, usize) {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.args([
        "--exact",
        "child_recorder",
        "--nocapture",
        "--test-threads=1",
    ])
    .env("ZSEL_BAG_CHILD", path)
    .stdout(Stdio::piped());
    if shutdown {
        cmd.env("ZSEL_BAG_CHILD_SHUTDOWN", "1");
    }
    let mut child = cmd.spawn().unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut written = 0;
    while written < n {
        let line = lines.next().expect("child ended early").unwrap();
        if let Some(count) = line.strip_prefix("wrote ") {
            written = count.parse().unwrap();
        }
    }
    // Keep draining the pipe so the child never blocks on a full stdout.
    std::thread::spawn(move || lines.for_each(drop));
    (child, written)
}

fn frames_expected(n: usize) -> Expected {
    let mut exp = Expected::default();
    for i in 0..n {
        let t = T0 + i as u64 * 10_000_000;
        exp.add("/camera/image_raw", &frame(i, t), t, &Qos::SENSOR_DATA);
    }
    exp
}

#[test]
fn a_recorder_killed_with_sigkill_leaves_its_complete_messages() {
    let path = out_dir("sigkill").join("killed.mcap");
    let (mut child, written) = start_child(&path, false, 300);
    child.kill().unwrap(); // SIGKILL: no handler, no finish, buffers lost
    child.wait().unwrap();

    let err = BagReader::open(&path).unwrap_err();
    assert!(matches!(err, BagError::Unfinished { .. }), "{err}");
    let recovered = BagReader::recover(&path).unwrap();
    let n = recovered.messages.len();
    // At most one 8 KiB write buffer (~10 frames of 650 bytes) was lost.
    assert!(
        n + 12 >= written,
        "{n} recovered of at least {written} written"
    );
    let repaired = path.with_file_name("repaired.mcap");
    repair(&recovered, &repaired);
    let (ok, out) = check_bag("rosbags", &repaired, &frames_expected(n));
    assert!(ok, "{out}");
}

#[test]
fn sigterm_finishes_the_bag() {
    let path = out_dir("sigterm").join("terminated.mcap");
    let (mut child, written) = start_child(&path, true, 100);
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let exit = child.wait().unwrap();
    assert!(exit.success(), "the recorder exited with {exit:?}");

    let reader = BagReader::open(&path).expect("a SIGTERM-ed recorder leaves a finished bag");
    let n = reader.message_count() as usize;
    assert!(n >= written, "{n} in the bag, {written} reported written");
    for mode in ["rosbags", "mcap"] {
        let (ok, out) = check_bag(mode, &path, &frames_expected(n));
        assert!(ok, "{mode}:\n{out}");
    }
}
