//! 2-D convolution (no bias, groups 1, dilation 1) with input and weight gradients, computed
//! channels-last by the microkernel tiles without an im2col buffer.
//!
//! Input-gradient for stride s is split into s×s output-parity classes, each a dense convolution
//! with its own subset of taps, so strided layers do no work on inserted zeros.

use crate::gemm::{pack_b, pixel_gemm, row_gemm};
use crate::layout::{self, f32_data, nhwc_contiguous, pad_nhwc, round16, with_f32, Nhwc};
use candle_core::{bail, CpuStorage, CustomOp2, Device, Layout, Result, Shape, Tensor};

/// Geometry of one convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvGeom {
    /// Input dims (channels-last).
    pub x: Nhwc,
    pub cout: usize,
    pub kh: usize,
    pub kw: usize,
    pub stride: usize,
    pub pad: usize,
}

impl ConvGeom {
    /// Output height.
    pub fn ho(&self) -> usize {
        (self.x.h + 2 * self.pad - self.kh) / self.stride + 1
    }
    /// Output width.
    pub fn wo(&self) -> usize {
        (self.x.w + 2 * self.pad - self.kw) / self.stride + 1
    }
    /// Output dims (channels-last).
    pub fn y(&self) -> Nhwc {
        Nhwc {
            n: self.x.n,
            h: self.ho(),
            w: self.wo(),
            c: self.cout,
        }
    }

    fn check(x: Nhwc, wdims: &[usize], stride: usize, pad: usize) -> Result<ConvGeom> {
        let &[cout, cin, kh, kw] = wdims else {
            bail!("zsel conv2d: weight must be [cout, cin, kh, kw], got {wdims:?}")
        };
        if cin != x.c {
            bail!(
                "zsel conv2d: input has {} channels but the weight expects {cin}",
                x.c
            )
        }
        if stride == 0 {
            bail!("zsel conv2d: stride must be ≥ 1")
        }
        if x.h + 2 * pad < kh || x.w + 2 * pad < kw {
            bail!(
                "zsel conv2d: input {}×{} with padding {pad} is smaller than the {kh}×{kw} kernel",
                x.h,
                x.w
            )
        }
        Ok(ConvGeom {
            x,
            cout,
            kh,
            kw,
            stride,
            pad,
        })
    }
}

/// Convolution of a channels-last `x` [N, H, W, Cin] with an OIHW `w` [Cout, Cin, k, k] (no
/// bias) → [N, Ho, Wo, Cout], differentiable in both; numerics match `Tensor::conv2d`.
///
/// Inference convolutions (plain weights, an input that tracks no gradient) run in the
/// inference precision of [`crate::precision`], differentiated ones in its training precision
/// (both f32 unless bf16 is asked for); an unparsable `ZSEL_KERNELS_PRECISION` /
/// `ZSEL_KERNELS_TRAIN_PRECISION` is then an error naming it.
pub fn conv2d(x: &Tensor, w: &Tensor, stride: usize, padding: usize) -> Result<Tensor> {
    ConvGeom::check(layout::nhwc_dims(x)?, w.dims(), stride, padding)?;
    // Weights that cannot change under us (not a Var, not computed) may keep their packing.
    let frozen = !w.is_variable() && !w.track_op();
    let cache_key = (frozen && crate::weight_cache::enabled()).then(|| w.id());
    let tracked = x.track_op() || w.track_op();
    let bf16 = frozen
        && !x.track_op()
        && crate::precision::inference_precision()? == crate::precision::Precision::Bf16;
    let train_bf16 =
        tracked && crate::precision::training_precision()? == crate::precision::Precision::Bf16;
    x.apply_op2(
        w,
        Conv2dOp {
            stride,
            padding,
            cache_key,
            bf16,
            train_bf16,
            w_tracked: w.track_op(),
            saved_input: std::sync::OnceLock::new(),
        },
    )
}

/// The Winograd output tile side (2 for F(2×2, 3×3), 4 for F(4×4, 3×3); for stride 2 the
/// 2×2 or 4×4 output tiles of `winograd::stride2`) that [`conv2d`] of a channels-last `x` with
/// OIHW `w` uses in each pass, `None` where it runs a direct convolution (for tests and
/// benchmarks that must know which path they measure). Stride-2 weight gradients are direct,
/// and so are stride-2 input gradients unless the padding is 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WinogradTiles {
    pub forward: Option<usize>,
    pub input_grad: Option<usize>,
    pub weight_grad: Option<usize>,
}

/// Which passes of [`conv2d`] with these tensors run as Winograd convolutions (f32 path).
pub fn uses_winograd(
    x: &Tensor,
    w: &Tensor,
    stride: usize,
    padding: usize,
) -> Result<WinogradTiles> {
    let g = ConvGeom::check(layout::nhwc_dims(x)?, w.dims(), stride, padding)?;
    let cached = !w.is_variable() && !w.track_op() && crate::weight_cache::enabled();
    #[cfg(target_arch = "x86_64")]
    if crate::winograd::stride2::applies(&g) {
        let m = crate::winograd::stride2::tile_size(&g);
        return Ok(WinogradTiles {
            forward: m,
            input_grad: m.filter(|_| crate::winograd::stride2::applies_to_input_grad(&g)),
            weight_grad: None,
        });
    }
    let on = crate::winograd::applies(&g);
    Ok(WinogradTiles {
        forward: on.then(|| crate::winograd::tile_size(&g, cached)),
        input_grad: crate::winograd::applies_to_input_grad(&g)
            .then(|| crate::winograd::input_grad_tile_size(&g)),
        weight_grad: on.then(|| crate::winograd::weight_grad_tile_size(&g)),
    })
}

struct Conv2dOp {
    stride: usize,
    padding: usize,
    cache_key: Option<candle_core::TensorId>,
    /// bf16 products (inference only: nothing of this op is ever differentiated).
    bf16: bool,
    /// Mixed precision for a differentiated convolution: bf16 products in the forward and
    /// in both gradients.
    train_bf16: bool,
    /// Whether the weight needs a gradient.
    w_tracked: bool,
    /// Mixed precision: the input as rounded by the forward, for the weight gradient.
    saved_input: std::sync::OnceLock<Vec<u16>>,
}

impl CustomOp2 for Conv2dOp {
    fn name(&self) -> &'static str {
        "zsel-conv2d"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (x, xd) = nhwc_contiguous(f32_data(s1, self.name())?, l1, self.name())?;
        let w = layout::contiguous(f32_data(s2, self.name())?, l2);
        let g = ConvGeom::check(xd, l2.dims(), self.stride, self.padding)?;
        let y = if self.train_bf16 {
            let (y, xb) = crate::conv2d_bf16::forward_keeping_input(&x, &w, g, self.cache_key);
            // Only a weight gradient needs it (dropped with the graph after backward).
            if self.w_tracked {
                let _ = self.saved_input.set(xb);
            }
            y
        } else if self.bf16 {
            crate::conv2d_bf16::forward(&x, &w, g, self.cache_key)
        } else {
            forward(&x, &w, g, self.cache_key)
        };
        let yd = g.y();
        Ok((CpuStorage::F32(y), Shape::from((yd.n, yd.h, yd.w, yd.c))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let name = "zsel-conv2d-bwd";
        let g = ConvGeom::check(layout::nhwc_dims(x)?, w.dims(), self.stride, self.padding)?;
        with_f32(grad, name, |gd, gl| {
            let (dy, dyd) = nhwc_contiguous(gd, gl, name)?;
            if dyd != g.y() {
                bail!(
                    "{name}: gradient shape {dyd:?} does not match the output {:?}",
                    g.y()
                )
            }
            // Mixed precision: dy rounded to bf16 once for both gradients.
            let dyb = self
                .train_bf16
                .then(|| crate::conv2d_bf16::rows_to_bf16(&dy, g.cout, g.cout + g.cout % 2));
            let dx = if x.track_op() {
                let dx = with_f32(w, name, |wv, wl| {
                    let w = layout::contiguous(wv, wl);
                    Ok(match &dyb {
                        Some(dyb) => crate::conv2d_bf16::backward_input(dyb, &w, g),
                        None => backward_input(&dy, &w, g),
                    })
                })?;
                Some(layout::nhwc_tensor(dx, g.x)?)
            } else {
                None
            };
            let dw = if w.track_op() {
                let dw = with_f32(x, name, |xv, xl| {
                    let x = nhwc_contiguous(xv, xl, name)?.0;
                    Ok(match &dyb {
                        Some(dyb) => match self.saved_input.get() {
                            Some(xb) => crate::conv2d_bf16::backward_weight(xb, dyb, g),
                            None => {
                                let xb =
                                    crate::conv2d_bf16::rows_to_bf16(&x, g.x.c, g.x.c + g.x.c % 2);
                                crate::conv2d_bf16::backward_weight(&xb, dyb, g)
                            }
                        },
                        None => backward_weight(&x, &dy, g),
                    })
                })?;
                Some(Tensor::from_vec(dw, w.shape(), &Device::Cpu)?)
            } else {
                None
            };
            Ok((dx, dw))
        })
    }
}

/// Forward convolution: NHWC `x`, OIHW `w` → NHWC output; packed weights are reused from the
/// cache under `cache_key` when given.
///
/// With fewer output pixels than output channels (small maps at batch 1) and weights that are not
/// cached, the GEMM is turned around — weights stream straight from OIHW as the broadcast operand
/// and only the small patch matrix is packed — so no weight repacking is paid per call where it
/// would dominate. Cached (plain) weights always take the direct path.
pub fn forward(
    x: &[f32],
    w: &[f32],
    g: ConvGeom,
    cache_key: Option<candle_core::TensorId>,
) -> Vec<f32> {
    if crate::winograd::applies(&g) {
        return crate::winograd::forward(x, w, g, cache_key);
    }
    #[cfg(target_arch = "x86_64")]
    if crate::winograd::stride2::applies(&g) {
        return crate::winograd::stride2::forward(x, w, g, cache_key);
    }
    let Nhwc {
        n,
        h,
        w: wd,
        c: cin,
    } = g.x;
    let (p, s) = (g.pad as isize, g.stride as isize);
    let (ho, wo) = (g.ho(), g.wo());
    // The input is read in place: zero padding is implicit (taps outside read zeros), so
    // offsets of border rows may wrap below zero (usize wrapping arithmetic, see `Border`).
    let khw = g.kh * g.kw;
    let k = khw * cin;
    let cout_pad = round16(g.cout);
    let taps: Vec<usize> = (0..khw)
        .map(|t| ((t / g.kw) * wd + t % g.kw) * cin)
        .collect();
    let taps_yx: Vec<(isize, isize)> = (0..khw)
        .map(|t| ((t / g.kw) as isize, (t % g.kw) as isize))
        .collect();
    let m = n * ho * wo;
    let mut a_rows = Vec::with_capacity(m);
    let mut rows_yx = Vec::with_capacity(if p > 0 { m } else { 0 });
    for b in 0..n {
        for oy in 0..ho as isize {
            for ox in 0..wo as isize {
                let (y0, x0) = (oy * s - p, ox * s - p);
                let off = ((b * h) as isize + y0) * wd as isize + x0;
                a_rows.push((off * cin as isize) as usize);
                if p > 0 {
                    rows_yx.push((y0, x0));
                }
            }
        }
    }
    let zero = vec![0f32; if p > 0 { cin } else { 0 }];
    let bounds = (p > 0).then(|| crate::gemm::Bounds {
        h,
        w: wd,
        rows_yx: &rows_yx,
        taps_yx: &taps_yx,
        zero: &zero,
    });
    // Weights that must be packed every call (no cache) are not worth packing for small maps.
    if cache_key.is_none() && round16(m) < cout_pad {
        // Transposed: Yᵀ[co, pixel] = Σ_k W[co, k] · patch[k, pixel], k = ci·khw + t (OIHW order).
        let m_pad = round16(m);
        let (packed, ps) = pack_patches(x, &a_rows, &taps, cin, m_pad, bounds.as_ref());
        let w_rows: Vec<usize> = (0..g.cout).map(|co| co * k).collect();
        let c_rows: Vec<usize> = (0..g.cout).map(|co| co * m_pad).collect();
        let mut yt = crate::layout::uninit_vec(g.cout * m_pad);
        row_gemm(w, &w_rows, &[0], k, &packed, &ps, &mut yt, &c_rows, None);
        // Yᵀ → Y, 16 pixels per item so each item writes whole output rows.
        let mut y = crate::layout::uninit_vec(m * g.cout);
        let cout = g.cout;
        crate::par::chunks_mut(&mut y, 16 * cout, |i, out| {
            for (k, orow) in out.chunks_mut(cout).enumerate() {
                let pix = i * 16 + k;
                for (co, o) in orow.iter_mut().enumerate() {
                    *o = yt[co * m_pad + pix];
                }
            }
        });
        return y;
    }
    let pack = || pack_weights(w, g.cout, cin, khw);
    let packed = match cache_key {
        Some(id) => crate::weight_cache::get_or_pack(id, khw * cin * g.cout, w, pack),
        None => std::sync::Arc::new(pack()),
    };
    let (packed, ps) = (&packed.0, &packed.1);
    let c_rows: Vec<usize> = (0..m).map(|i| i * cout_pad).collect();
    let mut y = crate::layout::uninit_vec(m * cout_pad);
    row_gemm(
        x,
        &a_rows,
        &taps,
        cin,
        packed,
        ps,
        &mut y,
        &c_rows,
        bounds.as_ref(),
    );
    compact_channels(y, m, cout_pad, g.cout)
}

/// Packs the patch matrix of the transposed forward GEMM: row `ci·khw + t`, column = output
/// pixel `j` (value `x[a_rows[j] + taps[t] + ci]`, zero where `bounds` puts the tap outside the
/// input), zero for padding columns `j ≥ m`. Rows are written contiguously; the reads gather
/// from the few small input rows the pixels touch.
fn pack_patches(
    x: &[f32],
    a_rows: &[usize],
    taps: &[usize],
    cin: usize,
    m_pad: usize,
    bounds: Option<&crate::gemm::Bounds>,
) -> (Vec<f32>, Vec<crate::gemm::Panel>) {
    let (m, khw) = (a_rows.len(), taps.len());
    let k = khw * cin;
    let ps = crate::gemm::panels(m_pad, k);
    // Where tap t of pixel j starts in x (`src[t·m + j]`), OUTSIDE for implicit padding.
    const OUTSIDE: usize = usize::MAX;
    let mut src = vec![OUTSIDE; khw * m];
    for (t, &off) in taps.iter().enumerate() {
        for (j, s) in src[t * m..(t + 1) * m].iter_mut().enumerate() {
            let inside = bounds.is_none_or(|bd| {
                let ((y, x0), (dy, dx)) = (bd.rows_yx[j], bd.taps_yx[t]);
                ((y + dy) as usize) < bd.h && ((x0 + dx) as usize) < bd.w
            });
            if inside {
                *s = a_rows[j].wrapping_add(off);
            }
        }
    }
    let mut buf = crate::layout::uninit_vec(k * m_pad);
    let base = crate::layout::SharedMut(buf.as_mut_ptr());
    // One item per (panel, block of 8 input channels): rows ci·khw + t of that block.
    const CB: usize = 8;
    let blocks = cin.div_ceil(CB);
    crate::par::for_each_sized(ps.len() * blocks, k * m_pad, |i| {
        let (p, blk) = (ps[i / blocks], i % blocks);
        let nb = p.nv * crate::microkernel::LANES;
        let (c0, c1) = (blk * CB, ((blk + 1) * CB).min(cin));
        // SAFETY: item i owns rows c0·khw .. c1·khw of panel p, disjoint from other items.
        let dst = unsafe {
            std::slice::from_raw_parts_mut(
                base.get().add(p.off + c0 * khw * nb),
                (c1 - c0) * khw * nb,
            )
        };
        let valid = m.saturating_sub(p.c0).min(nb);
        // Pixel-major: each tap of a pixel reads its channels contiguously; the block's rows
        // (≤ 8·khw of nb floats) stay in L1 while they are filled column by column.
        for t in 0..khw {
            for j in 0..valid {
                let o = src[t * m + p.c0 + j];
                for ci in c0..c1 {
                    dst[((ci - c0) * khw + t) * nb + j] =
                        if o == OUTSIDE { 0.0 } else { x[o + ci] };
                }
            }
        }
        if valid < nb {
            for row in dst.chunks_mut(nb) {
                row[valid..].fill(0.0);
            }
        }
    });
    (buf, ps)
}

/// Packs OIHW weights as the B operand of the forward GEMM: row `t·cin + ci`, column `co`.
/// Loops run channel-outer so both the reads (9 consecutive taps of one weight row) and the
/// writes (one panel row per tap) stay sequential.
fn pack_weights(
    w: &[f32],
    cout: usize,
    cin: usize,
    khw: usize,
) -> (Vec<f32>, Vec<crate::gemm::Panel>) {
    let k = khw * cin;
    let cout_pad = round16(cout);
    let ps = crate::gemm::panels(cout_pad, k);
    let mut buf = crate::layout::uninit_vec(k * cout_pad);
    let base = crate::layout::SharedMut(buf.as_mut_ptr());
    // One item per (panel, block of 8 input channels): rows t·cin + ci for ci in the block.
    const CB: usize = 8;
    let blocks = cin.div_ceil(CB);
    crate::par::for_each_sized(ps.len() * blocks, k * cout_pad, |i| {
        let (p, blk) = (ps[i / blocks], i % blocks);
        let nb = p.nv * crate::microkernel::LANES;
        let dst = base.get().wrapping_add(p.off);
        for ci in blk * CB..((blk + 1) * CB).min(cin) {
            for j in 0..nb {
                let co = p.c0 + j;
                for t in 0..khw {
                    let v = if co < cout {
                        w[(co * cin + ci) * khw + t]
                    } else {
                        0.0
                    };
                    // SAFETY: row t·cin + ci of panel p belongs to this item only, and lies
                    // inside the panel's k·nb floats.
                    unsafe { *dst.add((t * cin + ci) * nb + j) = v };
                }
            }
        }
    });
    (buf, ps)
}

/// One output-parity class `(ry, rx)` of the input gradient: its taps as (tap index, dy row
/// offset, dy column offset).
pub(crate) struct ParityClass {
    pub ry: usize,
    pub rx: usize,
    pub taps: Vec<(usize, i64, i64)>,
}

/// The parity classes of the input gradient that have taps (for stride 1: one, all taps).
pub(crate) fn parity_classes(g: ConvGeom) -> Vec<ParityClass> {
    let (h, wd) = (g.x.h, g.x.w);
    let (p, s) = (g.pad as i64, g.stride as i64);
    let mut classes = Vec::new();
    for ry in 0..g.stride.min(h) {
        for rx in 0..g.stride.min(wd) {
            let mut taps = Vec::new();
            for ky in 0..g.kh {
                for kx in 0..g.kw {
                    let (ny, nx) = (ry as i64 + p - ky as i64, rx as i64 + p - kx as i64);
                    if ny.rem_euclid(s) == 0 && nx.rem_euclid(s) == 0 {
                        let (dh, dw) = (ny / s, nx / s);
                        taps.push((ky * g.kw + kx, dh, dw));
                    }
                }
            }
            if !taps.is_empty() {
                classes.push(ParityClass { ry, rx, taps });
            }
        }
    }
    classes
}

/// Input gradient: NHWC `dy` (output dims), OIHW `w` → NHWC gradient of the input.
pub fn backward_input(dy: &[f32], w: &[f32], g: ConvGeom) -> Vec<f32> {
    if crate::winograd::applies_to_input_grad(&g) {
        return crate::winograd::backward_input(dy, w, g);
    }
    #[cfg(target_arch = "x86_64")]
    if crate::winograd::stride2::applies_to_input_grad(&g) {
        return crate::winograd::stride2::backward_input(dy, w, g);
    }
    let Nhwc {
        n,
        h,
        w: wd,
        c: cin,
    } = g.x;
    let (ho, wo) = (g.ho(), g.wo());
    let cout = g.cout;
    let khw = g.kh * g.kw;
    let classes = parity_classes(g);
    // dy is read in place: taps that fall outside it read zeros (implicit padding).
    let zero = vec![0f32; cout];
    let cin_pad = round16(cin);
    // Pixels of a parity class without taps get no contribution and must read zero.
    let covered = classes.len() == g.stride.min(h) * g.stride.min(wd);
    let mut dx = if covered {
        crate::layout::uninit_vec(n * h * wd * cin_pad)
    } else {
        vec![0f32; n * h * wd * cin_pad]
    };
    for cl in &classes {
        let taps: Vec<usize> = cl
            .taps
            .iter()
            .map(|&(_, dh, dw)| ((dh * wo as i64 + dw) * cout as i64) as usize)
            .collect();
        let taps_yx: Vec<(isize, isize)> = cl
            .taps
            .iter()
            .map(|&(_, dh, dw)| (dh as isize, dw as isize))
            .collect();
        let tap_idx: Vec<usize> = cl.taps.iter().map(|t| t.0).collect();
        let (packed, ps) = pack_b(tap_idx.len() * cout, cin_pad, |k, j0, row| {
            let (ti, co) = (k / cout, k % cout);
            let (tap, base) = (tap_idx[ti], co * cin);
            for (j, r) in row.iter_mut().enumerate() {
                let ci = j0 + j;
                *r = if ci < cin {
                    w[(base + ci) * khw + tap]
                } else {
                    0.0
                };
            }
        });
        let (na, nb) = (
            (h - cl.ry).div_ceil(g.stride),
            (wd - cl.rx).div_ceil(g.stride),
        );
        let mut a_rows = Vec::with_capacity(n * na * nb);
        let mut rows_yx = Vec::with_capacity(n * na * nb);
        let mut c_rows = Vec::with_capacity(n * na * nb);
        for b in 0..n {
            for a in 0..na {
                for bb in 0..nb {
                    a_rows.push(((b * ho + a) * wo + bb) * cout);
                    rows_yx.push((a as isize, bb as isize));
                    c_rows.push(
                        ((b * h + a * g.stride + cl.ry) * wd + bb * g.stride + cl.rx) * cin_pad,
                    );
                }
            }
        }
        let bounds = crate::gemm::Bounds {
            h: ho,
            w: wo,
            rows_yx: &rows_yx,
            taps_yx: &taps_yx,
            zero: &zero,
        };
        row_gemm(
            dy,
            &a_rows,
            &taps,
            cout,
            &packed,
            &ps,
            &mut dx,
            &c_rows,
            Some(&bounds),
        );
    }
    compact_channels(dx, n * h * wd, cin_pad, cin)
}

/// Weight gradient: NHWC `x`, NHWC `dy` → OIHW gradient of the weight.
pub fn backward_weight(x: &[f32], dy: &[f32], g: ConvGeom) -> Vec<f32> {
    if crate::winograd::applies(&g) {
        return crate::winograd::backward_weight(x, dy, g);
    }

    let Nhwc {
        n,
        h,
        w: wd,
        c: cin,
    } = g.x;
    let (p, s) = (g.pad, g.stride);
    let (ho, wo) = (g.ho(), g.wo());
    let (hp, wp) = (h + 2 * p, wd + 2 * p);
    // The pixel tiles read whole tile heights of channels; without padding and with channel
    // counts they divide, they never read past the input, which is then used in place (the
    // stem's 1×1 convolution: no 6 MB copy per training step at batch 32).
    let heights_fit = crate::gemm::panels(round16(g.cout), 0)
        .iter()
        .all(|pn| cin % crate::microkernel::pixel_tile_height(pn.nv) == 0);
    let xpad: std::borrow::Cow<[f32]> = if p == 0 && heights_fit {
        x.into()
    } else {
        pad_nhwc(x, g.x, p, p, p, p, 16).into()
    };
    let cout = g.cout;
    let cout_pad = round16(cout);
    let dyp: std::borrow::Cow<[f32]> = if cout_pad == cout {
        dy.into()
    } else {
        let m = n * ho * wo;
        let mut v = vec![0f32; m * cout_pad];
        for i in 0..m {
            v[i * cout_pad..i * cout_pad + cout].copy_from_slice(&dy[i * cout..(i + 1) * cout]);
        }
        v.into()
    };
    let mut k_base = Vec::with_capacity(n * ho * wo);
    for b in 0..n {
        for oy in 0..ho {
            for ox in 0..wo {
                k_base.push(((b * hp + oy * s) * wp + ox * s) * cin);
            }
        }
    }
    let khw = g.kh * g.kw;
    let groups: Vec<(usize, usize, usize)> = (0..khw)
        .map(|t| (t * cin, ((t / g.kw) * wp + t % g.kw) * cin, cin))
        .collect();
    let mut cbuf = crate::layout::uninit_vec(khw * cin * cout_pad);
    pixel_gemm(
        &xpad, &k_base, &groups, &dyp, cout_pad, cout_pad, &mut cbuf, cout_pad,
    );
    oihw_from_tap_major(&cbuf, cout, cin, khw)
}

/// The weight-gradient GEMM's result, rows `t·cin + ci` × `round16(cout)` columns `co`, as an
/// OIHW `[cout, cin, kh, kw]` gradient.
pub(crate) fn oihw_from_tap_major(cbuf: &[f32], cout: usize, cin: usize, khw: usize) -> Vec<f32> {
    let cout_pad = round16(cout);
    // (tap, ci) × co → OIHW, 16 output channels at a time so the 16 weight rows being
    // written stay in L1 while every (ci, tap) pair is visited.
    let mut dw = crate::layout::uninit_vec(cout * cin * khw);
    let row_len = cin * khw;
    let dp = crate::layout::SharedMut(dw.as_mut_ptr());
    crate::par::for_each_sized(cout.div_ceil(16), cout * row_len, |blk| {
        let co0 = blk * 16;
        let co1 = (co0 + 16).min(cout);
        // SAFETY: block blk owns weight rows co0..co1, disjoint from the other blocks.
        let out = unsafe {
            std::slice::from_raw_parts_mut(dp.get().add(co0 * row_len), (co1 - co0) * row_len)
        };
        for ci in 0..cin {
            for t in 0..khw {
                let src = &cbuf[(t * cin + ci) * cout_pad + co0..(t * cin + ci) * cout_pad + co1];
                for (j, &v) in src.iter().enumerate() {
                    out[j * row_len + ci * khw + t] = v;
                }
            }
        }
    });
    dw
}

/// Drops the zero channels that padded `c` up to `c_pad`.
pub(crate) fn compact_channels(v: Vec<f32>, rows: usize, c_pad: usize, c: usize) -> Vec<f32> {
    if c_pad == c {
        return v;
    }
    let mut out = vec![0f32; rows * c];
    for r in 0..rows {
        out[r * c..(r + 1) * c].copy_from_slice(&v[r * c_pad..r * c_pad + c]);
    }
    out
}
