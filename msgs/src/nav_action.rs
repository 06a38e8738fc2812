//! zsel_msgs/NavAction: the policy's decision for one camera frame.

use crate::std_msgs::Header;
use crate::vocab::{Action, GoalModality};
use serde::{Deserialize, Serialize};

/// zsel_msgs/NavAction: the action chosen for one camera frame, with the policy's outputs.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NavAction {
    /// Stamp and frame id of the camera frame this action answers.
    pub header: Header,
    /// `Action::id()`: STOP 0, MOVE_FORWARD 1, TURN_LEFT 2, TURN_RIGHT 3.
    pub action: u8,
    /// `Action::name()`.
    pub action_name: String,
    /// Policy probabilities in action order.
    pub probabilities: [f32; 4],
    /// Critic value estimate.
    pub value: f32,
    /// Steps taken for the current goal, this one included.
    pub step: u32,
    /// `GoalModality::name()` of the goal being pursued.
    pub goal_modality: String,
}

impl NavAction {
    /// Constant from the .msg: STOP.
    pub const STOP: u8 = 0;
    /// Constant from the .msg: MOVE_FORWARD.
    pub const MOVE_FORWARD: u8 = 1;
    /// Constant from the .msg: TURN_LEFT.
    pub const TURN_LEFT: u8 = 2;
    /// Constant from the .msg: TURN_RIGHT.
    pub const TURN_RIGHT: u8 = 3;

    /// A NavAction answering the frame with `header`.
    pub fn new(
        header: Header,
        action: Action,
        probabilities: [f32; 4],
        value: f32,
        step: u32,
        modality: GoalModality,
    ) -> NavAction {
        NavAction {
            header,
            action: action.id(),
            action_name: action.name().to_string(),
            probabilities,
            value,
            step,
            goal_modality: modality.name().to_string(),
        }
    }

    /// The action, or `None` if the id is outside the vocabulary.
    pub fn action(&self) -> Option<Action> {
        Action::from_id(self.action)
    }
}

ros_message!(
    NavAction,
    zsel_msgs / NavAction,
    std_msgs / Header,
    builtin_interfaces / Time
);
