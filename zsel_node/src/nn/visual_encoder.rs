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

    /// Embeddings and the backbone's map after `block` (see `ResNet9::forward_with_map`).
    pub fn forward_with_map(&self, x: &Tensor, block: usize) -> Result<(Tensor, Tensor)> {
        let (flat, map) = self.backbone.forward_with_map(x, block)?;
        Ok((self.fc.forward(&flat)?.relu()?, map))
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

    #[test]
    fn trains_with_adamw_and_leaves_input_statistics_to_update() -> Result<()> {
        use candle_nn::optim::{AdamW, Optimizer, ParamsAdamW};
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let config = ResNet9Config {
            resolution: 32,
            base_planes: 8,
            num_groups: 4,
            flat_size: 64,
            ..ResNet9Config::reference()
        };
        let enc = VisualEncoder::new(config, 16, seeded_var_builder(&vm, 4, &dev))?;
        // Host-drawn data, so the test is deterministic.
        let uniform =
            |shape: (usize, usize, usize, usize), up: f64, name: &str| -> Result<Tensor> {
                let s = candle_core::Shape::from(shape);
                let v =
                    crate::nn::init::draw(&s, candle_nn::Init::Uniform { lo: 0.0, up }, 1, name);
                Tensor::from_vec(v, s, &dev)
            };
        let x = uniform((4, 3, 32, 32), 255.0, "x")?;
        let target = uniform((4, 16, 1, 1), 1.0, "t")?.reshape((4, 16))?;
        enc.backbone().update_input_statistics(&x)?;
        let loss = |enc: &VisualEncoder| -> Result<Tensor> {
            (enc.forward(&x)? - &target)?.sqr()?.mean_all()
        };
        let grads = loss(&enc)?.backward()?;
        for (name, var) in vm.data().lock().unwrap().iter() {
            let has = grads.get(var.as_tensor()).is_some();
            assert_eq!(
                has,
                !name.starts_with("backbone.normalize."),
                "gradient presence for {name}"
            );
        }
        let stats_before = vm.data().lock().unwrap()["backbone.normalize.mean"]
            .as_tensor()
            .flatten_all()?
            .to_vec1::<f32>()?;
        let mut opt = AdamW::new(
            vm.all_vars(),
            ParamsAdamW {
                lr: 1e-2,
                ..Default::default()
            },
        )?;
        let first = loss(&enc)?.to_scalar::<f32>()?;
        for _ in 0..20 {
            opt.backward_step(&loss(&enc)?)?;
        }
        let last = loss(&enc)?.to_scalar::<f32>()?;
        assert!(last < 0.7 * first, "loss {first} -> {last}");
        let stats_after = vm.data().lock().unwrap()["backbone.normalize.mean"]
            .as_tensor()
            .flatten_all()?
            .to_vec1::<f32>()?;
        assert_eq!(
            stats_before, stats_after,
            "the optimiser must not move the input statistics"
        );
        Ok(())
    }
}
