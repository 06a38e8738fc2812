//! The hot ops of the encoders in one place (conv2d, GroupNorm(+ReLU), average pooling,
//! space-to-depth), each switchable between stock candle and zsel's own CPU kernels, so the two
//! can be compared side by side in one run and every network uses the same implementation.
//!
//! Activation layout depends on the kernels: Stock keeps NCHW throughout; Zsel is channels-last
//! `[N, H, W, C]` from `space_to_depth` (which takes the NCHW image) until `to_nchw`, so its ops
//! never transpose and autograd only adds contiguous tensors. Weights are OIHW for both.

use candle_core::{bail, Result, Tensor, D};

/// Which implementation the hot ops use; carried in `ResNet9Config`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
pub enum Kernels {
    /// Candle's own tensor ops (with autograd).
    Stock,
    /// zsel_kernels: channels-last AVX-512 custom ops with their own backward passes (f32, CPU);
    /// activations are `[N, H, W, C]` between `space_to_depth` and `to_nchw`. The default: it
    /// matches Stock numerically (tests in zsel_kernels) and runs several times faster.
    #[default]
    Zsel,
}

impl Kernels {
    /// Every implementation, for benchmarks that compare them side by side.
    pub const ALL: &'static [Kernels] = &[Kernels::Stock, Kernels::Zsel];

    /// Short name for benchmark lines and logs.
    pub fn name(self) -> &'static str {
        match self {
            Kernels::Stock => "stock",
            Kernels::Zsel => "zsel",
        }
    }
}

/// 2-D convolution of `x` [N,Cin,H,W] with `weight` [Cout,Cin,k,k] (no bias, no groups).
pub fn conv2d(
    kernels: Kernels,
    x: &Tensor,
    weight: &Tensor,
    padding: usize,
    stride: usize,
) -> Result<Tensor> {
    match kernels {
        Kernels::Stock => x.conv2d(weight, padding, stride, 1, 1),
        Kernels::Zsel => zsel_kernels::conv2d(x, weight, stride, padding),
    }
}

/// GroupNorm over `x` [N,C,H,W] with per-channel affine `gamma`, `beta` [C], eps 1e-5 as in
/// PyTorch; `relu` applies ReLU to the result (fused where the kernels allow).
pub fn group_norm(
    kernels: Kernels,
    x: &Tensor,
    num_groups: usize,
    gamma: &Tensor,
    beta: &Tensor,
    relu: bool,
) -> Result<Tensor> {
    match kernels {
        Kernels::Stock => {
            let (n, c, h, w) = x.dims4()?;
            if num_groups == 0 || c % num_groups != 0 {
                bail!("group_norm: num_groups ({num_groups}) must divide num_channels ({c})")
            }
            let xs = x.reshape((n, num_groups, (c / num_groups) * h * w))?;
            let mean = xs.mean_keepdim(D::Minus1)?;
            let centred = xs.broadcast_sub(&mean)?;
            let var = centred.sqr()?.mean_keepdim(D::Minus1)?;
            let normed = centred
                .broadcast_div(&(var + 1e-5)?.sqrt()?)?
                .reshape((n, c, h, w))?;
            let out = normed
                .broadcast_mul(&gamma.reshape((1, c, 1, 1))?)?
                .broadcast_add(&beta.reshape((1, c, 1, 1))?)?;
            if relu {
                out.relu()
            } else {
                Ok(out)
            }
        }
        Kernels::Zsel => zsel_kernels::group_norm(x, gamma, beta, num_groups, 1e-5, relu),
    }
}

/// Average pooling with a square `kernel`, `stride` and zero `padding` counted in the divisor
/// (PyTorch's `AvgPool2d` default `count_include_pad=True`).
pub fn avg_pool(
    kernels: Kernels,
    x: &Tensor,
    kernel: usize,
    stride: usize,
    padding: usize,
) -> Result<Tensor> {
    match kernels {
        Kernels::Stock => {
            let padded = x
                .pad_with_zeros(2, padding, padding)?
                .pad_with_zeros(3, padding, padding)?;
            if kernel == stride {
                return padded.avg_pool2d_with_stride(kernel, stride);
            }
            // Candle has no avg-pool backward for overlapping windows: sum the k×k strided
            // taps instead (narrow/reshape are differentiable).
            let (_, _, hp, wp) = padded.dims4()?;
            if kernel == 0 || stride == 0 || hp < kernel || wp < kernel {
                bail!(
                    "avg_pool: kernel {kernel} / stride {stride} do not fit input {:?}",
                    x.dims()
                )
            }
            let (ho, wo) = ((hp - kernel) / stride + 1, (wp - kernel) / stride + 1);
            let mut sum: Option<Tensor> = None;
            for dy in 0..kernel {
                let rows = strided(&padded, 2, dy, ho, stride)?;
                for dx in 0..kernel {
                    let tap = strided(&rows, 3, dx, wo, stride)?;
                    sum = Some(match sum {
                        Some(s) => (s + tap)?,
                        None => tap,
                    });
                }
            }
            sum.expect("kernel > 0") / (kernel * kernel) as f64
        }
        Kernels::Zsel => zsel_kernels::avg_pool2d(x, kernel, stride, padding),
    }
}

/// Elements `start, start + stride, ...` (`count` of them) of dimension `dim`, differentiably.
fn strided(x: &Tensor, dim: usize, start: usize, count: usize, stride: usize) -> Result<Tensor> {
    let need = start + count * stride;
    let have = x.dim(dim)?;
    let x = if have < need {
        x.pad_with_zeros(dim, 0, need - have)?
    } else {
        x.clone()
    };
    let window = x.narrow(dim, start, count * stride)?;
    let mut split = window.dims().to_vec();
    split[dim] = count;
    split.insert(dim + 1, stride);
    window
        .reshape(split)?
        .narrow(dim + 1, 0, 1)?
        .squeeze(dim + 1)
}

/// Space-to-depth by `block`: [N,C,H,W] → [N, C·block², H/block, W/block], channel order
/// (dy, dx, c) as in the official `SpaceToDepth` (permute 0,3,5,1,2,4). Zsel returns the
/// same values channels-last, [N, H/block, W/block, C·block²].
pub fn space_to_depth(kernels: Kernels, x: &Tensor, block: usize) -> Result<Tensor> {
    let (n, c, h, w) = x.dims4()?;
    if block == 0 || h % block != 0 || w % block != 0 {
        bail!("space_to_depth: height {h} and width {w} must be multiples of the block {block}")
    }
    match kernels {
        Kernels::Stock => x
            .reshape(vec![n, c, h / block, block, w / block, block])?
            .permute(vec![0, 3, 5, 1, 2, 4])?
            .contiguous()?
            .reshape((n, c * block * block, h / block, w / block)),
        Kernels::Zsel => zsel_kernels::space_to_depth(x, block),
    }
}

/// `relu(group_norm(x) + residual)`: a BasicBlock's second GroupNorm and its residual join
/// (one fused pass for Zsel; GroupNorm then `add_relu` for Stock).
pub fn group_norm_add_relu(
    kernels: Kernels,
    x: &Tensor,
    num_groups: usize,
    gamma: &Tensor,
    beta: &Tensor,
    residual: &Tensor,
) -> Result<Tensor> {
    match kernels {
        Kernels::Stock => {
            let y = group_norm(kernels, x, num_groups, gamma, beta, false)?;
            add_relu(kernels, &y, residual)
        }
        Kernels::Zsel => {
            zsel_kernels::group_norm_add_relu(x, gamma, beta, residual, num_groups, 1e-5)
        }
    }
}

/// `relu(a + b)`, the residual join of a BasicBlock (one fused pass for Zsel).
pub fn add_relu(kernels: Kernels, a: &Tensor, b: &Tensor) -> Result<Tensor> {
    match kernels {
        Kernels::Stock => (a + b)?.relu(),
        Kernels::Zsel => zsel_kernels::add_relu(a, b),
    }
}

/// Brings an activation of these kernels' layout to NCHW (a copy for Zsel, a no-op for Stock),
/// e.g. before flattening in PyTorch's (C, H, W) order.
pub fn to_nchw(kernels: Kernels, x: &Tensor) -> Result<Tensor> {
    match kernels {
        Kernels::Stock => Ok(x.clone()),
        Kernels::Zsel => zsel_kernels::to_nchw(x),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn space_to_depth_matches_the_official_channel_order() -> Result<()> {
        // x[0, c, y, x] = 1000c + 10y + x on a 2×8×8 input.
        let vals: Vec<f32> = (0..2)
            .flat_map(|c| {
                (0..8).flat_map(move |y| (0..8).map(move |x| (1000 * c + 10 * y + x) as f32))
            })
            .collect();
        let t = Tensor::from_vec(vals, (1, 2, 8, 8), &Device::Cpu)?;
        let s = space_to_depth(Kernels::Stock, &t, 4)?;
        assert_eq!(s.dims(), &[1, 32, 2, 2]);
        let s = space_to_depth(Kernels::Stock, &t, 4)?
            .squeeze(0)?
            .to_vec3::<f32>()?;
        // Output channel (dy*4 + dx)*C + c at (oy, ox) holds x[c, 4oy+dy, 4ox+dx].
        let (dy, dx, c, oy, ox) = (2, 3, 1, 1, 0);
        assert_eq!(
            s[(dy * 4 + dx) * 2 + c][oy][ox],
            (1000 * c + 10 * (4 * oy + dy) + (4 * ox + dx)) as f32
        );
        Ok(())
    }

    #[test]
    fn group_norm_normalises_each_group() -> Result<()> {
        let dev = Device::Cpu;
        let x = Tensor::arange(0f32, 32., &dev)?.reshape((1, 4, 2, 4))?;
        let gamma = Tensor::ones(4, candle_core::DType::F32, &dev)?;
        let beta = Tensor::zeros(4, candle_core::DType::F32, &dev)?;
        let y = group_norm(Kernels::Stock, &x, 2, &gamma, &beta, false)?;
        let g = y.reshape((2, 16))?;
        let mean = g.mean(1)?.to_vec1::<f32>()?;
        let var = g.sqr()?.mean(1)?.to_vec1::<f32>()?;
        for i in 0..2 {
            assert!(
                mean[i].abs() < 1e-5 && (var[i] - 1.0).abs() < 1e-3,
                "{mean:?} {var:?}"
            );
        }
        let r = group_norm(Kernels::Stock, &x, 2, &gamma, &beta, true)?;
        assert!(r.flatten_all()?.min(0)?.to_scalar::<f32>()? >= 0.0);
        assert!(group_norm(Kernels::Stock, &x, 3, &gamma, &beta, false)
            .unwrap_err()
            .to_string()
            .contains("(3)"));
        Ok(())
    }

    #[test]
    fn avg_pool_counts_padding_like_pytorch() -> Result<()> {
        let x = Tensor::ones((1, 1, 4, 4), candle_core::DType::F32, &Device::Cpu)?;
        let y = avg_pool(Kernels::Stock, &x, 3, 2, 1)?;
        assert_eq!(y.dims(), &[1, 1, 2, 2]);
        // Top-left window covers 4 real ones of 9 cells.
        let v = y.flatten_all()?.to_vec1::<f32>()?;
        assert!(
            (v[0] - 4.0 / 9.0).abs() < 1e-6 && (v[3] - 1.0).abs() < 1e-6,
            "{v:?}"
        );
        Ok(())
    }

    #[test]
    fn overlapping_avg_pool_matches_candle_and_has_a_gradient() -> Result<()> {
        let dev = Device::Cpu;
        for (h, w) in [(8, 8), (7, 5), (4, 6)] {
            let x = candle_core::Var::from_tensor(&Tensor::rand(-1f32, 1., (2, 3, h, w), &dev)?)?;
            let ours = avg_pool(Kernels::Stock, &x, 3, 2, 1)?;
            let reference = x
                .pad_with_zeros(2, 1, 1)?
                .pad_with_zeros(3, 1, 1)?
                .avg_pool2d_with_stride(3, 2)?;
            assert_eq!(ours.dims(), reference.dims());
            let diff = (&ours - &reference)?
                .abs()?
                .flatten_all()?
                .max(0)?
                .to_scalar::<f32>()?;
            assert!(diff < 1e-6, "{h}x{w}: {diff}");
            // d(sum)/dx = (windows covering the pixel along y) × (along x) / 9.
            let grads = ours.sum_all()?.backward()?;
            let g = grads
                .get(&x)
                .expect("gradient")
                .get(1)?
                .get(2)?
                .to_vec2::<f32>()?;
            let (ho, wo) = (reference.dim(2)?, reference.dim(3)?);
            let cover = |p: usize, n: usize| {
                (0..n)
                    .filter(|o| 2 * o <= p + 1 && p + 1 < 2 * o + 3)
                    .count()
            };
            for (y, row) in g.iter().enumerate() {
                for (xi, v) in row.iter().enumerate() {
                    let expected = (cover(y, ho) * cover(xi, wo)) as f32 / 9.0;
                    assert!(
                        (v - expected).abs() < 1e-6,
                        "{h}x{w} grad at ({y},{xi}): {v} vs {expected}"
                    );
                }
            }
        }
        Ok(())
    }
}
