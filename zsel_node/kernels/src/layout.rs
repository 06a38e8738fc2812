//! Channels-last data behind NCHW-shaped candle tensors.
//!
//! Every op here computes in NHWC and returns its result as an NCHW-shaped *view* (a permute of
//! contiguous NHWC storage), so chained kernels never transpose while stock candle ops still see
//! ordinary NCHW tensors. Inputs in any other layout are gathered into NHWC once.

use candle_core::{bail, CpuStorage, Device, Layout, Result, Storage, Tensor};
use std::borrow::Cow;

/// Dimensions of an activation, in channels-last order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Nhwc {
    pub n: usize,
    pub h: usize,
    pub w: usize,
    pub c: usize,
}

impl Nhwc {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.n * self.h * self.w * self.c
    }
}

/// The f32 slice of a CPU storage, or an error naming the op and the dtype it got.
pub fn f32_data<'a>(s: &'a CpuStorage, op: &str) -> Result<&'a [f32]> {
    match s {
        CpuStorage::F32(v) => Ok(v),
        other => bail!(
            "{op}: only f32 is supported, got {:?}",
            candle_core::backend::BackendStorage::dtype(other)
        ),
    }
}

/// Reads a rank-4 layout as NCHW dims, or errors naming the op.
pub fn nchw_dims(layout: &Layout, op: &str) -> Result<Nhwc> {
    match layout.dims() {
        &[n, c, h, w] => Ok(Nhwc { n, h, w, c }),
        d => bail!("{op}: expected an NCHW tensor of rank 4, got shape {d:?}"),
    }
}

/// The data of an NCHW-shaped tensor in NHWC order: borrowed when the layout already is a
/// channels-last view (what our ops return), gathered otherwise.
pub fn nchw_as_nhwc<'a>(
    data: &'a [f32],
    layout: &Layout,
    op: &str,
) -> Result<(Cow<'a, [f32]>, Nhwc)> {
    let d = nchw_dims(layout, op)?;
    let st = layout.stride();
    let o = layout.start_offset();
    if st == [d.h * d.w * d.c, 1, d.w * d.c, d.c] || d.len() == 0 {
        return Ok((Cow::Borrowed(&data[o..o + d.len()]), d));
    }
    let mut out = vec![0f32; d.len()];
    for n in 0..d.n {
        for c in 0..d.c {
            for y in 0..d.h {
                let src = o + n * st[0] + c * st[1] + y * st[2];
                let dst = ((n * d.h + y) * d.w) * d.c + c;
                for x in 0..d.w {
                    out[dst + x * d.c] = data[src + x * st[3]];
                }
            }
        }
    }
    Ok((Cow::Owned(out), d))
}

/// The data of an NHWC-shaped tensor (e.g. the gradient of our raw NHWC outputs), contiguous.
pub fn nhwc_contiguous<'a>(
    data: &'a [f32],
    layout: &Layout,
    op: &str,
) -> Result<(Cow<'a, [f32]>, Nhwc)> {
    let d = match layout.dims() {
        &[n, h, w, c] => Nhwc { n, h, w, c },
        d => bail!("{op}: expected an NHWC tensor of rank 4, got shape {d:?}"),
    };
    Ok((contiguous(data, layout), d))
}

/// Any-rank data in row-major order of its logical shape.
pub fn contiguous<'a>(data: &'a [f32], layout: &Layout) -> Cow<'a, [f32]> {
    match layout.contiguous_offsets() {
        Some((a, b)) => Cow::Borrowed(&data[a..b]),
        None if layout.dims().len() == 4 => {
            let (d, st, o) = (layout.dims(), layout.stride(), layout.start_offset());
            let mut out = vec![0f32; d.iter().product()];
            // Loop order follows the source's smallest stride innermost for cache-friendly reads.
            let inner = (0..4).min_by_key(|&i| st[i]).unwrap_or(3);
            let mut order: Vec<usize> = (0..4).filter(|&i| i != inner).collect();
            order.push(inner);
            let ost = [d[1] * d[2] * d[3], d[2] * d[3], d[3], 1];
            let (a, b, c, e) = (order[0], order[1], order[2], order[3]);
            for i in 0..d[a] {
                for j in 0..d[b] {
                    for k in 0..d[c] {
                        let s0 = o + i * st[a] + j * st[b] + k * st[c];
                        let t0 = i * ost[a] + j * ost[b] + k * ost[c];
                        for l in 0..d[e] {
                            out[t0 + l * ost[e]] = data[s0 + l * st[e]];
                        }
                    }
                }
            }
            Cow::Owned(out)
        }
        None => {
            let (dims, st) = (layout.dims(), layout.stride());
            let n: usize = dims.iter().product();
            let mut out = Vec::with_capacity(n);
            let mut idx = vec![0usize; dims.len()];
            for _ in 0..n {
                out.push(
                    data[layout.start_offset()
                        + idx.iter().zip(st).map(|(i, s)| i * s).sum::<usize>()],
                );
                for d in (0..dims.len()).rev() {
                    idx[d] += 1;
                    if idx[d] < dims[d] {
                        break;
                    }
                    idx[d] = 0;
                }
            }
            Cow::Owned(out)
        }
    }
}

/// Copies NHWC `src` into a zero-padded NHWC buffer (`top/bottom/left/right` pixels), with `slack`
/// extra zero floats at the end for tiles that read a few floats past the last pixel.
#[allow(clippy::too_many_arguments)]
pub fn pad_nhwc(
    src: &[f32],
    d: Nhwc,
    top: usize,
    bottom: usize,
    left: usize,
    right: usize,
    slack: usize,
) -> Vec<f32> {
    let hp = d.h + top + bottom;
    let wp = d.w + left + right;
    // Only the border (and slack) is zeroed; the interior is copied over, rows in parallel.
    let mut out = uninit_vec(d.n * hp * wp * d.c + slack);
    let (row, prow) = (d.w * d.c, wp * d.c);
    let body = d.n * hp * prow;
    let dst = SharedMut(out.as_mut_ptr());
    // Items of ~16 K floats each.
    let rows_per = (16_384 / prow.max(1)).max(1);
    crate::par::for_each_sized((d.n * hp).div_ceil(rows_per), body, |i| {
        for r in i * rows_per..((i + 1) * rows_per).min(d.n * hp) {
            let (n, y) = (r / hp, r % hp);
            // SAFETY: padded row r is written by this item only.
            let dst = unsafe { std::slice::from_raw_parts_mut(dst.get().add(r * prow), prow) };
            if y < top || y >= top + d.h {
                dst.fill(0.0);
            } else {
                let s = (n * d.h + y - top) * row;
                dst[..left * d.c].fill(0.0);
                dst[left * d.c..left * d.c + row].copy_from_slice(&src[s..s + row]);
                dst[left * d.c + row..].fill(0.0);
            }
        }
    });
    out[body..].fill(0.0);
    out
}

/// Wraps contiguous NHWC data as an `[N, H, W, C]` tensor.
pub fn nhwc_tensor(data: Vec<f32>, d: Nhwc) -> Result<Tensor> {
    Tensor::from_vec(data, (d.n, d.h, d.w, d.c), &Device::Cpu)
}

/// Reads the dims of an `[N, H, W, C]` tensor.
pub fn nhwc_dims(t: &Tensor) -> Result<Nhwc> {
    let (n, h, w, c) = t.dims4()?;
    Ok(Nhwc { n, h, w, c })
}

/// Runs `f` on the f32 data and layout of a CPU tensor (used by backward passes).
pub fn with_f32<R>(
    t: &Tensor,
    op: &str,
    f: impl FnOnce(&[f32], &Layout) -> Result<R>,
) -> Result<R> {
    let (storage, layout) = t.storage_and_layout();
    match &*storage {
        Storage::Cpu(s) => f(f32_data(s, op)?, layout),
        _ => bail!("{op}: only CPU tensors are supported"),
    }
}

/// A raw output pointer shared by threads that write disjoint parts of one buffer.
#[derive(Clone, Copy)]
pub struct SharedMut(pub *mut f32);
impl SharedMut {
    /// The pointer (a method, so closures capture the Send wrapper, not the raw field).
    pub fn get(&self) -> *mut f32 {
        self.0
    }
}
// SAFETY: users only write disjoint regions from different threads.
unsafe impl Send for SharedMut {}
// SAFETY: as above.
unsafe impl Sync for SharedMut {}

/// A vector of `n` floats whose contents the caller overwrites completely before reading
/// (skips zeroing large output buffers). Filled with zeros in debug builds.
pub fn uninit_vec(n: usize) -> Vec<f32> {
    if cfg!(debug_assertions) {
        return vec![0f32; n];
    }
    let mut v = Vec::with_capacity(n);
    // SAFETY: f32 has no invalid bit patterns; callers write every element before reading.
    #[allow(clippy::uninit_vec)]
    unsafe {
        v.set_len(n)
    };
    v
}

/// Rounds up to a multiple of 16 (SIMD column blocks).
pub fn round16(x: usize) -> usize {
    x.div_ceil(16) * 16
}
