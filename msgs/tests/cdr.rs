//! CDR wire form of the message types: hand-computed bytes for standard messages (what any
//! ROS 2 middleware puts on the wire after the 4-byte encapsulation header) and round trips.

use byteorder::LittleEndian;
use serde::{de::DeserializeOwned, Serialize};
use std::fmt::Debug;
use zsel_msgs::builtin_interfaces::Time;
use zsel_msgs::geometry_msgs::{Point, Pose, PoseStamped, Quaternion, Twist, Vector3};
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::std_msgs::{self, Header};
use zsel_msgs::{
    Action, AudioClip, EpisodeInfo, EpisodeResult, GoalModality, NavAction, NavStatus,
};

fn encode<T: Serialize>(value: &T) -> Vec<u8> {
    cdr_encoding::to_vec::<T, LittleEndian>(value).expect("CDR encoding")
}

fn round_trip<T: Serialize + DeserializeOwned + PartialEq + Debug>(value: &T) {
    let bytes = encode(value);
    let (back, used) = cdr_encoding::from_bytes::<T, LittleEndian>(&bytes).expect("CDR decoding");
    assert_eq!(used, bytes.len());
    assert_eq!(&back, value);
}

#[test]
fn std_string_matches_hand_computed_bytes() {
    // uint32 length including the terminating NUL, the bytes, the NUL.
    let bytes = encode(&std_msgs::String::new("chair"));
    assert_eq!(bytes, [6, 0, 0, 0, b'c', b'h', b'a', b'i', b'r', 0]);
}

#[test]
fn image_matches_hand_computed_bytes() {
    let img = Image::rgb8(
        Header::new(Time { sec: 1, nanosec: 2 }, "cam"),
        2,
        1,
        vec![10, 11, 12, 20, 21, 22],
    );
    let bytes = encode(&img);
    #[rustfmt::skip]
    let expected: Vec<u8> = vec![
        1, 0, 0, 0,                      // header.stamp.sec
        2, 0, 0, 0,                      // header.stamp.nanosec
        4, 0, 0, 0, b'c', b'a', b'm', 0, // header.frame_id
        1, 0, 0, 0,                      // height
        2, 0, 0, 0,                      // width
        5, 0, 0, 0, b'r', b'g', b'b', b'8', 0, // encoding (offset 24..33)
        0,                               // is_bigendian (offset 33)
        0, 0,                            // padding to align step at 36
        6, 0, 0, 0,                      // step
        6, 0, 0, 0,                      // data length
        10, 11, 12, 20, 21, 22,          // data
    ];
    assert_eq!(bytes, expected);
    round_trip(&img);
}

#[test]
fn twist_is_six_doubles() {
    let t = Twist {
        linear: Vector3 {
            x: 0.25,
            y: 0.0,
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: -0.5,
        },
    };
    let bytes = encode(&t);
    assert_eq!(bytes.len(), 48);
    assert_eq!(&bytes[0..8], &0.25f64.to_le_bytes());
    assert_eq!(&bytes[40..48], &(-0.5f64).to_le_bytes());
    round_trip(&t);
}

#[test]
fn nav_action_layout() {
    let a = NavAction::new(
        Header::new(Time { sec: 7, nanosec: 0 }, ""),
        Action::TurnLeft,
        [0.1, 0.2, 0.3, 0.4],
        -1.5,
        9,
        GoalModality::Label,
    );
    let bytes = encode(&a);
    // stamp (8) + frame_id "" (4 + 1 NUL) = 13, action u8 at 13, padding to 16,
    // action_name "TURN_LEFT" (4 + 10) = 30, padding to 32, probabilities 4 x f32 with no
    // length prefix (fixed array) 32..48, value 48..52, step 52..56, goal_modality "label".
    assert_eq!(bytes[13], 2);
    assert_eq!(&bytes[16..20], &10u32.to_le_bytes());
    assert_eq!(&bytes[20..30], b"TURN_LEFT\0");
    assert_eq!(&bytes[32..36], &0.1f32.to_le_bytes());
    assert_eq!(&bytes[44..48], &0.4f32.to_le_bytes());
    assert_eq!(&bytes[48..52], &(-1.5f32).to_le_bytes());
    assert_eq!(&bytes[52..56], &9u32.to_le_bytes());
    assert_eq!(&bytes[56..60], &6u32.to_le_bytes());
    assert_eq!(&bytes[60..66], b"label\0");
    assert_eq!(bytes.len(), 66);
    round_trip(&a);
    assert_eq!(a.action(), Some(Action::TurnLeft));
}

#[test]
fn audio_clip_samples_are_a_float_sequence() {
    let clip = AudioClip {
        header: Header::default(),
        sample_rate: 16000,
        channels: 1,
        samples: vec![0.5, -0.25],
    };
    let bytes = encode(&clip);
    // stamp 8 + frame_id "" 5 = 13, pad to 16, rate 16..20, channels 20..22, pad to 24,
    // length 24..28, samples 28..36.
    assert_eq!(&bytes[16..20], &16000u32.to_le_bytes());
    assert_eq!(&bytes[20..22], &1u16.to_le_bytes());
    assert_eq!(&bytes[24..28], &2u32.to_le_bytes());
    assert_eq!(&bytes[28..32], &0.5f32.to_le_bytes());
    assert_eq!(bytes.len(), 36);
    round_trip(&clip);
}

#[test]
fn every_type_round_trips() {
    let header = Header::new(
        Time {
            sec: 123,
            nanosec: 456_789,
        },
        "map",
    );
    round_trip(&header);
    round_trip(&Time {
        sec: -3,
        nanosec: 999_999_999,
    });
    round_trip(&PoseStamped {
        header: header.clone(),
        pose: Pose {
            position: Point {
                x: 1.0,
                y: -2.0,
                z: 0.0,
            },
            orientation: Quaternion::from_yaw(0.7),
        },
    });
    round_trip(&NavStatus {
        header: header.clone(),
        state: NavStatus::ERROR,
        goal_modality: "audio".into(),
        goal_id: 3,
        steps: 17,
        inference_ms: 12.5,
        message: "camera silent for 2.0 s".into(),
    });
    round_trip(&EpisodeInfo {
        header: header.clone(),
        index: 4,
        episode_id: "val-0004".into(),
        scene: "house-17".into(),
        task: "objectnav".into(),
        goal_modality: "label".into(),
        goal: "toilet".into(),
        start_pose: Pose::default(),
        start_distance: 4.25,
        max_steps: 500,
    });
    round_trip(&EpisodeResult {
        header,
        index: 4,
        episode_id: "val-0004".into(),
        scene: "house-17".into(),
        task: "objectnav".into(),
        goal_modality: "label".into(),
        goal: "toilet".into(),
        success: true,
        spl: 0.8,
        soft_spl: 0.9,
        steps: 31,
        path_length: 5.25,
        distance_to_goal: 0.5,
        stopped: true,
        collisions: 2,
        message: String::new(),
    });
}

#[test]
fn quaternion_yaw_round_trips() {
    for yaw in [-3.0, -1.0, 0.0, 0.5, 3.1] {
        assert!((Quaternion::from_yaw(yaw).yaw() - yaw).abs() < 1e-12);
    }
}
