//! Goals and the goal encoders f_G^M: one trait, one file per modality, and a registry. Every
//! encoder maps its goal to the same 128-d embedding space as the image-goal encoder f_G^I, so
//! any of them plugs into the frozen policy. Adding a modality = one file + one line in REGISTRY.

pub mod audio;
pub mod edgemap;
mod frame_goal;
pub mod image;
pub mod label;
pub mod mel;
mod reach_view;
pub mod sketch;

use crate::frame::Frame;
use crate::nn::ResNet9Config;
use anyhow::{bail, Result};
use candle_core::Tensor;
use candle_nn::VarBuilder;
use zsel_msgs::{GoalLabel, GoalModality};

pub use frame_goal::FrameGoalEncoder;
pub use mel::MelConfig;
pub use reach_view::ReachView;

/// An audio clip: mono f32 samples (nominally −1..1) at `sample_rate` Hz.
#[derive(Clone, Debug, PartialEq)]
pub struct AudioClip {
    /// Mono samples.
    pub samples: Vec<f32>,
    /// Samples per second.
    pub sample_rate: u32,
}

/// A navigation goal in one of the modalities.
#[derive(Clone, Debug, PartialEq)]
pub enum Goal<'a> {
    /// A photo of the goal view (ImageNav).
    Image(Frame<'a>),
    /// A category or room name, synonyms accepted (ObjectNav / RoomNav).
    Label(String),
    /// A sketch of the goal object.
    Sketch(Frame<'a>),
    /// A sound of the goal object.
    Audio(AudioClip),
    /// An edgemap of the goal view (ViewNav).
    Edgemap(Frame<'a>),
}

impl Goal<'_> {
    /// The modality, which selects the encoder.
    pub fn modality(&self) -> GoalModality {
        match self {
            Goal::Image(_) => GoalModality::Image,
            Goal::Label(_) => GoalModality::Label,
            Goal::Sketch(_) => GoalModality::Sketch,
            Goal::Audio(_) => GoalModality::Audio,
            Goal::Edgemap(_) => GoalModality::Edgemap,
        }
    }
}

/// Everything a goal encoder's shape depends on (taken from the model manifest).
#[derive(Clone, Debug, PartialEq)]
pub struct GoalEncoderConfig {
    /// The RGB ResNet9 of the image-like encoders (audio uses it with one input channel).
    pub visual: ResNet9Config,
    /// Embedding size (128), equal to f_G^I's.
    pub embedding_size: usize,
    /// Label vocabulary: the label encoder's input ids in order.
    pub label_vocabulary: Vec<GoalLabel>,
    /// Spectrogram parameters of the audio encoder.
    pub mel: MelConfig,
}

impl GoalEncoderConfig {
    /// The reference: 128×128 ResNet9, 128-d, the 12 labels of `GoalLabel::all()`.
    pub fn reference() -> Self {
        GoalEncoderConfig {
            visual: ResNet9Config::reference(),
            embedding_size: 128,
            label_vocabulary: GoalLabel::all(),
            mel: MelConfig::default(),
        }
    }
}

/// A goal encoder f_G^M: turns a goal of its modality into an embedding.
pub trait GoalEncoder: Send + Sync {
    /// The modality it encodes.
    fn modality(&self) -> GoalModality;

    /// One goal → the network input without batch dimension (e.g. [3,R,R] pixels, one-hot
    /// label); validates the goal. Trainers stack these to batch.
    fn prepare(&self, goal: &Goal) -> Result<Tensor>;

    /// Batched, differentiable forward: [N, ...] prepared inputs → [N, embedding].
    fn forward(&self, batch: &Tensor) -> candle_core::Result<Tensor>;

    /// Like `forward`, with the backbone's map [N, C, H, W] after `block` where the encoder
    /// has one (the image-like encoders; see `ResNet9::forward_with_map`), else None.
    fn forward_with_map(
        &self,
        batch: &Tensor,
        _block: usize,
    ) -> candle_core::Result<(Tensor, Option<Tensor>)> {
        Ok((self.forward(batch)?, None))
    }

    /// Folds a batch of prepared inputs into the encoder's input statistics (trainer only;
    /// encoders without running statistics, like the label MLP, do nothing).
    fn update_input_statistics(&self, _batch: &Tensor) -> candle_core::Result<()> {
        Ok(())
    }

    /// One goal → its embedding [1, embedding].
    fn encode(&self, goal: &Goal) -> Result<Tensor> {
        Ok(self.forward(&self.prepare(goal)?.unsqueeze(0)?)?)
    }
}

/// Builds a modality's encoder from a config and a `VarBuilder` (tensor names at its root).
pub type BuildGoalEncoder = fn(&GoalEncoderConfig, VarBuilder) -> Result<Box<dyn GoalEncoder>>;

/// A registry entry: a modality and how to build its encoder.
#[derive(Clone, Copy)]
pub struct ModalityEntry {
    /// The modality served.
    pub modality: GoalModality,
    /// Its constructor.
    pub build: BuildGoalEncoder,
}

/// Every goal modality zsel can encode.
pub const REGISTRY: &[ModalityEntry] = &[
    image::ENTRY,
    label::ENTRY,
    sketch::ENTRY,
    audio::ENTRY,
    edgemap::ENTRY,
];

/// Builds the encoder for `modality`; an unregistered modality is an error.
pub fn build_goal_encoder(
    modality: GoalModality,
    config: &GoalEncoderConfig,
    vb: VarBuilder,
) -> Result<Box<dyn GoalEncoder>> {
    match REGISTRY.iter().find(|e| e.modality == modality) {
        Some(entry) => (entry.build)(config, vb),
        None => bail!("no goal encoder registered for modality {modality}"),
    }
}

/// The error for a goal handed to the wrong encoder.
fn wrong_modality(encoder: GoalModality, goal: &Goal) -> anyhow::Error {
    anyhow::anyhow!(
        "the {encoder} goal encoder cannot encode a {} goal",
        goal.modality()
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::PixelEncoding;
    use crate::nn::init::seeded_var_builder;
    use candle_core::Device;
    use candle_nn::VarMap;

    fn small() -> GoalEncoderConfig {
        let mut c = GoalEncoderConfig::reference();
        c.visual.resolution = 64;
        c
    }

    #[test]
    fn every_registered_modality_builds_and_embeds_to_128() -> Result<()> {
        assert_eq!(REGISTRY.len(), GoalModality::ALL.len());
        let config = small();
        let frame = Frame::packed(80, 60, PixelEncoding::Rgb8, vec![120u8; 80 * 60 * 3])?;
        for m in GoalModality::ALL {
            let vm = VarMap::new();
            let enc = build_goal_encoder(m, &config, seeded_var_builder(&vm, 1, &Device::Cpu))?;
            assert_eq!(enc.modality(), m);
            let goal = match m {
                GoalModality::Image => Goal::Image(frame.clone()),
                GoalModality::Sketch => Goal::Sketch(frame.clone()),
                GoalModality::Edgemap => Goal::Edgemap(frame.clone()),
                GoalModality::Label => Goal::Label("sofa".into()),
                GoalModality::Audio => Goal::Audio(AudioClip {
                    samples: (0..8000).map(|i| (i as f32 * 0.3).sin()).collect(),
                    sample_rate: 16_000,
                }),
            };
            assert_eq!(enc.encode(&goal)?.dims(), &[1, 128], "{m}");
            // Batches of prepared inputs work too.
            let p = enc.prepare(&goal)?;
            assert_eq!(
                enc.forward(&Tensor::stack(&[&p, &p], 0)?)?.dims(),
                &[2, 128],
                "{m}"
            );
            let other = if m == GoalModality::Label {
                Goal::Image(frame.clone())
            } else {
                Goal::Label("bed".into())
            };
            let err = enc.encode(&other).unwrap_err().to_string();
            assert!(err.contains(m.name()), "{err}");
        }
        Ok(())
    }
}
