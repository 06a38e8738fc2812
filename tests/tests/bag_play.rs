//! zsel_play on a recorded bag: offline through the agent (actions printed and written as
//! NavAction into a new bag) and replayed onto DDS topics at a scaled rate.
//! Needs the zsel_play binary built (scripts/test.sh builds every binary first).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use zsel_e2e::check_rrd;
use zsel_msgs::builtin_interfaces::Time;
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::std_msgs::{Header, String as RosString};
use zsel_msgs::NavAction;
use zsel_node::bag::{BagReader, BagWriter, Qos};

const T0: u64 = 1_765_000_000_000_000_000;
const FRAMES: usize = 30;

fn zsel_play() -> PathBuf {
    // target/release/deps/<this test> → target/release/zsel_play
    let exe = std::env::current_exe().unwrap();
    let bin = exe
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .join("zsel_play");
    assert!(
        bin.exists(),
        "{} is missing: build it first (cargo build --release -p zsel_node --bins)",
        bin.display()
    );
    bin
}

fn out_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("zsel_bag_play_{}_{test}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stamp(t: u64) -> Header {
    Header::new(
        Time {
            sec: (t / 1_000_000_000) as i32,
            nanosec: (t % 1_000_000_000) as u32,
        },
        "camera",
    )
}

/// A robot-like bag: a label goal, then camera frames at 10 Hz under a namespace.
fn robot_bag(path: &Path) {
    robot_bag_with(path, true);
}

/// A robot-like bag, with or without a goal topic.
fn robot_bag_with(path: &Path, goal: bool) {
    let mut bag = BagWriter::create(path).unwrap();
    if goal {
        let label = RosString::new("sofa");
        bag.write("/robot/goal/label", &label, T0, &Qos::LATCHED)
            .unwrap();
    }
    for i in 0..FRAMES {
        let t = T0 + 1_000_000 + i as u64 * 100_000_000;
        let data = (0..64 * 48 * 3)
            .map(|p| ((p * 13 + i * 7) % 251) as u8)
            .collect();
        let image = Image::rgb8(stamp(t), 64, 48, data);
        bag.write("/robot/camera/image_raw", &image, t, &Qos::SENSOR_DATA)
            .unwrap();
    }
    bag.finish().unwrap();
}

#[test]
fn offline_agent_playback_writes_and_prints_one_action_per_frame() {
    let dir = out_dir("agent");
    let input = dir.join("robot.mcap");
    let actions = dir.join("actions.mcap");
    let rrd = dir.join("playback.rrd");
    robot_bag(&input);
    let out = Command::new(zsel_play())
        .args([
            "agent",
            input.to_str().unwrap(),
            "--init-seed",
            "7",
            "--resolution",
            "64",
            "--out",
        ])
        .arg(&actions)
        .arg("--rerun")
        .arg(&rrd)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("goal label on /robot/goal/label"),
        "{stdout}"
    );

    let reader = BagReader::open(&actions).unwrap();
    let topic = reader
        .topic("/robot/action")
        .expect("actions on the robot's namespace");
    assert_eq!(topic.type_name, "zsel_msgs/msg/NavAction");
    let navs: Vec<NavAction> = reader
        .messages()
        .unwrap()
        .map(|m| m.unwrap().decode().unwrap())
        .collect();
    // One action per frame until the first STOP (then the agent idles until a new goal).
    let stop = navs.iter().position(|n| n.action == NavAction::STOP);
    assert_eq!(navs.len(), stop.map_or(FRAMES, |s| s + 1), "{stdout}");
    let printed = stdout.lines().filter(|l| l.contains(" step ")).count();
    assert_eq!(printed, navs.len(), "{stdout}");
    for (i, nav) in navs.iter().enumerate() {
        let t = T0 + 1_000_000 + i as u64 * 100_000_000;
        assert_eq!(nav.header, stamp(t), "action {i} answers frame {i}");
        assert_eq!(nav.step as usize, i + 1);
        assert_eq!(nav.goal_modality, "label");
        let sum: f32 = nav.probabilities.iter().sum();
        assert!((sum - 1.0).abs() < 1e-4, "probabilities sum to {sum}");
        assert_eq!(nav.action_name, nav.action().unwrap().name());
    }
    let (ok, out) = check_rrd(
        &rrd,
        &[
            "/camera",
            "/goal/label",
            "/policy/value",
            "/policy/probs/STOP",
            "/policy/action",
        ],
    );
    assert!(ok, "{out}");
}

#[test]
fn a_goal_from_the_command_line_drives_a_bag_without_goal_topics() {
    let dir = out_dir("cli_goal");
    let input = dir.join("camera_only.mcap");
    let actions = dir.join("actions.mcap");
    robot_bag_with(&input, false);
    let run = |label: &str| {
        Command::new(zsel_play())
            .args([
                "agent",
                input.to_str().unwrap(),
                "--init-seed",
                "3",
                "--resolution",
                "64",
            ])
            .args(["--goal-label", label, "--out"])
            .arg(&actions)
            .output()
            .unwrap()
    };
    let out = run("couch");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let n = BagReader::open(&actions)
        .unwrap()
        .topic("/robot/action")
        .unwrap()
        .message_count;
    assert!(n >= 1 && n as usize <= FRAMES, "{n} actions\n{stdout}");
    // An unknown label is refused, naming it.
    let out = run("spaceship");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("spaceship"), "{stderr}");
}

#[test]
fn offline_playback_refuses_bad_options_clearly() {
    let out = Command::new(zsel_play())
        .args(["agent", "x.mcap"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--model DIR or --init-seed"));
    let out = Command::new(zsel_play())
        .args(["info", "/nonexistent/bag.mcap"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/bag.mcap"));
}

#[test]
fn replay_onto_dds_at_a_scaled_rate() {
    use ros2_client::{
        Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
    };

    let dir = out_dir("publish");
    let input = dir.join("robot.mcap");
    robot_bag(&input);
    // A domain of its own so parallel tests and other runs do not interfere.
    let domain = 100 + (std::process::id() % 100) as u16;
    let context = Context::with_options(ContextOptions::new().domain_id(domain)).unwrap();
    let mut node = context
        .new_node(
            NodeName::new("/", "bag_listener").unwrap(),
            NodeOptions::new(),
        )
        .unwrap();
    let qos = QosProfile::subscription_default().reliability_best_effort();
    let topic = node
        .create_topic(
            &Name::new("/robot/camera", "image_raw").unwrap(),
            MessageTypeName::new("sensor_msgs", "Image"),
            &qos,
        )
        .unwrap();
    let subscription = node.create_subscription::<Image>(&topic, None).unwrap();

    let mut child = Command::new(zsel_play())
        .args([
            "publish",
            input.to_str().unwrap(),
            "--rate",
            "2",
            "--delay-ms",
            "1500",
            "--topics",
            "/robot/camera/image_raw",
        ])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .spawn()
        .unwrap();
    let mut received: Vec<(Instant, Image)> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(15);
    while received.len() < FRAMES && Instant::now() < deadline {
        match subscription.take() {
            Ok(Some((image, _info))) => received.push((Instant::now(), image)),
            Ok(None) => std::thread::sleep(Duration::from_millis(2)),
            Err(e) => panic!("subscription: {e:?}"),
        }
    }
    let status = child.wait().unwrap();
    assert!(status.success());
    // Best effort over loopback: nearly every frame arrives, byte-identical to the recording.
    assert!(
        received.len() >= FRAMES - 3,
        "{} of {FRAMES} frames received",
        received.len()
    );
    for (_, image) in &received {
        let i = ((image.header.stamp.as_nanos() as u64 - T0 - 1_000_000) / 100_000_000) as usize;
        let data: Vec<u8> = (0..64 * 48 * 3)
            .map(|p| ((p * 13 + i * 7) % 251) as u8)
            .collect();
        assert_eq!(
            (image.width, image.height, image.encoding.as_str()),
            (64, 48, "rgb8")
        );
        assert_eq!(image.data, data, "frame {i}");
    }
    // Recorded 100 ms apart, replayed at rate 2: 50 ms apart.
    let (first, last) = (&received[0], &received[received.len() - 1]);
    let frames_between =
        ((last.1.header.stamp.as_nanos() - first.1.header.stamp.as_nanos()) / 100_000_000) as f64;
    let per_frame = (last.0 - first.0).as_secs_f64() / frames_between;
    assert!(
        (0.035..0.075).contains(&per_frame),
        "{per_frame:.4} s per frame at rate 2 (recorded 0.1 s)"
    );
}
