//! zsel_msgs: ROS 2 wire types for zsel (serde structs whose CDR encoding is identical to the
//! ROS 2 messages of the same name) and the shared action / goal vocabulary.

#[macro_use]
mod definition;

pub mod builtin_interfaces;
pub mod edgemap;
pub mod geometry_msgs;
#[cfg(feature = "ros")]
pub mod ros;
pub mod sensor_msgs;
pub mod std_msgs;
pub mod vocab;

mod audio_clip;
mod episode_info;
mod episode_result;
mod nav_action;
mod nav_status;

pub use audio_clip::AudioClip;
pub use episode_info::EpisodeInfo;
pub use episode_result::EpisodeResult;
pub use nav_action::NavAction;
pub use nav_status::{NavState, NavStatus};
pub use vocab::{Action, GoalLabel, GoalModality, ObjectCategory, RoomType, UnknownName};

use serde::{de::DeserializeOwned, Serialize};

/// A ROS 2 message type: its serde form is its CDR form, and it knows its names and definition.
pub trait RosMessage: Serialize + DeserializeOwned + Clone + Send + 'static {
    /// ROS 2 type name, `package/msg/Name` (as rosbag2 and `ros2 topic` write it).
    const TYPE_NAME: &'static str;
    /// The full `.msg` text with every dependency appended in rosbag2's `ros2msg` layout
    /// (each dependency after a line of 80 `=` and `MSG: package/Name`).
    const DEFINITION: &'static str;

    /// The DDS type name under ROS 2 name mangling: `package::msg::dds_::Name_`.
    fn dds_type_name() -> String {
        let mut parts = Self::TYPE_NAME.split('/');
        let (pkg, kind, name) = (
            parts.next().unwrap_or(""),
            parts.next().unwrap_or("msg"),
            parts.next().unwrap_or(""),
        );
        format!("{pkg}::{kind}::dds_::{name}_")
    }
}
