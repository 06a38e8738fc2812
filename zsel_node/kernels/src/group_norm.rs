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
        residual: false,
        stats: Mutex::new(Vec::new()),
    };
    x.apply_op3(gamma, beta, op)
}

/// `relu(group_norm(x) · gamma + beta + residual)` (a BasicBlock's second GroupNorm and its
/// residual join) in one pass, for channels-last `x` and `residual` of equal shape; numerics as
/// [`group_norm`] without ReLU followed by `relu(· + residual)`.
pub fn group_norm_add_relu(
    x: &Tensor,
    gamma: &Tensor,
    beta: &Tensor,
    residual: &Tensor,
    groups: usize,
    eps: f64,
) -> Result<Tensor> {
    let c = nhwc_dims(x)?.c;
    if groups == 0 || c % groups != 0 {
        bail!("zsel group_norm_add_relu: num_groups ({groups}) must divide num_channels ({c})")
    }
    if gamma.dims() != [c] || beta.dims() != [c] {
        bail!(
            "zsel group_norm_add_relu: gamma {:?} and beta {:?} must both be [{c}]",
            gamma.dims(),
            beta.dims()
        )
    }
    if residual.dims() != x.dims() {
        bail!(
            "zsel group_norm_add_relu: residual {:?} and input {:?} differ",
            residual.dims(),
            x.dims()
        )
    }
    // Gamma and beta travel as one [2, C] argument (custom ops take at most three).
    let affine = Tensor::stack(&[gamma, beta], 0)?;
    let op = GroupNormOp {
        groups,
        eps: eps as f32,
        relu: true,
        residual: true,
        stats: Mutex::new(Vec::new()),
    };
    x.apply_op3(&affine, residual, op)
}

struct GroupNormOp {
    groups: usize,
    eps: f32,
    /// ReLU after the affine (and the residual); its mask is read from the output.
    relu: bool,
    /// Arguments are (x, [gamma; beta], residual) and the residual is added before the ReLU,
    /// instead of (x, gamma, beta).
    residual: bool,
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

/// Splits flat pixel indices `p0..p1` at image boundaries (`hw` pixels per image) and calls
/// `f(image, pixels)` for each piece.
fn per_image(p0: usize, p1: usize, hw: usize, mut f: impl FnMut(usize, std::ops::Range<usize>)) {
    let mut p = p0;
    while p < p1 {
        let n = p / hw;
        let end = ((n + 1) * hw).min(p1);
        f(n, p..end);
        p = end;
    }
}

/// Per-channel accumulators `(acc1, acc2)` of `f(image, pixels, acc1, acc2)` over every pixel
/// (`pixels` a range of flat pixel indices inside one image), computed per chunk in parallel
/// and reduced per image: `[n] → ([c], [c])`.
fn channel_sums(
    d: Nhwc,
    parts: &[(usize, usize, usize)],
    f: impl Fn(usize, std::ops::Range<usize>, &mut [f32], &mut [f32]) + Sync,
) -> Vec<(Vec<f32>, Vec<f32>)> {
    let partial: Vec<(usize, Vec<f32>, Vec<f32>)> =
        crate::par::map_sized(parts.len(), d.len(), |i| {
            let (n, p0, p1) = parts[i];
            let (mut a1, mut a2) = (vec![0f32; d.c], vec![0f32; d.c]);
            let base = n * d.h * d.w;
            f(n, base + p0..base + p1, &mut a1, &mut a2);
            (n, a1, a2)
        });
    let mut out = vec![(vec![0f32; d.c], vec![0f32; d.c]); d.n];
    for (n, a1, a2) in partial {
        crate::vecops::add_assign(&mut out[n].0, &a1);
        crate::vecops::add_assign(&mut out[n].1, &a2);
    }
    out
}

/// Per-(image, channel) arrays of a per-(image, group) value, for row-wise loops.
fn per_channel(
    v: &[(f32, f32)],
    groups: usize,
    d: Nhwc,
    pick: impl Fn((f32, f32)) -> f32,
) -> Vec<f32> {
    let cpg = d.c / groups;
    (0..d.n * d.c)
        .map(|i| pick(v[(i / d.c) * groups + (i % d.c) / cpg]))
        .collect()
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
        let c = d.c;
        let (gamma, beta, residual) = if self.residual {
            let gb = crate::layout::contiguous(f32_data(s2, name)?, l2);
            let (r, rd) = nhwc_contiguous(f32_data(s3, name)?, l3, name)?;
            if rd != d || gb.len() != 2 * c {
                bail!("{name}: residual {rd:?} or affine parameters do not match the input {d:?}")
            }
            let (g, b) = gb.split_at(c);
            (g.to_vec().into(), b.to_vec().into(), Some(r))
        } else {
            (
                crate::layout::contiguous(f32_data(s2, name)?, l2),
                crate::layout::contiguous(f32_data(s3, name)?, l3),
                None,
            )
        };
        let g = self.groups;
        let (cpg, hw) = (c / g, d.h * d.w);
        let parts = chunks(d);
        // One pass: sums of x − k and (x − k)² per channel, k = the image's first pixel, then
        // channels are merged into groups with the parallel-variance formula in f64.
        let sums = channel_sums(d, &parts, |n, pix, s1, s2| {
            let k = &x[n * hw * c..n * hw * c + c];
            crate::vecops::acc_shifted(&x[pix.start * c..pix.end * c], k, s1, s2);
        });
        let mut stats = Vec::with_capacity(d.n * g);
        let mut scale = vec![0f32; d.n * c];
        let mut shift = vec![0f32; d.n * c];
        let hwf = hw as f64;
        for (n, (s1, s2)) in sums.iter().enumerate() {
            for grp in 0..g {
                let chans = grp * cpg..(grp + 1) * cpg;
                let mean_c: Vec<f64> = chans
                    .clone()
                    .map(|ch| x[n * hw * c + ch] as f64 + s1[ch] as f64 / hwf)
                    .collect();
                let mean = mean_c.iter().sum::<f64>() / cpg as f64;
                let m2: f64 = chans
                    .clone()
                    .zip(&mean_c)
                    .map(|(ch, &mc)| {
                        let own = s2[ch] as f64 - (s1[ch] as f64).powi(2) / hwf;
                        own.max(0.0) + hwf * (mc - mean).powi(2)
                    })
                    .sum();
                let var = m2 / (cpg as f64 * hwf);
                let rstd = 1.0 / (var + self.eps as f64).sqrt();
                stats.push((mean as f32, rstd as f32));
                for ch in chans {
                    let sc = gamma[ch] as f64 * rstd;
                    scale[n * c + ch] = sc as f32;
                    shift[n * c + ch] = (beta[ch] as f64 - mean * sc) as f32;
                }
            }
        }
        *self.stats.lock().expect("stats lock") = stats;
        let mut y = crate::layout::uninit_vec(d.len());
        let relu = self.relu;
        crate::par::chunks_mut(&mut y, c * 64, |i, out| {
            let p0 = i * 64;
            per_image(p0, p0 + out.len() / c, hw, |n, px| {
                let (sc, sh) = (&scale[n * c..(n + 1) * c], &shift[n * c..(n + 1) * c]);
                let o = &mut out[(px.start - p0) * c..(px.end - p0) * c];
                let xr = &x[px.start * c..px.end * c];
                match &residual {
                    Some(r) => {
                        crate::vecops::affine_add_relu(xr, sc, sh, &r[px.start * c..px.end * c], o)
                    }
                    None => crate::vecops::affine(xr, sc, sh, o, relu),
                }
            });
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
        // With a residual, the second argument is [gamma; beta].
        let gamma_v: Vec<f32> = if self.residual {
            gamma.get(0)?.to_vec1()?
        } else {
            gamma.to_vec1()?
        };
        let d = nhwc_dims(x)?;
        if stats.len() != d.n * self.groups {
            bail!("{name}: forward statistics missing")
        }
        let (c, cpg, hw) = (d.c, d.c / self.groups, d.h * d.w);
        let relu = self.relu;
        let mean = per_channel(&stats, self.groups, d, |s| s.0);
        let rstd = per_channel(&stats, self.groups, d, |s| s.1);
        let (dxv, dgamma, dbeta, dres) = with_f32(x, name, |xv, xl| {
            let (xv, _) = nhwc_contiguous(xv, xl, name)?;
            with_f32(res, name, |yv, yl| {
                let (yv, _) = nhwc_contiguous(yv, yl, name)?;
                with_f32(grad, name, |gv, gl| {
                    let (dy, dyd) = nhwc_contiguous(gv, gl, name)?;
                    if dyd != d {
                        bail!("{name}: gradient shape {dyd:?} does not match the input {d:?}")
                    }
                    // Σ g and Σ g·x̂ per (image, channel), g the gradient through the ReLU.
                    let parts = chunks(d);
                    let sums = channel_sums(d, &parts, |n, pix, sa, sb| {
                        let r = pix.start * c..pix.end * c;
                        let nc = n * c..(n + 1) * c;
                        crate::vecops::gn_bwd_sums(
                            &xv[r.clone()],
                            &yv[r.clone()],
                            &dy[r],
                            &mean[nc.clone()],
                            &rstd[nc],
                            relu,
                            sa,
                            sb,
                        );
                    });
                    let mut dgamma = vec![0f32; c];
                    let mut dbeta = vec![0f32; c];
                    let (mut ca, mut cb) = (vec![0f32; d.n * c], vec![0f32; d.n * c]);
                    let count = (cpg * hw) as f64;
                    for (n, (sa, sb)) in sums.iter().enumerate() {
                        crate::vecops::add_assign(&mut dbeta, sa);
                        crate::vecops::add_assign(&mut dgamma, sb);
                        for grp in 0..self.groups {
                            let (mut a, mut b) = (0f64, 0f64);
                            for j in grp * cpg..(grp + 1) * cpg {
                                a += gamma_v[j] as f64 * sa[j] as f64;
                                b += gamma_v[j] as f64 * sb[j] as f64;
                            }
                            for j in grp * cpg..(grp + 1) * cpg {
                                ca[n * c + j] = (a / count) as f32;
                                cb[n * c + j] = (b / count) as f32;
                            }
                        }
                    }
                    let mut dx = crate::layout::uninit_vec(d.len());
                    crate::par::chunks_mut(&mut dx, c * 64, |i, out| {
                        let p0 = i * 64;
                        per_image(p0, p0 + out.len() / c, hw, |n, px| {
                            let (r, nc) = (px.start * c..px.end * c, n * c..(n + 1) * c);
                            let o = &mut out[(px.start - p0) * c..(px.end - p0) * c];
                            crate::vecops::gn_bwd_dx(
                                &xv[r.clone()],
                                &yv[r.clone()],
                                &dy[r],
                                &mean[nc.clone()],
                                &rstd[nc.clone()],
                                &gamma_v,
                                &ca[nc.clone()],
                                &cb[nc],
                                relu,
                                o,
                            );
                        });
                    });
                    // The residual's gradient is the gradient through the ReLU.
                    let dres = if self.residual {
                        let mut dr = crate::layout::uninit_vec(d.len());
                        crate::par::chunks_mut(&mut dr, 1 << 14, |i, out| {
                            let lo = i << 14;
                            let r = lo..lo + out.len();
                            crate::vecops::relu_grad(&dy[r.clone()], &yv[r], out);
                        });
                        Some(dr)
                    } else {
                        None
                    };
                    Ok((dx, dgamma, dbeta, dres))
                })
            })
        })?;
        let dx = if x.track_op() {
            Some(nhwc_tensor(dxv, d)?)
        } else {
            None
        };
        let dg = Tensor::from_vec(dgamma, c, &Device::Cpu)?;
        let db = Tensor::from_vec(dbeta, c, &Device::Cpu)?;
        match dres {
            Some(dr) => Ok((
                dx,
                Some(Tensor::stack(&[dg, db], 0)?),
                Some(nhwc_tensor(dr, d)?),
            )),
            None => Ok((dx, Some(dg), Some(db))),
        }
    }
}
