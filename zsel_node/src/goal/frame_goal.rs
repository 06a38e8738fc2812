//! The encoder shared by the image-like goals (image, sketch, edgemap): the frame is converted
//! to RGB at the model resolution and embedded by its own ResNet9 + Linear + ReLU, the same
//! architecture as f_G^I so a sketch or edgemap encoder can start from f_G^I's weights.

use super::{wrong_modality, Goal, GoalEncoder, GoalEncoderConfig};
use crate::frame::Frame;
use crate::nn::VisualEncoder;
use anyhow::Result;
use candle_core::Tensor;
use candle_nn::VarBuilder;
use zsel_msgs::GoalModality;

/// A frame-based goal encoder for one modality.
#[derive(Clone, Debug)]
pub struct FrameGoalEncoder {
    modality: GoalModality,
    encoder: VisualEncoder,
}

impl FrameGoalEncoder {
    /// Builds the encoder of `modality` (tensor names `backbone.*`, `fc.*`).
    pub fn new(modality: GoalModality, config: &GoalEncoderConfig, vb: VarBuilder) -> Result<Self> {
        let encoder = VisualEncoder::new(config.visual, config.embedding_size, vb)?;
        Ok(FrameGoalEncoder { modality, encoder })
    }

    /// The underlying visual encoder (for its input statistics during training).
    pub fn visual_encoder(&self) -> &VisualEncoder {
        &self.encoder
    }

    fn frame<'g>(&self, goal: &'g Goal<'g>) -> Result<&'g Frame<'g>> {
        match (self.modality, goal) {
            (GoalModality::Image, Goal::Image(f))
            | (GoalModality::Sketch, Goal::Sketch(f))
            | (GoalModality::Edgemap, Goal::Edgemap(f)) => Ok(f),
            _ => Err(wrong_modality(self.modality, goal)),
        }
    }
}

impl GoalEncoder for FrameGoalEncoder {
    fn modality(&self) -> GoalModality {
        self.modality
    }

    fn prepare(&self, goal: &Goal) -> Result<Tensor> {
        let c = self.encoder.backbone().config();
        self.frame(goal)?
            .to_tensor(c.resolution, &candle_core::Device::Cpu)
    }

    fn forward(&self, batch: &Tensor) -> candle_core::Result<Tensor> {
        self.encoder.forward(batch)
    }

    fn forward_with_map(
        &self,
        batch: &Tensor,
        block: usize,
    ) -> candle_core::Result<(Tensor, Option<Tensor>)> {
        let (y, map) = self.encoder.forward_with_map(batch, block)?;
        Ok((y, Some(map)))
    }

    fn update_input_statistics(&self, batch: &Tensor) -> candle_core::Result<()> {
        self.encoder.backbone().update_input_statistics(batch)
    }
}
