//! The small building blocks of the encoders (bias-free convolution, GroupNorm, Linear), each
//! routing its arithmetic through `ops` and naming its tensors like PyTorch does.

use super::init::{pytorch_uniform, KAIMING_RELU};
use super::ops::{self, Kernels};
use candle_core::{bail, Result, Tensor};
use candle_nn::{Init, VarBuilder};

/// A bias-free square convolution (`weight` [Cout, Cin, k, k]).
#[derive(Clone, Debug)]
pub struct Conv {
    weight: Tensor,
    padding: usize,
    stride: usize,
    kernels: Kernels,
}

impl Conv {
    /// Builds a k×k convolution `cin → cout`; padding keeps "same" size for odd k.
    pub fn new(
        cin: usize,
        cout: usize,
        k: usize,
        stride: usize,
        kernels: Kernels,
        vb: VarBuilder,
    ) -> Result<Self> {
        let weight = vb.get_with_hints((cout, cin, k, k), "weight", KAIMING_RELU)?;
        Ok(Conv {
            weight,
            padding: k / 2,
            stride,
            kernels,
        })
    }

    /// Applies the convolution to [N, Cin, H, W].
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        ops::conv2d(self.kernels, x, &self.weight, self.padding, self.stride)
    }
}

/// GroupNorm with a per-channel affine (`weight` = 1, `bias` = 0 at init).
#[derive(Clone, Debug)]
pub struct GroupNorm {
    weight: Tensor,
    bias: Tensor,
    num_groups: usize,
    kernels: Kernels,
}

impl GroupNorm {
    /// Builds GroupNorm(num_groups, channels); the groups must divide the channels.
    pub fn new(
        num_groups: usize,
        channels: usize,
        kernels: Kernels,
        vb: VarBuilder,
    ) -> Result<Self> {
        if num_groups == 0 || !channels.is_multiple_of(num_groups) {
            bail!(
                "GroupNorm at {}: num_groups ({num_groups}) must divide channels ({channels})",
                vb.prefix()
            )
        }
        let weight = vb.get_with_hints(channels, "weight", Init::Const(1.0))?;
        let bias = vb.get_with_hints(channels, "bias", Init::Const(0.0))?;
        Ok(GroupNorm {
            weight,
            bias,
            num_groups,
            kernels,
        })
    }

    /// Normalises [N, C, H, W], optionally followed by ReLU.
    pub fn forward(&self, x: &Tensor, relu: bool) -> Result<Tensor> {
        ops::group_norm(
            self.kernels,
            x,
            self.num_groups,
            &self.weight,
            &self.bias,
            relu,
        )
    }
}

impl GroupNorm {
    /// `relu(self(x) + residual)` (a BasicBlock's residual join, fused where the kernels allow).
    pub fn forward_add_relu(&self, x: &Tensor, residual: &Tensor) -> Result<Tensor> {
        ops::group_norm_add_relu(
            self.kernels,
            x,
            self.num_groups,
            &self.weight,
            &self.bias,
            residual,
        )
    }
}

/// A Linear layer with PyTorch's default init unless a weight init is given.
pub fn linear(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<candle_nn::Linear> {
    linear_with_init(
        in_dim,
        out_dim,
        pytorch_uniform(in_dim),
        pytorch_uniform(in_dim),
        vb,
    )
}

/// A Linear layer with explicit weight and bias inits.
pub fn linear_with_init(
    in_dim: usize,
    out_dim: usize,
    weight_init: Init,
    bias_init: Init,
    vb: VarBuilder,
) -> Result<candle_nn::Linear> {
    let weight = vb.get_with_hints((out_dim, in_dim), "weight", weight_init)?;
    let bias = vb.get_with_hints(out_dim, "bias", bias_init)?;
    Ok(candle_nn::Linear::new(weight, Some(bias)))
}
