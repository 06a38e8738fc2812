//! zsel_msgs/EpisodeInfo: the start of a simulated episode (simulator node → anyone listening).

use crate::geometry_msgs::Pose;
use crate::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// zsel_msgs/EpisodeInfo: which episode starts, its task, goal, start pose and budget.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    pub header: Header,
    /// Position of the episode in this run (0, 1, ...).
    pub index: u32,
    /// The episode's id in its dataset.
    pub episode_id: String,
    /// The scene (house) id.
    pub scene: String,
    /// imagenav, objectnav, roomnav or viewnav.
    pub task: String,
    /// The goal topic's modality.
    pub goal_modality: String,
    /// The goal, for people (label, or goal pose).
    pub goal: String,
    /// Start pose in the map frame.
    pub start_pose: Pose,
    /// Geodesic distance start → goal, metres.
    pub start_distance: f32,
    /// Step budget.
    pub max_steps: u32,
}

ros_message!(
    EpisodeInfo,
    zsel_msgs / EpisodeInfo,
    geometry_msgs / Pose,
    geometry_msgs / Point,
    geometry_msgs / Quaternion,
    std_msgs / Header,
    builtin_interfaces / Time
);
