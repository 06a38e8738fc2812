//! The audio-goal encoder (ObjectNav by sound): a clip's log-mel spectrogram, computed in Rust
//! and rendered as a one-channel image at the model resolution, embedded by a ResNet9.

use super::mel::spectrogram_image;
use super::{wrong_modality, Goal, GoalEncoder, GoalEncoderConfig, MelConfig, ModalityEntry};
use crate::nn::{ResNet9Config, VisualEncoder};
use anyhow::Result;
use candle_core::{Device, Tensor};
use candle_nn::VarBuilder;
use zsel_msgs::GoalModality;

/// Registry entry for audio goals.
pub const ENTRY: ModalityEntry = ModalityEntry {
    modality: GoalModality::Audio,
    build,
};

fn build(config: &GoalEncoderConfig, vb: VarBuilder) -> Result<Box<dyn GoalEncoder>> {
    Ok(Box::new(AudioGoalEncoder::new(config, vb)?))
}

/// Spectrogram → ResNet9 (1 input channel) → Linear → ReLU.
#[derive(Clone, Debug)]
pub struct AudioGoalEncoder {
    encoder: VisualEncoder,
    mel: MelConfig,
}

impl AudioGoalEncoder {
    /// Builds the encoder; tensor names `backbone.*`, `fc.*`.
    pub fn new(config: &GoalEncoderConfig, vb: VarBuilder) -> Result<Self> {
        let visual = ResNet9Config {
            in_channels: 1,
            ..config.visual
        };
        Ok(AudioGoalEncoder {
            encoder: VisualEncoder::new(visual, config.embedding_size, vb)?,
            mel: config.mel,
        })
    }

    /// The underlying visual encoder (for its input statistics during training).
    pub fn visual_encoder(&self) -> &VisualEncoder {
        &self.encoder
    }
}

impl GoalEncoder for AudioGoalEncoder {
    fn modality(&self) -> GoalModality {
        GoalModality::Audio
    }

    fn prepare(&self, goal: &Goal) -> Result<Tensor> {
        let Goal::Audio(clip) = goal else {
            return Err(wrong_modality(GoalModality::Audio, goal));
        };
        let r = self.encoder.backbone().config().resolution;
        let img = spectrogram_image(&clip.samples, clip.sample_rate, r, &self.mel)?;
        Ok(Tensor::from_vec(img, (1, r, r), &Device::Cpu)?)
    }

    fn forward(&self, batch: &Tensor) -> candle_core::Result<Tensor> {
        self.encoder.forward(batch)
    }

    fn update_input_statistics(&self, batch: &Tensor) -> candle_core::Result<()> {
        self.encoder.backbone().update_input_statistics(batch)
    }
}
