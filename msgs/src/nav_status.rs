//! zsel_msgs/NavStatus: what the navigation node is doing, and why it refused something.

use crate::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// zsel_msgs/NavStatus: the node's state, current goal, step count and last error or note.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NavStatus {
    pub header: Header,
    /// One of `NavStatus::{IDLE, NAVIGATING, STOPPED, ERROR}`.
    pub state: u8,
    /// `GoalModality::name()` of the current goal, empty when there is none.
    pub goal_modality: String,
    /// Goals accepted since the node started (0 = none yet).
    pub goal_id: u32,
    /// Actions taken for the current goal.
    pub steps: u32,
    /// Time of the last agent step, milliseconds.
    pub inference_ms: f32,
    /// Human-readable detail (rejections, errors).
    pub message: String,
}

/// The node's state as an enum (the `state` field of NavStatus).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NavState {
    /// No goal yet.
    Idle = 0,
    /// Pursuing a goal: each camera frame gets an action.
    Navigating = 1,
    /// The policy chose STOP; waiting for the next goal.
    Stopped = 2,
    /// Something is wrong (camera silent, bad input); see `message`.
    Error = 3,
}

impl NavState {
    /// Upper-case name, as in the .msg constants.
    pub fn name(self) -> &'static str {
        match self {
            NavState::Idle => "IDLE",
            NavState::Navigating => "NAVIGATING",
            NavState::Stopped => "STOPPED",
            NavState::Error => "ERROR",
        }
    }

    /// The state with this wire value, or `None` for an unknown one.
    pub fn from_u8(v: u8) -> Option<NavState> {
        [
            NavState::Idle,
            NavState::Navigating,
            NavState::Stopped,
            NavState::Error,
        ]
        .get(v as usize)
        .copied()
    }
}

impl NavStatus {
    /// Constant from the .msg: no goal yet.
    pub const IDLE: u8 = 0;
    /// Constant from the .msg: pursuing a goal.
    pub const NAVIGATING: u8 = 1;
    /// Constant from the .msg: the policy chose STOP.
    pub const STOPPED: u8 = 2;
    /// Constant from the .msg: see `message`.
    pub const ERROR: u8 = 3;

    /// The state, or `None` for an unknown wire value.
    pub fn nav_state(&self) -> Option<NavState> {
        NavState::from_u8(self.state)
    }
}

ros_message!(
    NavStatus,
    zsel_msgs / NavStatus,
    std_msgs / Header,
    builtin_interfaces / Time
);
