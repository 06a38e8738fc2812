//! A visual encoder = ResNet9 + Linear + ReLU to a fixed embedding: f_O for observations, f_G^I
//! for image goals, and the backbone of the sketch, edgemap and audio goal encoders.

use super::layers::linear;
use super::resnet9::{ResNet9, ResNet9Config};
use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

/// ResNet9 (`backbone.*`) followed by `fc` and ReLU.
#[derive(Clone, Debug)]
pub struct VisualEncoder {
    backbone: ResNet9,
    fc: candle_nn::Linear,
    embedding_size: usize,
}

impl VisualEncoder {
    /// Builds the encoder producing `embedding_size` features (128 in the reference).
    pub fn new(config: ResNet9Config, embedding_size: usize, vb: VarBuilder) -> Result<Self> {
        let backbone = ResNet9::new(config, vb.pp("backbone"))?;
        let fc = linear(config.output_size(), embedding_size, vb.pp("fc"))?;
        Ok(VisualEncoder {
            backbone,
            fc,
            embedding_size,
        })
    }

    /// The backbone (for its config and input statistics).
    pub fn backbone(&self) -> &ResNet9 {
        &self.backbone
    }

    /// Length of the embedding.
    pub fn embedding_size(&self) -> usize {
        self.embedding_size
    }

    /// Raw batch [N, C, R, R] (pixels 0..255) → embeddings [N, embedding_size].
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.fc.forward(&self.backbone.forward(x)?)?.relu()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded_var_builder;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn embeds_batches_to_128_non_negative() -> Result<()> {
        let vm = VarMap::new();
        let enc = VisualEncoder::new(
            ResNet9Config::reference(),
            128,
            seeded_var_builder(&vm, 3, &Device::Cpu),
        )?;
        let x = (Tensor::rand(0f32, 255., (2, 3, 128, 128), &Device::Cpu)?).to_dtype(DType::F32)?;
        let y = enc.forward(&x)?;
        assert_eq!(y.dims(), &[2, 128]);
        assert!(y.flatten_all()?.min(0)?.to_scalar::<f32>()? >= 0.0);
        assert_eq!(
            vm.data().lock().unwrap()["fc.weight"].shape().dims(),
            &[128, 512]
        );
        Ok(())
    }
}
