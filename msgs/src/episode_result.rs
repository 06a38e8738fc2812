//! zsel_msgs/EpisodeResult: how a simulated episode ended, with the paper's metrics.

use crate::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// zsel_msgs/EpisodeResult: success, SPL, SoftSPL, steps, path length, distance left.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub header: Header,
    /// As in EpisodeInfo.
    pub index: u32,
    pub episode_id: String,
    pub scene: String,
    pub task: String,
    pub goal_modality: String,
    pub goal: String,
    /// The task's success criterion held when the agent chose STOP.
    pub success: bool,
    /// Success weighted by path length.
    pub spl: f32,
    /// Soft SPL (progress-weighted).
    pub soft_spl: f32,
    /// Actions executed.
    pub steps: u32,
    /// Metres travelled.
    pub path_length: f32,
    /// Geodesic distance left at the end, metres.
    pub distance_to_goal: f32,
    /// The agent chose STOP (false: budget ran out or aborted).
    pub stopped: bool,
    /// Steps that bumped into something.
    pub collisions: u32,
    /// Why the episode ended early, if it did.
    pub message: String,
}

ros_message!(
    EpisodeResult,
    zsel_msgs / EpisodeResult,
    std_msgs / Header,
    builtin_interfaces / Time
);
