//! `relu(a + b)`, the residual join of a BasicBlock, in one pass, forward and backward.

use crate::layout::{f32_data, nchw_as_nhwc, nchw_view_from_nhwc, nhwc_contiguous, with_f32, Nhwc};
use candle_core::{bail, CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

/// `relu(a + b)` of two NCHW-shaped tensors of equal shape.
pub fn add_relu(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    if a.dims() != b.dims() {
        bail!(
            "zsel add_relu: shapes {:?} and {:?} differ",
            a.dims(),
            b.dims()
        )
    }
    a.apply_op2(b, AddReluOp)?.permute((0, 3, 1, 2))
}

struct AddReluOp;

const CHUNK: usize = 1 << 14;

impl CustomOp2 for AddReluOp {
    fn name(&self) -> &'static str {
        "zsel-add-relu"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (a, d) = nchw_as_nhwc(f32_data(s1, self.name())?, l1, self.name())?;
        let (b, _) = nchw_as_nhwc(f32_data(s2, self.name())?, l2, self.name())?;
        let mut y = vec![0f32; d.len()];
        y.par_chunks_mut(CHUNK).enumerate().for_each(|(i, out)| {
            let (a, b) = (&a[i * CHUNK..], &b[i * CHUNK..]);
            for (j, o) in out.iter_mut().enumerate() {
                *o = (a[j] + b[j]).max(0.0);
            }
        });
        Ok((CpuStorage::F32(y), Shape::from((d.n, d.h, d.w, d.c))))
    }

    fn bwd(
        &self,
        a: &Tensor,
        _b: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let name = "zsel-add-relu-bwd";
        let (n, c, h, w) = a.dims4()?;
        let d = Nhwc { n, h, w, c };
        let y = with_f32(res, name, |v, l| {
            Ok(nhwc_contiguous(v, l, name)?.0.into_owned())
        })?;
        let dx = with_f32(grad, name, |gv, gl| {
            let (dy, _) = nhwc_contiguous(gv, gl, name)?;
            let mut dx = vec![0f32; d.len()];
            dx.par_chunks_mut(CHUNK).enumerate().for_each(|(i, out)| {
                let (g, y) = (&dy[i * CHUNK..], &y[i * CHUNK..]);
                for (j, o) in out.iter_mut().enumerate() {
                    *o = if y[j] > 0.0 { g[j] } else { 0.0 };
                }
            });
            Ok(dx)
        })?;
        let t = nchw_view_from_nhwc(dx, d)?;
        Ok((Some(t.clone()), Some(t)))
    }
}
