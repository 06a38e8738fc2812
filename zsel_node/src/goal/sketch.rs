//! The sketch-goal encoder (ObjectNav by sketch): a drawing of the goal object, given as a frame
//! (any encoding), embedded by its own ResNet9 into f_G^I's space.

use super::{FrameGoalEncoder, GoalEncoder, GoalEncoderConfig, ModalityEntry};
use anyhow::Result;
use candle_nn::VarBuilder;
use zsel_msgs::GoalModality;

/// Registry entry for sketch goals.
pub const ENTRY: ModalityEntry = ModalityEntry {
    modality: GoalModality::Sketch,
    build,
};

fn build(config: &GoalEncoderConfig, vb: VarBuilder) -> Result<Box<dyn GoalEncoder>> {
    Ok(Box::new(FrameGoalEncoder::new(
        GoalModality::Sketch,
        config,
        vb,
    )?))
}
