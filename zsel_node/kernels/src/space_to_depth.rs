//! Space-to-depth (the ResNet stem's 4×4 pixel unshuffle, PyTorch channel order
//! `(dy·b + dx)·C + c`), forward and backward, producing channels-last output.

use crate::layout::{f32_data, nchw_as_nhwc, nhwc_contiguous, with_f32, Nhwc};
use candle_core::{bail, CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};

/// NCHW image `[N, C, H, W]` → channels-last `[N, H/b, W/b, b²·C]`, channel `(dy·b + dx)·C + c`
/// holding input pixel `(b·y + dy, b·x + dx)` of channel `c` as the reference `SpaceToDepth`
/// (whose NCHW output is this tensor permuted by (0, 3, 1, 2)). The entry into the NHWC ops.
pub fn space_to_depth(x: &Tensor, block: usize) -> Result<Tensor> {
    let (_, _, h, w) = x.dims4()?;
    if block == 0 || h % block != 0 || w % block != 0 {
        bail!("zsel space_to_depth: input {h}×{w} is not divisible by the block size {block}")
    }
    x.apply_op1(SpaceToDepthOp { b: block })
}

struct SpaceToDepthOp {
    b: usize,
}

/// Moves data between the NHWC input `big` and the NHWC output `small`, one output row (= `b`
/// input rows) per work item; `to_small` picks the direction.
fn shuffle(big: &mut [f32], small: &mut [f32], d: Nhwc, b: usize, to_small: bool) {
    let (wo, c) = (d.w / b, d.c);
    let run = b * c;
    let (row_small, row_big) = (wo * b * b * c, b * d.w * c);
    let (sp, gp) = (
        crate::layout::SharedMut(small.as_mut_ptr()),
        crate::layout::SharedMut(big.as_mut_ptr()),
    );
    crate::par::for_each(d.n * (d.h / b), |row| {
        // SAFETY: row `row` of `small` and rows b·row.. of `big` belong to this item only.
        let s = unsafe { std::slice::from_raw_parts_mut(sp.get().add(row * row_small), row_small) };
        // SAFETY: as above.
        let g = unsafe { std::slice::from_raw_parts_mut(gp.get().add(row * row_big), row_big) };
        for dy in 0..b {
            for x in 0..wo {
                let gi = (dy * d.w + x * b) * c;
                let si = x * b * b * c + dy * run;
                if to_small {
                    s[si..si + run].copy_from_slice(&g[gi..gi + run]);
                } else {
                    g[gi..gi + run].copy_from_slice(&s[si..si + run]);
                }
            }
        }
    });
}

impl CustomOp1 for SpaceToDepthOp {
    fn name(&self) -> &'static str {
        "zsel-space-to-depth"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let b = self.b;
        let data = f32_data(s, self.name())?;
        let out_shape = |d: Nhwc| Shape::from((d.n, d.h / b, d.w / b, d.c * b * b));
        if let Some((start, _)) = l.contiguous_offsets() {
            // The usual case, a contiguous NCHW image: read its rows once, straight into place.
            let d = crate::layout::nchw_dims(l, self.name())?;
            let x = &data[start..start + d.len()];
            let (ho, wo, c) = (d.h / b, d.w / b, d.c);
            let out_row = wo * b * b * c;
            let mut out = crate::layout::uninit_vec(d.len());
            crate::par::chunks_mut(&mut out, out_row, |row, o| {
                let (n, y) = (row / ho, row % ho);
                // Each of the b·C input rows feeding this output row is read once, contiguously,
                // and scattered into the output row (which stays in L1).
                for ch in 0..c {
                    for dy in 0..b {
                        let src = &x[((n * c + ch) * d.h + y * b + dy) * d.w..][..wo * b];
                        for (ox, px) in src.chunks_exact(b).enumerate() {
                            let base = (ox * b + dy) * b * c + ch;
                            for (dx, &v) in px.iter().enumerate() {
                                o[base + dx * c] = v;
                            }
                        }
                    }
                }
            });
            return Ok((CpuStorage::F32(out), out_shape(d)));
        }
        let (x, d) = nchw_as_nhwc(data, l, self.name())?;
        let mut big = x.into_owned();
        let mut out = vec![0f32; d.len()];
        shuffle(&mut big, &mut out, d, b, true);
        Ok((CpuStorage::F32(out), out_shape(d)))
    }

    fn bwd(&self, x: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let name = "zsel-space-to-depth-bwd";
        let (n, c, h, w) = x.dims4()?;
        let d = Nhwc { n, h, w, c };
        let b = self.b;
        let dx = with_f32(grad, name, |gv, gl| {
            let (dy, dd) = nhwc_contiguous(gv, gl, name)?;
            if dd
                != (Nhwc {
                    n,
                    h: h / b,
                    w: w / b,
                    c: c * b * b,
                })
            {
                bail!("{name}: gradient shape {dd:?} does not match the output")
            }
            let mut small = dy.into_owned();
            let mut dx = vec![0f32; d.len()];
            shuffle(&mut dx, &mut small, d, b, false);
            Ok(dx)
        })?;
        // The input is NCHW-shaped: hand back the gradient as an NCHW view of NHWC data.
        Ok(Some(
            crate::layout::nhwc_tensor(dx, d)?.permute((0, 3, 1, 2))?,
        ))
    }
}
