//! std_msgs: Header (stamp + frame id, inside every stamped message) and String (label goals).

use crate::builtin_interfaces::Time;
use serde::{Deserialize, Serialize};

/// std_msgs/Header: when the data was taken and in which coordinate frame.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: std::string::String,
}

impl Header {
    /// A header with this stamp and frame id.
    pub fn new(stamp: Time, frame_id: impl Into<std::string::String>) -> Header {
        Header {
            stamp,
            frame_id: frame_id.into(),
        }
    }
}

/// std_msgs/String: one string (the label-goal message, as `ros2 topic pub` sends it).
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct String {
    pub data: std::string::String,
}

impl String {
    /// A String message holding `data`.
    pub fn new(data: impl Into<std::string::String>) -> String {
        String { data: data.into() }
    }
}

ros_message!(Header, std_msgs / Header, builtin_interfaces / Time);
ros_message!(String, std_msgs / String);
