//! The label-goal encoder (ObjectNav / RoomNav by name): a 2-layer MLP over a one-hot of the
//! label vocabulary. Text is parsed with `GoalLabel::parse`, so synonyms are accepted and an
//! unknown label is an error listing the known ones.

use super::{wrong_modality, Goal, GoalEncoder, GoalEncoderConfig, ModalityEntry};
use crate::nn::layers::linear;
use anyhow::{bail, Result};
use candle_core::{Device, Module, Tensor};
use candle_nn::VarBuilder;
use zsel_msgs::{GoalLabel, GoalModality};

/// Registry entry for label goals.
pub const ENTRY: ModalityEntry = ModalityEntry {
    modality: GoalModality::Label,
    build,
};

fn build(config: &GoalEncoderConfig, vb: VarBuilder) -> Result<Box<dyn GoalEncoder>> {
    Ok(Box::new(LabelGoalEncoder::new(config, vb)?))
}

/// one-hot [V] → Linear(V, E) → ReLU → Linear(E, E) → ReLU.
#[derive(Clone, Debug)]
pub struct LabelGoalEncoder {
    vocabulary: Vec<GoalLabel>,
    fc1: candle_nn::Linear,
    fc2: candle_nn::Linear,
}

impl LabelGoalEncoder {
    /// Builds the MLP over `config.label_vocabulary`; tensor names `fc1.*`, `fc2.*`.
    pub fn new(config: &GoalEncoderConfig, vb: VarBuilder) -> Result<Self> {
        let v = config.label_vocabulary.len();
        if v == 0 {
            bail!("the label vocabulary is empty")
        }
        let e = config.embedding_size;
        Ok(LabelGoalEncoder {
            vocabulary: config.label_vocabulary.clone(),
            fc1: linear(v, e, vb.pp("fc1"))?,
            fc2: linear(e, e, vb.pp("fc2"))?,
        })
    }

    /// The input id of a label text (synonyms accepted).
    pub fn label_id(&self, text: &str) -> Result<usize> {
        let label = GoalLabel::parse(text)?;
        match self.vocabulary.iter().position(|l| *l == label) {
            Some(i) => Ok(i),
            None => bail!(
                "label {text:?} ({label}) is not in this model's vocabulary: {}",
                self.vocabulary
                    .iter()
                    .map(|l| l.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }
    }

    /// The vocabulary in input-id order.
    pub fn vocabulary(&self) -> &[GoalLabel] {
        &self.vocabulary
    }
}

impl GoalEncoder for LabelGoalEncoder {
    fn modality(&self) -> GoalModality {
        GoalModality::Label
    }

    fn prepare(&self, goal: &Goal) -> Result<Tensor> {
        let Goal::Label(text) = goal else {
            return Err(wrong_modality(GoalModality::Label, goal));
        };
        let mut one_hot = vec![0f32; self.vocabulary.len()];
        one_hot[self.label_id(text)?] = 1.0;
        Ok(Tensor::from_vec(
            one_hot,
            self.vocabulary.len(),
            &Device::Cpu,
        )?)
    }

    fn forward(&self, batch: &Tensor) -> candle_core::Result<Tensor> {
        self.fc2.forward(&self.fc1.forward(batch)?.relu()?)?.relu()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded_var_builder;
    use candle_nn::VarMap;

    fn encoder(vocab: Vec<GoalLabel>) -> LabelGoalEncoder {
        let config = GoalEncoderConfig {
            label_vocabulary: vocab,
            ..GoalEncoderConfig::reference()
        };
        LabelGoalEncoder::new(&config, seeded_var_builder(&VarMap::new(), 2, &Device::Cpu)).unwrap()
    }

    #[test]
    fn synonyms_give_the_same_embedding() -> Result<()> {
        let enc = encoder(GoalLabel::all());
        for (a, b) in [
            ("sofa", "couch"),
            ("television", "tv"),
            ("plant", "potted plant"),
            ("restroom", "bathroom"),
            ("lounge", "living room"),
        ] {
            let ea = enc.encode(&Goal::Label(a.into()))?.to_vec2::<f32>()?;
            let eb = enc.encode(&Goal::Label(b.into()))?.to_vec2::<f32>()?;
            assert_eq!(ea, eb, "{a} vs {b}");
        }
        let ea = enc.encode(&Goal::Label("bed".into()))?.to_vec2::<f32>()?;
        let eb = enc
            .encode(&Goal::Label("kitchen".into()))?
            .to_vec2::<f32>()?;
        assert_ne!(ea, eb);
        Ok(())
    }

    #[test]
    fn unknown_and_out_of_vocabulary_labels_are_errors() {
        let enc = encoder(GoalLabel::all());
        let err = enc
            .encode(&Goal::Label("spaceship".into()))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("spaceship") && err.contains("potted plant"),
            "{err}"
        );
        let enc = encoder(GoalLabel::all()[..6].to_vec());
        let err = enc
            .encode(&Goal::Label("kitchen".into()))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("kitchen") && err.contains("vocabulary"),
            "{err}"
        );
    }
}
