//! Simulator data → ROS messages: rendered frames, goals by modality, poses, episode records.

use zsel_msgs::builtin_interfaces::Time;
use zsel_msgs::geometry_msgs::{Point, Pose as PoseMsg, Quaternion};
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::std_msgs::{self, Header};
use zsel_msgs::AudioClip;
use zsel_sim_bridge::goal::GoalData;
use zsel_sim_bridge::scene::Pose;

/// A goal as the message its topic carries.
pub enum GoalOut {
    /// goal/image, goal/sketch, goal/edgemap.
    Image(Image),
    /// goal/label.
    Label(std_msgs::String),
    /// goal/audio.
    Audio(AudioClip),
}

/// The message for a goal.
pub fn goal_message(goal: &GoalData, header: Header) -> GoalOut {
    match goal {
        GoalData::Image(img) => GoalOut::Image(Image::rgb8(
            header,
            img.width(),
            img.height(),
            img.as_raw().clone(),
        )),
        GoalData::Sketch(img) | GoalData::Edgemap(img) => GoalOut::Image(Image::mono8(
            header,
            img.width(),
            img.height(),
            img.as_raw().clone(),
        )),
        GoalData::Label(label) => GoalOut::Label(std_msgs::String::new(label.name())),
        GoalData::Audio(clip) => GoalOut::Audio(AudioClip {
            header,
            sample_rate: clip.sample_rate,
            channels: 1,
            samples: clip.samples.clone(),
        }),
    }
}

/// A packed rgb8 camera frame.
pub fn camera_image(rgb: &[u8], width: usize, height: usize, stamp: Time, frame_id: &str) -> Image {
    Image::rgb8(
        Header::new(stamp, frame_id),
        width as u32,
        height as u32,
        rgb.to_vec(),
    )
}

/// A floor-plane pose as geometry_msgs/Pose (z up, yaw = heading).
pub fn pose_message(pose: &Pose) -> PoseMsg {
    PoseMsg {
        position: Point {
            x: pose.position.x as f64,
            y: pose.position.y as f64,
            z: 0.0,
        },
        orientation: Quaternion::from_yaw(pose.heading as f64),
    }
}

/// Stamps that strictly increase (two frames never share one, so actions match frames).
#[derive(Default)]
pub struct StampClock {
    last: i64,
}

impl StampClock {
    /// Wall-clock now, bumped by 1 ns past the previous stamp if needed.
    pub fn next(&mut self) -> Time {
        let now = Time::now().as_nanos().max(self.last + 1);
        self.last = now;
        Time {
            sec: (now / 1_000_000_000) as i32,
            nanosec: (now % 1_000_000_000) as u32,
        }
    }
}
