//! GroupNorm with affine scale/shift, optionally fused with the ReLU that follows it, forward and
//! backward, channels-last. The per-group statistics of the forward pass are kept in the op for
//! the backward pass, and the ReLU mask is read from the output.

use crate::layout::{f32_data, nhwc_contiguous, nhwc_dims, nhwc_tensor, with_f32, Nhwc};
use candle_core::{bail, CpuStorage, CustomOp3, Device, Layout, Result, Shape, Tensor};
use std::sync::Mutex;

/// `relu?(group_norm(x) · gamma + beta)` for an NCHW-shaped `x` and `[C]` gamma/beta;
/// numerics match candle-nn's `GroupNorm` (followed by `relu` when `relu` is set).
pub fn group_norm(
    x: &Tensor,
    gamma: &Tensor,
    beta: &Tensor,
    groups: usize,
    eps: f64,
    relu: bool,
) -> Result<Tensor> {
    let c = nhwc_dims(x)?.c;
    if groups == 0 || c % groups != 0 {
        bail!("zsel group_norm: num_groups ({groups}) must divide num_channels ({c})")
    }
    if gamma.dims() != [c] || beta.dims() != [c] {
        bail!(
            "zsel group_norm: gamma {:?} and beta {:?} must both be [{c}]",
            gamma.dims(),
            beta.dims()
        )
    }
    let op = GroupNormOp {
        groups,
        eps: eps as f32,
        relu,
        stats: Mutex::new(Vec::new()),
    };
    x.apply_op3(gamma, beta, op)
}

struct GroupNormOp {
    groups: usize,
    eps: f32,
    relu: bool,
    /// (mean, 1/std) per (image, group), written by the forward pass for the backward pass.
    stats: Mutex<Vec<(f32, f32)>>,
}

/// How a batch is cut into pixel chunks so that both threads have work even at batch 1.
fn chunks(d: Nhwc) -> Vec<(usize, usize, usize)> {
    let hw = d.h * d.w;
    let per = crate::par::threads()
        .div_ceil(d.n)
        .max(1)
        .min(hw.div_ceil(64).max(1));
    let step = hw.div_ceil(per);
    let mut out = Vec::new();
    for n in 0..d.n {
        for p0 in (0..hw).step_by(step.max(1)) {
            out.push((n, p0, (p0 + step).min(hw)));
        }
    }
    out
}

/// Per-channel sums of `f(pixel slice)` over each chunk, reduced per image: `[n][c]`.
fn channel_sums(
    d: Nhwc,
    parts: &[(usize, usize, usize)],
    f: impl Fn(usize, usize, &mut [f32]) + Sync,
) -> Vec<Vec<f32>> {
    let partial: Vec<(usize, Vec<f32>)> = crate::par::map(parts.len(), |i| {
        let (n, p0, p1) = parts[i];
        let mut acc = vec![0f32; d.c];
        for p in p0..p1 {
            f(n, n * d.h * d.w + p, &mut acc);
        }
        (n, acc)
    });
    let mut out = vec![vec![0f32; d.c]; d.n];
    for (n, acc) in partial {
        for (o, a) in out[n].iter_mut().zip(acc) {
            *o += a;
        }
    }
    out
}

impl CustomOp3 for GroupNormOp {
    fn name(&self) -> &'static str {
        "zsel-group-norm"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let name = self.name();
        let (x, d) = nhwc_contiguous(f32_data(s1, name)?, l1, name)?;
        let gamma = crate::layout::contiguous(f32_data(s2, name)?, l2);
        let beta = crate::layout::contiguous(f32_data(s3, name)?, l3);
        let (c, g) = (d.c, self.groups);
        let cpg = c / g;
        let count = (cpg * d.h * d.w) as f64;
        let parts = chunks(d);
        let sums = channel_sums(d, &parts, |_, pix, acc| {
            for (a, v) in acc.iter_mut().zip(&x[pix * c..(pix + 1) * c]) {
                *a += v;
            }
        });
        let group_mean = |sums: &[f32], grp: usize| -> f64 {
            sums[grp * cpg..(grp + 1) * cpg]
                .iter()
                .map(|&v| v as f64)
                .sum::<f64>()
                / count
        };
        let means: Vec<Vec<f32>> = sums
            .iter()
            .map(|s| (0..c).map(|ch| group_mean(s, ch / cpg) as f32).collect())
            .collect();
        let sq = channel_sums(d, &parts, |n, pix, acc| {
            let m = &means[n];
            for ((a, v), mu) in acc.iter_mut().zip(&x[pix * c..(pix + 1) * c]).zip(m) {
                let t = v - mu;
                *a += t * t;
            }
        });
        let mut stats = Vec::with_capacity(d.n * g);
        let mut scale = vec![0f32; d.n * c];
        let mut shift = vec![0f32; d.n * c];
        for n in 0..d.n {
            for grp in 0..g {
                let var = group_mean(&sq[n], grp);
                let mean = means[n][grp * cpg];
                let rstd = (1.0 / (var + self.eps as f64).sqrt()) as f32;
                stats.push((mean, rstd));
                for ch in grp * cpg..(grp + 1) * cpg {
                    scale[n * c + ch] = gamma[ch] * rstd;
                    shift[n * c + ch] = beta[ch] - mean * gamma[ch] * rstd;
                }
            }
        }
        *self.stats.lock().expect("stats lock") = stats;
        let mut y = vec![0f32; d.len()];
        let relu = self.relu;
        let hw = d.h * d.w;
        crate::par::chunks_mut(&mut y, c * 64, |i, out| {
            let pix0 = i * 64;
            for (k, o) in out.chunks_mut(c).enumerate() {
                let pix = pix0 + k;
                let n = pix / hw;
                let (sc, sh) = (&scale[n * c..(n + 1) * c], &shift[n * c..(n + 1) * c]);
                let xs = &x[pix * c..(pix + 1) * c];
                for j in 0..c {
                    let v = xs[j] * sc[j] + sh[j];
                    o[j] = if relu { v.max(0.0) } else { v };
                }
            }
        });
        Ok((CpuStorage::F32(y), Shape::from((d.n, d.h, d.w, d.c))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        _beta: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let name = "zsel-group-norm-bwd";
        let stats = self.stats.lock().expect("stats lock").clone();
        let gamma_v: Vec<f32> = gamma.to_vec1()?;
        let xv = with_f32(x, name, |v, l| {
            Ok(nhwc_contiguous(v, l, name)?.0.into_owned())
        })?;
        let yv = with_f32(res, name, |v, l| {
            Ok(nhwc_contiguous(v, l, name)?.0.into_owned())
        })?;
        let d = nhwc_dims(x)?;
        if stats.len() != d.n * self.groups {
            bail!("{name}: forward statistics missing")
        }
        let (c, cpg, hw) = (d.c, d.c / self.groups, d.h * d.w);
        let relu = self.relu;
        let (dxv, dgamma, dbeta) = with_f32(grad, name, |gv, gl| {
            let (dy, dyd) = nhwc_contiguous(gv, gl, name)?;
            if dyd != d {
                bail!("{name}: gradient shape {dyd:?} does not match the input {d:?}")
            }
            let mean_rstd = |n: usize, ch: usize| stats[n * self.groups + ch / cpg];
            let parts = chunks(d);
            // Σ g and Σ g·x̂ per (image, channel), with g the gradient through the optional ReLU.
            let sa = channel_sums(d, &parts, |_, pix, acc| {
                for j in 0..c {
                    let i = pix * c + j;
                    if !relu || yv[i] > 0.0 {
                        acc[j] += dy[i];
                    }
                }
            });
            let sb = channel_sums(d, &parts, |n, pix, acc| {
                for j in 0..c {
                    let i = pix * c + j;
                    if !relu || yv[i] > 0.0 {
                        let (m, r) = mean_rstd(n, j);
                        acc[j] += dy[i] * (xv[i] - m) * r;
                    }
                }
            });
            let mut dgamma = vec![0f32; c];
            let mut dbeta = vec![0f32; c];
            let mut coef = vec![(0f32, 0f32); d.n * self.groups];
            let count = (cpg * hw) as f64;
            for n in 0..d.n {
                for j in 0..c {
                    dbeta[j] += sa[n][j];
                    dgamma[j] += sb[n][j];
                }
                for grp in 0..self.groups {
                    let (mut a, mut b) = (0f64, 0f64);
                    for j in grp * cpg..(grp + 1) * cpg {
                        a += (gamma_v[j] * sa[n][j]) as f64;
                        b += (gamma_v[j] * sb[n][j]) as f64;
                    }
                    coef[n * self.groups + grp] = ((a / count) as f32, (b / count) as f32);
                }
            }
            let mut dx = vec![0f32; d.len()];
            crate::par::chunks_mut(&mut dx, c * 64, |i, out| {
                for (k, o) in out.chunks_mut(c).enumerate() {
                    let pix = i * 64 + k;
                    let n = pix / hw;
                    for j in 0..c {
                        let idx = pix * c + j;
                        let (m, r) = mean_rstd(n, j);
                        let (ca, cb) = coef[n * self.groups + j / cpg];
                        let gval = if !relu || yv[idx] > 0.0 { dy[idx] } else { 0.0 };
                        let xhat = (xv[idx] - m) * r;
                        o[j] = r * (gamma_v[j] * gval - ca - xhat * cb);
                    }
                }
            });
            Ok((dx, dgamma, dbeta))
        })?;
        let dx = if x.track_op() {
            Some(nhwc_tensor(dxv, d)?)
        } else {
            None
        };
        let dg = Tensor::from_vec(dgamma, c, &Device::Cpu)?;
        let db = Tensor::from_vec(dbeta, c, &Device::Cpu)?;
        Ok((dx, Some(dg), Some(db)))
    }
}
