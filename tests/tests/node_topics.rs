//! The navigation node as a separate process over real DDS, with this test playing the robot
//! and the user from its own DDS participant: goals in every modality (switching between
//! them), STOP idling, malformed input refused with a status while the node keeps running,
//! the parameter file and `ros2 param get/set` services, and the camera watchdog with cmd_vel.
//! The model is a seeded random one: plumbing, not navigation quality.

use ros2_client::rcl_interfaces::{
    GetParametersRequest, GetParametersResponse, SetParametersRequest, SetParametersResponse,
};
use ros2_client::{Parameter, ParameterValue, Publisher, Subscription};
use std::path::{Path, PathBuf};
use std::time::Duration;
use zsel_e2e::{bin_path, fixture_model, recv_until, scratch_dir, unique_domain, Peer, Proc};
use zsel_msgs::builtin_interfaces::Time;
use zsel_msgs::geometry_msgs::Twist;
use zsel_msgs::ros::qos;
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::std_msgs::{self, Header};
use zsel_msgs::{AudioClip, NavAction, NavState, NavStatus};

const WAIT: Duration = Duration::from_secs(20);

/// A node under test and the peer talking to it, in namespace `ns` ("" = root).
struct Rig {
    peer: Peer,
    node: Proc,
    ns: String,
    frames: Publisher<Image>,
    actions: Subscription<NavAction>,
    status: Subscription<NavStatus>,
    next_sec: i32,
    _dir: PathBuf,
}

fn model(dir: &Path) -> PathBuf {
    fixture_model(&dir.join("model"), 64, 11).unwrap()
}

impl Rig {
    fn start(tag: &str, ns: &str, extra: &[&str]) -> Rig {
        let dir = scratch_dir(tag);
        let model = model(&dir);
        let domain = unique_domain();
        let mut args = vec!["--model".to_string(), model.display().to_string()];
        args.extend(extra.iter().map(|s| s.to_string()));
        if !ns.is_empty() {
            args.extend(["--ros-args", "-r"].map(String::from));
            args.push(format!("__ns:={ns}"));
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let node = Proc::spawn(&bin_path("zsel_node"), &args, domain, &dir).unwrap();
        let mut peer = Peer::new(domain, "robot").unwrap();
        let t = |name: &str| format!("{ns}/{name}");
        let frames = peer
            .publisher::<Image>(&t("camera/image_raw"), &qos::sensor_data())
            .unwrap();
        let actions = peer
            .subscription::<NavAction>(&t("action"), &qos::reliable_depth(100))
            .unwrap();
        let status = peer
            .subscription::<NavStatus>(&t("status"), &qos::reliable_depth(100))
            .unwrap();
        let mut rig = Rig {
            peer,
            node,
            ns: ns.to_string(),
            frames,
            actions,
            status,
            next_sec: 1,
            _dir: dir,
        };
        rig.status_where(|_| true, "any status (the node is up)");
        rig
    }

    fn topic(&self, name: &str) -> String {
        format!("{}/{name}", self.ns)
    }

    fn goal_pub<M: zsel_msgs::RosMessage>(&mut self, name: &str) -> Publisher<M> {
        let t = self.topic(name);
        self.peer.publisher::<M>(&t, &qos::goal()).unwrap()
    }

    /// The first status `want` accepts, or a failure with the node's output.
    fn status_where(&mut self, want: impl FnMut(&NavStatus) -> bool, what: &str) -> NavStatus {
        match recv_until(&self.status, WAIT, want) {
            Some(s) => s,
            None => panic!(
                "no status with {what} within {WAIT:?}\n{}",
                self.node.output()
            ),
        }
    }

    fn frame(&mut self, encoding: &str, w: u32, h: u32) -> Image {
        self.next_sec += 1;
        let bpp = if encoding == "mono8" { 1 } else { 3 };
        let data = (0..w * h * bpp).map(|i| (i * 7 % 251) as u8).collect();
        let mut img = Image::rgb8(
            Header::new(
                Time {
                    sec: self.next_sec,
                    nanosec: 0,
                },
                "camera",
            ),
            w,
            h,
            data,
        );
        img.encoding = encoding.into();
        img.step = w * bpp;
        img
    }

    /// Sends a frame (again every 300 ms, frames are best effort) until its action comes.
    fn act(&mut self) -> NavAction {
        let f = self.frame("rgb8", 96, 72);
        for _ in 0..60 {
            self.frames.publish(f.clone()).unwrap();
            if let Some(a) = recv_until(&self.actions, Duration::from_millis(300), |a| {
                a.header.stamp == f.header.stamp
            }) {
                return a;
            }
        }
        panic!(
            "no action for frame {:?}\n{}",
            f.header.stamp,
            self.node.output()
        );
    }

    /// Sends a frame and checks that no action answers it within `wait`.
    fn no_action(&mut self, wait: Duration) {
        let f = self.frame("rgb8", 96, 72);
        self.frames.publish(f.clone()).unwrap();
        let a = recv_until(&self.actions, wait, |a| a.header.stamp == f.header.stamp);
        assert!(a.is_none(), "unexpected action {a:?}");
    }
}

fn image_goal(encoding: &str, w: u32, h: u32) -> Image {
    let bpp = if encoding == "mono8" { 1 } else { 3 };
    let mut img = Image::rgb8(
        Header::default(),
        w,
        h,
        (0..w * h * bpp).map(|i| (i % 200) as u8).collect(),
    );
    img.encoding = encoding.into();
    img.step = w * bpp;
    img
}

fn tone(rate: u32, seconds: f32, channels: u16) -> AudioClip {
    let n = (rate as f32 * seconds) as usize * channels as usize;
    AudioClip {
        header: Header::default(),
        sample_rate: rate,
        channels,
        samples: (0..n).map(|i| 0.3 * (i as f32 * 0.05).sin()).collect(),
    }
}

#[test]
fn goals_switch_between_modalities_in_a_namespace() {
    let mut rig = Rig::start("switch", "/robot1", &[]);
    let label = rig.goal_pub::<std_msgs::String>("goal/label");
    let image = rig.goal_pub::<Image>("goal/image");
    let sketch = rig.goal_pub::<Image>("goal/sketch");
    let edgemap = rig.goal_pub::<Image>("goal/edgemap");
    let audio = rig.goal_pub::<AudioClip>("goal/audio");
    type Publish<'a> = Box<dyn Fn() + 'a>;
    let steps: [(&str, Publish); 6] = [
        (
            "label",
            Box::new(|| label.publish(std_msgs::String::new("sofa")).unwrap()),
        ),
        (
            "image",
            Box::new(|| image.publish(image_goal("rgb8", 80, 60)).unwrap()),
        ),
        (
            "sketch",
            Box::new(|| sketch.publish(image_goal("mono8", 64, 64)).unwrap()),
        ),
        (
            "audio",
            Box::new(|| audio.publish(tone(16000, 1.0, 2)).unwrap()),
        ),
        (
            "edgemap",
            Box::new(|| edgemap.publish(image_goal("mono8", 64, 64)).unwrap()),
        ),
        (
            "label",
            Box::new(|| label.publish(std_msgs::String::new("restroom")).unwrap()),
        ),
    ];
    for (k, (modality, send)) in steps.iter().enumerate() {
        send();
        let id = k as u32 + 1;
        let s = rig.status_where(|s| s.goal_id == id, &format!("goal_id {id}"));
        assert_eq!(s.goal_modality, *modality, "{s:?}");
        assert_eq!(s.nav_state(), Some(NavState::Navigating), "{s:?}");
        let a = rig.act();
        assert_eq!(a.goal_modality, *modality);
        assert_eq!(a.step, 1, "a new goal starts a new episode");
        assert_eq!(
            a.header.frame_id, "camera",
            "the action carries the frame's header"
        );
        assert!((a.probabilities.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        assert_eq!(a.action_name, a.action().unwrap().name());
    }
}

#[test]
fn after_stop_the_node_idles_until_the_next_goal() {
    // Seeded sampling makes an untrained policy choose STOP within a few steps.
    let mut rig = Rig::start(
        "stop",
        "",
        &["-p", "action_selection=sampled", "-p", "sample_seed=3"],
    );
    let label = rig.goal_pub::<std_msgs::String>("goal/label");
    label.publish(std_msgs::String::new("kitchen")).unwrap();
    rig.status_where(|s| s.goal_id == 1, "goal 1");
    let mut stopped = false;
    for step in 1..=200 {
        let a = rig.act();
        assert_eq!(a.step, step);
        if a.action == NavAction::STOP {
            stopped = true;
            break;
        }
    }
    assert!(stopped, "no STOP in 200 sampled steps");
    rig.status_where(
        |s| s.nav_state() == Some(NavState::Stopped),
        "state STOPPED",
    );
    rig.no_action(Duration::from_millis(800));
    label.publish(std_msgs::String::new("bedroom")).unwrap();
    rig.status_where(
        |s| s.goal_id == 2 && s.nav_state() == Some(NavState::Navigating),
        "goal 2",
    );
    assert_eq!(rig.act().step, 1);
}

#[test]
fn malformed_input_is_refused_with_a_status_and_the_node_keeps_running() {
    let mut rig = Rig::start("malformed", "", &[]);
    let label = rig.goal_pub::<std_msgs::String>("goal/label");
    let image = rig.goal_pub::<Image>("goal/image");
    let audio = rig.goal_pub::<AudioClip>("goal/audio");

    let refused = |rig: &mut Rig, topic: &str, needle: &str| {
        let s = rig.status_where(
            |s| s.message.contains("refused") && s.message.contains(needle),
            needle,
        );
        assert_eq!(s.nav_state(), Some(NavState::Error), "{s:?}");
        assert!(s.message.contains(topic), "{s:?}");
        assert_eq!(s.goal_id, 0, "a refused goal is not accepted");
    };
    image.publish(image_goal("yuv422", 8, 8)).unwrap();
    refused(&mut rig, "goal/image", "yuv422");
    let mut empty = image_goal("rgb8", 0, 0);
    empty.data.clear();
    image.publish(empty).unwrap();
    refused(&mut rig, "goal/image", "0x0");
    label.publish(std_msgs::String::new("spaceship")).unwrap();
    refused(&mut rig, "goal/label", "spaceship");
    let mut nan = tone(16000, 0.5, 1);
    nan.samples[100] = f32::NAN;
    audio.publish(nan).unwrap();
    refused(&mut rig, "goal/audio", "NaN");
    rig.no_action(Duration::from_millis(500));

    // Still alive: a good goal is taken and frames are answered; bad frames are refused.
    label.publish(std_msgs::String::new("television")).unwrap();
    rig.status_where(|s| s.goal_id == 1, "goal 1 after the refusals");
    rig.act();
    let bad = rig.frame("yuv422", 16, 16);
    rig.frames.publish(bad).unwrap();
    let s = rig.status_where(
        |s| s.message.contains("camera/image_raw"),
        "a refused frame",
    );
    assert!(s.message.contains("yuv422"), "{s:?}");
    let mut zero = rig.frame("rgb8", 16, 16);
    zero.width = 0;
    zero.height = 0;
    zero.data.clear();
    rig.frames.publish(zero).unwrap();
    rig.status_where(
        |s| s.message.contains("camera/image_raw") && s.message.contains("0x0"),
        "a zero-size frame",
    );
    rig.act();
    assert!(
        rig.node.try_status().is_none(),
        "the node must keep running\n{}",
        rig.node.output()
    );
}

#[test]
fn camera_silence_raises_error_and_zeroes_cmd_vel() {
    let mut rig = Rig::start(
        "watchdog",
        "",
        &[
            "--ros-args",
            "-p",
            "cmd_vel.enabled:=true",
            "-p",
            "camera_timeout:=0.6",
        ],
    );
    let cmd_vel = rig
        .peer
        .subscription::<Twist>("cmd_vel", &qos::reliable_depth(100))
        .unwrap();
    let label = rig.goal_pub::<std_msgs::String>("goal/label");
    label.publish(std_msgs::String::new("chair")).unwrap();
    rig.status_where(|s| s.goal_id == 1, "goal 1");
    let a = rig.act();
    let moving = recv_until(&cmd_vel, WAIT, |_| true).expect("a cmd_vel for the action");
    match a.action {
        NavAction::MOVE_FORWARD => assert!(moving.linear.x > 0.0),
        NavAction::TURN_LEFT => assert!(moving.angular.z > 0.0),
        NavAction::TURN_RIGHT => assert!(moving.angular.z < 0.0),
        _ => assert_eq!(moving, Twist::default()),
    }
    let s = rig.status_where(
        |s| s.nav_state() == Some(NavState::Error),
        "ERROR after silence",
    );
    assert!(s.message.contains("no camera frame"), "{s:?}");
    assert_eq!(
        recv_until(&cmd_vel, WAIT, |t| *t == Twist::default()),
        Some(Twist::default())
    );
    rig.act();
    rig.status_where(
        |s| s.nav_state() != Some(NavState::Error),
        "recovery when frames return",
    );
}

/// Calls a parameter service of `/zsel_node` (resending until answered, see
/// [`Peer::call_service`]); a failure carries the node's output.
fn call<Req: ros2_client::Message + Clone + 'static, Resp: ros2_client::Message + 'static>(
    rig: &mut Rig,
    service: &str,
    kind: &str,
    req: Req,
) -> Resp {
    rig.peer
        .call_service("/zsel_node", service, ("rcl_interfaces", kind), req, WAIT)
        .unwrap_or_else(|e| panic!("{e:#}\n{}", rig.node.output()))
}

#[test]
fn parameter_file_and_param_services() {
    let dir = scratch_dir("params_file");
    let params = dir.join("nav.yaml");
    std::fs::write(
        &params,
        "/**:\n  ros__parameters:\n    camera_timeout: 7.5\nzsel_node:\n  ros__parameters:\n    action_selection: sampled\n",
    )
    .unwrap();
    let p = params.display().to_string();
    let mut rig = Rig::start("params", "", &["--params-file", &p]);
    let get: GetParametersResponse = call(
        &mut rig,
        "get_parameters",
        "GetParameters",
        GetParametersRequest {
            names: vec![
                "action_selection".into(),
                "camera_timeout".into(),
                "enabled".into(),
            ],
        },
    );
    let values: Vec<ParameterValue> = get.values.into_iter().map(ParameterValue::from).collect();
    assert_eq!(
        values,
        vec![
            ParameterValue::String("sampled".into()),
            ParameterValue::Double(7.5),
            ParameterValue::Boolean(true)
        ]
    );
    let set = |name: &str, value: ParameterValue| SetParametersRequest {
        parameter: vec![Parameter {
            name: name.into(),
            value,
        }
        .into()],
    };
    let r: SetParametersResponse = call(
        &mut rig,
        "set_parameters",
        "SetParameters",
        set("camera_timeout", ParameterValue::Double(1.0)),
    );
    assert!(
        !r.results[0].successful && r.results[0].reason.contains("fixed at start"),
        "{:?}",
        r.results
    );
    let r: SetParametersResponse = call(
        &mut rig,
        "set_parameters",
        "SetParameters",
        set("action_selection", ParameterValue::String("random".into())),
    );
    assert!(!r.results[0].successful, "{:?}", r.results);
    let r: SetParametersResponse = call(
        &mut rig,
        "set_parameters",
        "SetParameters",
        set("enabled", ParameterValue::Boolean(false)),
    );
    assert!(r.results[0].successful, "{:?}", r.results);
    rig.status_where(|s| s.message.contains("disabled"), "disabled");
    let label = rig.goal_pub::<std_msgs::String>("goal/label");
    label.publish(std_msgs::String::new("bed")).unwrap();
    rig.status_where(|s| s.goal_id == 1, "goal 1");
    rig.no_action(Duration::from_millis(800));
    let r: SetParametersResponse = call(
        &mut rig,
        "set_parameters",
        "SetParameters",
        set("enabled", ParameterValue::Boolean(true)),
    );
    assert!(r.results[0].successful);
    rig.act();
}

#[test]
fn bad_parameter_files_stop_the_node_naming_file_and_key() {
    let dir = scratch_dir("bad_params");
    let model = model(&dir);
    let cases = [
        (
            "unknown.yaml",
            "zsel_node:\n  ros__parameters:\n    camera_timout: 2.0\n",
            "camera_timout",
        ),
        (
            "type.yaml",
            "/**:\n  ros__parameters:\n    enabled: sometimes\n",
            "enabled",
        ),
        (
            "syntax.yaml",
            "/**:\n  ros__parameters:\n    enabled: [true\n",
            "invalid YAML",
        ),
    ];
    for (file, text, key) in cases {
        let path = dir.join(file);
        std::fs::write(&path, text).unwrap();
        let args = [
            "--model",
            model.to_str().unwrap(),
            "--params-file",
            path.to_str().unwrap(),
        ];
        let mut node = Proc::spawn(&bin_path("zsel_node"), &args, unique_domain(), &dir).unwrap();
        let status = node.wait(Duration::from_secs(30)).unwrap();
        assert_eq!(status.code(), Some(1), "{}", node.output());
        let err = node.stderr();
        assert!(err.contains(file) && err.contains(key), "{err}");
    }
    // A missing model directory is named, with where the weights should come from.
    let mut node = Proc::spawn(
        &bin_path("zsel_node"),
        &["--model", "/nonexistent/zsel-model"],
        unique_domain(),
        &dir,
    )
    .unwrap();
    assert_eq!(node.wait(Duration::from_secs(30)).unwrap().code(), Some(1));
    assert!(
        node.stderr().contains("/nonexistent/zsel-model"),
        "{}",
        node.stderr()
    );
}

#[test]
fn record_and_rerun_capture_what_the_node_received_and_published() {
    let dir = scratch_dir("record");
    let bag = dir.join("nav.mcap");
    let rrd = dir.join("nav.rrd");
    let (b, r) = (bag.display().to_string(), rrd.display().to_string());
    let mut rig = Rig::start("record", "/r2", &["--record", &b, "--rerun", &r]);
    let label = rig.goal_pub::<std_msgs::String>("goal/label");
    label.publish(std_msgs::String::new("toilet")).unwrap();
    rig.status_where(|s| s.goal_id == 1, "goal 1");
    let sent: Vec<NavAction> = (0..3).map(|_| rig.act()).collect();
    let status = rig
        .node
        .stop(Duration::from_secs(10))
        .expect("the node exits on SIGTERM");
    assert!(status.success(), "{}", rig.node.output());
    let reader = zsel_node::bag::BagReader::open(&bag)
        .unwrap_or_else(|e| panic!("{e}\n{}", rig.node.output()));
    let count = |t: &str| reader.topic(t).map_or(0, |t| t.message_count);
    assert_eq!(count("/r2/goal/label"), 1);
    assert!(count("/r2/camera/image_raw") >= 3);
    assert!(count("/r2/status") >= 1);
    let mut recorded = Vec::new();
    for m in reader.messages().unwrap() {
        let m = m.unwrap();
        if &*m.topic == "/r2/action" {
            recorded.push(m.decode::<NavAction>().unwrap());
        }
    }
    for a in &sent {
        assert!(recorded.contains(a), "action {:?} recorded", a.header.stamp);
    }
    assert!(
        std::fs::metadata(&rrd)
            .map(|m| m.len() > 0)
            .unwrap_or(false),
        "rerun recording written"
    );
}
