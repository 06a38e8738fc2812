//! ResNet9 visual backbone of the official ZER code (habitat's fast ResNet with GroupNorm):
//! input /scale → RunningMeanAndVar → 4×4 space-to-depth stem → four BasicBlocks → compression
//! conv → flatten. At 128×128 with 32 base planes it yields 32×4×4 = 512 features.

use super::layers::{Conv, GroupNorm};
use super::ops::{self, Kernels};
use super::running_mean_and_var::RunningMeanAndVar;
use candle_core::{bail, Result, Tensor};
use candle_nn::VarBuilder;

/// Shape and implementation choices of a ResNet9.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResNet9Config {
    /// Input channels (3 for RGB, 1 for a spectrogram).
    pub in_channels: usize,
    /// Square input side in pixels; a multiple of 32.
    pub resolution: usize,
    /// Planes of the stem and first block (32 in the reference); later blocks double it.
    pub base_planes: usize,
    /// GroupNorm groups in stem and blocks (base_planes / 2 in the official code).
    pub num_groups: usize,
    /// Target flattened output size; the compression conv gets round(flat / spatial²) channels.
    pub flat_size: usize,
    /// Input multiplier applied first (1/255 for 8-bit images).
    pub input_scale: f32,
    /// Which implementation the hot ops use.
    pub kernels: Kernels,
}

impl ResNet9Config {
    /// The reference encoder: RGB 128×128, 32 base planes, 16 groups, 512 features.
    pub fn reference() -> Self {
        ResNet9Config {
            in_channels: 3,
            resolution: 128,
            base_planes: 32,
            num_groups: 16,
            flat_size: 512,
            input_scale: 1.0 / 255.0,
            kernels: Kernels::Zsel,
        }
    }

    /// Side of the final feature map (resolution / 32).
    pub fn final_spatial(&self) -> usize {
        self.resolution / 32
    }

    /// Channels of the compression conv, as in the official `make_resnet_encoder`.
    pub fn compression_channels(&self) -> usize {
        let s2 = (self.final_spatial() * self.final_spatial()).max(1);
        ((self.flat_size as f64 / s2 as f64).round() as usize).max(1)
    }

    /// Length of the flattened output.
    pub fn output_size(&self) -> usize {
        self.compression_channels() * self.final_spatial() * self.final_spatial()
    }

    /// Checks that the configuration describes a buildable network.
    pub fn validate(&self) -> Result<()> {
        if self.resolution == 0 || !self.resolution.is_multiple_of(32) {
            bail!(
                "ResNet9 resolution {} must be a positive multiple of 32",
                self.resolution
            )
        }
        if self.in_channels == 0 || self.base_planes == 0 || self.flat_size == 0 {
            bail!(
                "ResNet9 in_channels ({}), base_planes ({}) and flat_size ({}) must be positive",
                self.in_channels,
                self.base_planes,
                self.flat_size
            )
        }
        if self.num_groups == 0 || !self.base_planes.is_multiple_of(self.num_groups) {
            bail!(
                "ResNet9 num_groups ({}) must divide base_planes ({})",
                self.num_groups,
                self.base_planes
            )
        }
        if !(self.input_scale.is_finite() && self.input_scale > 0.0) {
            bail!(
                "ResNet9 input_scale ({}) must be finite and positive",
                self.input_scale
            )
        }
        Ok(())
    }
}

/// The residual downsample branch: AvgPool(3, stride, pad 1) when strided → 1×1 conv → GN.
#[derive(Clone, Debug)]
struct Downsample {
    stride: usize,
    conv: Conv,
    gn: GroupNorm,
    kernels: Kernels,
}

impl Downsample {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let x = if self.stride != 1 {
            ops::avg_pool(self.kernels, x, 3, self.stride, 1)?
        } else {
            x.clone()
        };
        self.gn.forward(&self.conv.forward(&x)?, false)
    }
}

/// conv3×3(stride) → GN → ReLU → conv3×3 → GN, plus the (downsampled) input, then ReLU.
#[derive(Clone, Debug)]
struct BasicBlock {
    conv1: Conv,
    gn1: GroupNorm,
    conv2: Conv,
    gn2: GroupNorm,
    downsample: Option<Downsample>,
}

impl BasicBlock {
    fn new(
        inplanes: usize,
        planes: usize,
        stride: usize,
        groups: usize,
        k: Kernels,
        vb: VarBuilder,
    ) -> Result<Self> {
        let downsample = if stride != 1 || inplanes != planes {
            let vb = vb.pp("downsample");
            Some(Downsample {
                stride,
                conv: Conv::new(inplanes, planes, 1, 1, k, vb.pp("conv"))?,
                gn: GroupNorm::new(groups, planes, k, vb.pp("gn"))?,
                kernels: k,
            })
        } else {
            None
        };
        Ok(BasicBlock {
            conv1: Conv::new(inplanes, planes, 3, stride, k, vb.pp("conv1"))?,
            gn1: GroupNorm::new(groups, planes, k, vb.pp("gn1"))?,
            conv2: Conv::new(planes, planes, 3, 1, k, vb.pp("conv2"))?,
            gn2: GroupNorm::new(groups, planes, k, vb.pp("gn2"))?,
            downsample,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let identity = match &self.downsample {
            Some(d) => d.forward(x)?,
            None => x.clone(),
        };
        let out = self.gn1.forward(&self.conv1.forward(x)?, true)?;
        self.gn2
            .forward_add_relu(&self.conv2.forward(&out)?, &identity)
    }
}

/// The ResNet9 backbone with its input normalisation and compression head.
#[derive(Clone, Debug)]
pub struct ResNet9 {
    config: ResNet9Config,
    normalize: RunningMeanAndVar,
    stem_conv: Conv,
    stem_gn: GroupNorm,
    layers: Vec<BasicBlock>,
    compression_conv: Conv,
    compression_gn: GroupNorm,
}

impl ResNet9 {
    /// Builds the network; tensor names: `normalize.*`, `stem.{conv,gn}.*`, `layer{1..4}.*`,
    /// `compression.{conv,gn}.*`.
    pub fn new(config: ResNet9Config, vb: VarBuilder) -> Result<Self> {
        config.validate()?;
        let k = config.kernels;
        let g = config.num_groups;
        let b = config.base_planes;
        let normalize = RunningMeanAndVar::new(config.in_channels, vb.pp("normalize"))?;
        let stem_conv = Conv::new(
            config.in_channels * 16,
            b,
            1,
            1,
            k,
            vb.pp("stem").pp("conv"),
        )?;
        let stem_gn = GroupNorm::new(g, b, k, vb.pp("stem").pp("gn"))?;
        let mut layers = Vec::with_capacity(4);
        let mut inplanes = b;
        for i in 0..4 {
            let planes = b << i;
            let stride = if i == 0 { 1 } else { 2 };
            layers.push(BasicBlock::new(
                inplanes,
                planes,
                stride,
                g,
                k,
                vb.pp(format!("layer{}", i + 1)),
            )?);
            inplanes = planes;
        }
        let cc = config.compression_channels();
        let compression_conv = Conv::new(inplanes, cc, 3, 1, k, vb.pp("compression").pp("conv"))?;
        let compression_gn = GroupNorm::new(1, cc, k, vb.pp("compression").pp("gn"))?;
        Ok(ResNet9 {
            config,
            normalize,
            stem_conv,
            stem_gn,
            layers,
            compression_conv,
            compression_gn,
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &ResNet9Config {
        &self.config
    }

    /// Checks that a batch is [N, in_channels, resolution, resolution].
    fn check_input(&self, x: &Tensor) -> Result<()> {
        let c = &self.config;
        match x.dims() {
            [_, ch, h, w] if *ch == c.in_channels && *h == c.resolution && *w == c.resolution => {
                Ok(())
            }
            dims => bail!(
                "ResNet9 expects input [N, {}, {}, {}], got {dims:?}",
                c.in_channels,
                c.resolution,
                c.resolution
            ),
        }
    }

    /// Scales raw input [N,C,H,W] (e.g. 0..255 pixels) and applies the running normalisation.
    pub fn normalise_input(&self, x: &Tensor) -> Result<Tensor> {
        self.check_input(x)?;
        self.normalize
            .forward(&(x * self.config.input_scale as f64)?)
    }

    /// Folds a raw training batch into the input statistics (trainer only).
    pub fn update_input_statistics(&self, x: &Tensor) -> Result<()> {
        self.check_input(x)?;
        self.normalize
            .update(&(x * self.config.input_scale as f64)?)
    }

    /// Raw input [N,C,H,W] → flattened features [N, output_size].
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(self.forward_inner(x, None)?.0)
    }

    /// Raw input → (flattened features, block `block`'s map [N, 2^(block−1)·base_planes,
    /// R/2^(block+1), R/2^(block+1)]), blocks counted from 1: the third (4×4 at 64²) is the
    /// last that still says where in the view things are, the second (8×8) says it finer.
    pub fn forward_with_map(&self, x: &Tensor, block: usize) -> Result<(Tensor, Tensor)> {
        if !(1..=self.layers.len()).contains(&block) {
            bail!("ResNet9 has blocks 1 to {}, not {block}", self.layers.len())
        }
        let (flat, map) = self.forward_inner(x, Some(block))?;
        Ok((flat, map.expect("asked for the map")))
    }

    fn forward_inner(
        &self,
        x: &Tensor,
        map_block: Option<usize>,
    ) -> Result<(Tensor, Option<Tensor>)> {
        let k = self.config.kernels;
        let x = self.normalise_input(x)?;
        let x = ops::space_to_depth(k, &x, 4)?;
        let mut x = self.stem_gn.forward(&self.stem_conv.forward(&x)?, true)?;
        let mut map = None;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(&x)?;
            if map_block == Some(i + 1) {
                map = Some(ops::to_nchw(k, &x)?);
            }
        }
        let x = self
            .compression_gn
            .forward(&self.compression_conv.forward(&x)?, true)?;
        Ok((ops::to_nchw(k, &x)?.flatten_from(1)?, map))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded_var_builder;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    fn build(config: ResNet9Config) -> (ResNet9, VarMap) {
        let vm = VarMap::new();
        (
            ResNet9::new(config, seeded_var_builder(&vm, 1, &Device::Cpu)).unwrap(),
            vm,
        )
    }

    #[test]
    fn reference_shapes_and_parameter_names() -> Result<()> {
        let (net, vm) = build(ResNet9Config::reference());
        let x = Tensor::zeros((2, 3, 128, 128), DType::F32, &Device::Cpu)?;
        assert_eq!(net.forward(&x)?.dims(), &[2, 512]);
        let data = vm.data().lock().unwrap();
        assert_eq!(data["stem.conv.weight"].shape().dims(), &[32, 48, 1, 1]);
        assert_eq!(
            data["layer4.conv1.weight"].shape().dims(),
            &[256, 128, 3, 3]
        );
        assert_eq!(
            data["layer2.downsample.conv.weight"].shape().dims(),
            &[64, 32, 1, 1]
        );
        assert!(!data.contains_key("layer1.downsample.conv.weight"));
        assert_eq!(
            data["compression.conv.weight"].shape().dims(),
            &[32, 256, 3, 3]
        );
        assert_eq!(data["normalize.mean"].shape().dims(), &[1, 3, 1, 1]);
        Ok(())
    }

    #[test]
    fn low_resolution_and_other_widths_keep_512_features() -> Result<()> {
        let mut c = ResNet9Config::reference();
        c.resolution = 64;
        let (net, vm) = build(c);
        assert_eq!(
            vm.data().lock().unwrap()["compression.conv.weight"]
                .shape()
                .dims(),
            &[128, 256, 3, 3]
        );
        let x = Tensor::zeros((3, 3, 64, 64), DType::F32, &Device::Cpu)?;
        assert_eq!(net.forward(&x)?.dims(), &[3, 512]);
        c.base_planes = 16;
        c.num_groups = 8;
        c.in_channels = 1;
        let (net, _) = build(c);
        let x = Tensor::zeros((1, 1, 64, 64), DType::F32, &Device::Cpu)?;
        assert_eq!(net.forward(&x)?.dims(), &[1, 512]);
        Ok(())
    }

    #[test]
    fn every_kernel_set_computes_the_same_features_and_gradients() -> Result<()> {
        let dev = Device::Cpu;
        let x = Tensor::rand(0f32, 255., (2, 3, 64, 64), &dev)?;
        let run = |kernels: Kernels| -> Result<(Vec<f32>, Vec<f32>)> {
            let config = ResNet9Config {
                resolution: 64,
                kernels,
                ..ResNet9Config::reference()
            };
            let vm = VarMap::new();
            let net = ResNet9::new(config, seeded_var_builder(&vm, 12, &dev))?;
            let y = net.forward(&x)?;
            let grads = y.sqr()?.sum_all()?.backward()?;
            let w = vm.data().lock().unwrap()["layer3.conv1.weight"]
                .as_tensor()
                .clone();
            let g = grads
                .get(&w)
                .expect("conv weight gradient")
                .flatten_all()?
                .to_vec1::<f32>()?;
            Ok((y.flatten_all()?.to_vec1::<f32>()?, g))
        };
        let (y0, g0) = run(Kernels::Stock)?;
        for &k in Kernels::ALL {
            let (y, g) = run(k)?;
            for (name, a, b) in [("features", &y0, &y), ("gradient", &g0, &g)] {
                let scale = a.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-6);
                let err = a
                    .iter()
                    .zip(b.iter())
                    .fold(0f32, |m, (p, q)| m.max((p - q).abs()));
                assert!(
                    err / scale <= 1e-4,
                    "{} {name}: max error {err} of {scale}",
                    k.name()
                );
            }
        }
        Ok(())
    }

    #[test]
    fn bad_configs_and_inputs_are_errors() {
        let mut c = ResNet9Config::reference();
        c.resolution = 100;
        let vm = VarMap::new();
        let err = ResNet9::new(c, seeded_var_builder(&vm, 1, &Device::Cpu))
            .unwrap_err()
            .to_string();
        assert!(err.contains("100"), "{err}");
        let (net, _) = build(ResNet9Config {
            resolution: 64,
            ..ResNet9Config::reference()
        });
        let x = Tensor::zeros((1, 3, 32, 64), DType::F32, &Device::Cpu).unwrap();
        let err = net.forward(&x).unwrap_err().to_string();
        assert!(err.contains("[1, 3, 32, 64]"), "{err}");
    }
}
