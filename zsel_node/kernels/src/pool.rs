//! Average pooling with zero padding counted in the divisor (PyTorch's `AvgPool2d` default,
//! `count_include_pad=True`), forward and backward, channels-last and multithreaded.

use crate::layout::{f32_data, nhwc_contiguous, nhwc_dims, nhwc_tensor, with_f32, Nhwc};
use candle_core::{bail, CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};

/// `AvgPool2d(kernel, stride, padding)` of an NCHW-shaped `x`, dividing by `kernel²` everywhere
/// (equal to candle's `pad_with_zeros` followed by `avg_pool2d_with_stride`).
pub fn avg_pool2d(x: &Tensor, kernel: usize, stride: usize, padding: usize) -> Result<Tensor> {
    let (_, h, w, _) = x.dims4()?;
    if kernel == 0 || stride == 0 || h + 2 * padding < kernel || w + 2 * padding < kernel {
        bail!("zsel avg_pool2d: kernel {kernel}, stride {stride}, padding {padding} do not fit a {h}×{w} input")
    }
    x.apply_op1(AvgPoolOp {
        k: kernel,
        s: stride,
        p: padding,
    })
}

struct AvgPoolOp {
    k: usize,
    s: usize,
    p: usize,
}

impl AvgPoolOp {
    fn out(&self, d: Nhwc) -> Nhwc {
        Nhwc {
            n: d.n,
            h: (d.h + 2 * self.p - self.k) / self.s + 1,
            w: (d.w + 2 * self.p - self.k) / self.s + 1,
            c: d.c,
        }
    }

    /// Input indices `[lo, hi)` covered by output index `o` along an axis of length `len`.
    fn window(&self, o: usize, len: usize) -> (usize, usize) {
        let start = (o * self.s) as i64 - self.p as i64;
        (
            start.max(0) as usize,
            ((start + self.k as i64) as usize).min(len),
        )
    }

    /// Output indices `[lo, hi)` whose window covers input index `i`, `n_out` outputs.
    fn covering(&self, i: usize, n_out: usize) -> (usize, usize) {
        let ip = (i + self.p) as i64;
        let lo = (ip - self.k as i64 + 1).max(0);
        let lo = (lo as usize).div_ceil(self.s);
        let hi = ((ip as usize) / self.s + 1).min(n_out);
        (lo, hi.max(lo))
    }
}

impl CustomOp1 for AvgPoolOp {
    fn name(&self) -> &'static str {
        "zsel-avg-pool2d"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let (x, d) = nhwc_contiguous(f32_data(s, self.name())?, l, self.name())?;
        let o = self.out(d);
        let c = d.c;
        let inv = 1.0 / (self.k * self.k) as f32;
        let mut y = vec![0f32; o.len()];
        crate::par::chunks_mut(&mut y, o.w * c, |row, out| {
            let (n, oy) = (row / o.h, row % o.h);
            let (y0, y1) = self.window(oy, d.h);
            for ox in 0..o.w {
                let (x0, x1) = self.window(ox, d.w);
                let acc = &mut out[ox * c..(ox + 1) * c];
                for iy in y0..y1 {
                    for ix in x0..x1 {
                        let src = &x[((n * d.h + iy) * d.w + ix) * c..][..c];
                        for (a, v) in acc.iter_mut().zip(src) {
                            *a += v;
                        }
                    }
                }
                acc.iter_mut().for_each(|a| *a *= inv);
            }
        });
        Ok((CpuStorage::F32(y), Shape::from((o.n, o.h, o.w, o.c))))
    }

    fn bwd(&self, x: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let name = "zsel-avg-pool2d-bwd";
        let d = nhwc_dims(x)?;
        let (h, w, c) = (d.h, d.w, d.c);
        let o = self.out(d);
        let inv = 1.0 / (self.k * self.k) as f32;
        let dx = with_f32(grad, name, |gv, gl| {
            let (dy, dd) = nhwc_contiguous(gv, gl, name)?;
            if dd != o {
                bail!("{name}: gradient shape {dd:?} does not match the output {o:?}")
            }
            let mut dx = vec![0f32; d.len()];
            crate::par::chunks_mut(&mut dx, w * c, |row, out| {
                let (b, iy) = (row / h, row % h);
                let (oy0, oy1) = self.covering(iy, o.h);
                for ix in 0..w {
                    let (ox0, ox1) = self.covering(ix, o.w);
                    let acc = &mut out[ix * c..(ix + 1) * c];
                    for oy in oy0..oy1 {
                        for ox in ox0..ox1 {
                            let src = &dy[((b * o.h + oy) * o.w + ox) * c..][..c];
                            for (a, v) in acc.iter_mut().zip(src) {
                                *a += v;
                            }
                        }
                    }
                    acc.iter_mut().for_each(|a| *a *= inv);
                }
            });
            Ok(dx)
        })?;
        Ok(Some(nhwc_tensor(dx, d)?))
    }
}
