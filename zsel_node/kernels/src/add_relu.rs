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
        let mut y = crate::layout::uninit_vec(d.len());
        crate::par::chunks_mut(&mut y, CHUNK, |i, out| {
            let lo = i * CHUNK;
            crate::vecops::add_relu(&a[lo..lo + out.len()], &b[lo..lo + out.len()], out);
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
        let dx = with_f32(res, name, |yv, yl| {
            let (y, _) = nhwc_contiguous(yv, yl, name)?;
            with_f32(grad, name, |gv, gl| {
                let (dy, dd) = nhwc_contiguous(gv, gl, name)?;
                if dd != d {
                    bail!("{name}: gradient shape {dd:?} does not match the output {d:?}")
                }
                let mut dx = crate::layout::uninit_vec(d.len());
                crate::par::chunks_mut(&mut dx, CHUNK, |i, out| {
                    let lo = i * CHUNK;
                    crate::vecops::relu_grad(&dy[lo..lo + out.len()], &y[lo..lo + out.len()], out);
                });
                Ok(dx)
            })
        })?;
        let t = nhwc_tensor(dx, d)?;
        Ok((Some(t.clone()), Some(t)))
    }
}
