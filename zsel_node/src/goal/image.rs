//! The image-goal encoder f_G^I (ImageNav): a photo of the goal view, embedded by its own ResNet9.

use super::{FrameGoalEncoder, GoalEncoder, GoalEncoderConfig, ModalityEntry};
use anyhow::Result;
use candle_nn::VarBuilder;
use zsel_msgs::GoalModality;

/// Registry entry for image goals.
pub const ENTRY: ModalityEntry = ModalityEntry {
    modality: GoalModality::Image,
    build,
};

fn build(config: &GoalEncoderConfig, vb: VarBuilder) -> Result<Box<dyn GoalEncoder>> {
    Ok(Box::new(FrameGoalEncoder::new(
        GoalModality::Image,
        config,
        vb,
    )?))
}
