//! `relu(a + b)`, the residual join of a BasicBlock, in one pass, forward and backward.

use crate::layout::{f32_data, nhwc_contiguous, nhwc_dims, nhwc_tensor, with_f32};
use candle_core::{bail, CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};

/// `relu(a + b)` of two channels-last `[N, H, W, C]` tensors of equal shape.
pub fn add_relu(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    if a.dims() != b.dims() {
        bail!(
            "zsel add_relu: shapes {:?} and {:?} differ",
            a.dims(),
            b.dims()
        )
    }
    a.apply_op2(b, AddReluOp)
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
        let (a, d) = nhwc_contiguous(f32_data(s1, self.name())?, l1, self.name())?;
        let (b, _) = nhwc_contiguous(f32_data(s2, self.name())?, l2, self.name())?;
        let mut y = vec![0f32; d.len()];
        crate::par::chunks_mut(&mut y, CHUNK, |i, out| {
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
        let d = nhwc_dims(a)?;
        let y = with_f32(res, name, |v, l| {
            Ok(nhwc_contiguous(v, l, name)?.0.into_owned())
        })?;
        let dx = with_f32(grad, name, |gv, gl| {
            let (dy, _) = nhwc_contiguous(gv, gl, name)?;
            let mut dx = vec![0f32; d.len()];
            crate::par::chunks_mut(&mut dx, CHUNK, |i, out| {
                let (g, y) = (&dy[i * CHUNK..], &y[i * CHUNK..]);
                for (j, o) in out.iter_mut().enumerate() {
                    *o = if y[j] > 0.0 { g[j] } else { 0.0 };
                }
            });
            Ok(dx)
        })?;
        let t = nhwc_tensor(dx, d)?;
        Ok((Some(t.clone()), Some(t)))
    }
}
