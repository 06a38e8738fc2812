//! AdamW as one fused pass per parameter, a drop-in for `candle_nn::AdamW` (same
//! `ParamsAdamW`, same update formula). Candle's version issues ~12 tensor ops per parameter
//! per step, each a pass over memory on candle's spinning thread pool.

use crate::layout::{contiguous, with_f32};
use candle_core::backprop::GradStore;
use candle_core::{bail, Result, Tensor, Var};
use candle_nn::{Optimizer, ParamsAdamW};

/// Fused AdamW; moments are kept as host vectors next to each variable.
pub struct AdamW {
    vars: Vec<(Var, Vec<f32>, Vec<f32>)>,
    params: ParamsAdamW,
    step_t: usize,
}

const CHUNK: usize = 1 << 14;

impl Optimizer for AdamW {
    type Config = ParamsAdamW;

    fn new(vars: Vec<Var>, params: ParamsAdamW) -> Result<Self> {
        let mut out = Vec::with_capacity(vars.len());
        for var in vars.into_iter().filter(|v| v.dtype().is_float()) {
            if var.dtype() != candle_core::DType::F32 {
                bail!(
                    "zsel AdamW: only f32 variables are supported, got {:?}",
                    var.dtype()
                )
            }
            let n = var.elem_count();
            out.push((var, vec![0f32; n], vec![0f32; n]));
        }
        Ok(AdamW {
            vars: out,
            params,
            step_t: 0,
        })
    }

    fn learning_rate(&self) -> f64 {
        self.params.lr
    }

    fn set_learning_rate(&mut self, lr: f64) {
        self.params.lr = lr
    }

    fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.step_t += 1;
        let p = &self.params;
        let (b1, b2) = (p.beta1, p.beta2);
        let scale_m = (1f64 / (1f64 - b1.powi(self.step_t as i32))) as f32;
        let scale_v = (1f64 / (1f64 - b2.powi(self.step_t as i32))) as f32;
        let decay = (1f64 - p.lr * p.weight_decay) as f32;
        let (lr, eps) = (p.lr as f32, p.eps as f32);
        let (b1f, b2f, ob1, ob2) = (b1 as f32, b2 as f32, (1.0 - b1) as f32, (1.0 - b2) as f32);
        for (var, m, v) in self.vars.iter_mut() {
            let Some(g) = grads.get(var.as_tensor()) else {
                continue;
            };
            // Read gradient and weights in place (no copies); the new weights go to a fresh
            // buffer that `Var::set` copies in once the read locks are released.
            let next = with_f32(g, "zsel AdamW", |gd, gl| {
                let g = contiguous(gd, gl);
                with_f32(var.as_tensor(), "zsel AdamW", |td, tl| {
                    let theta = contiguous(td, tl);
                    if g.len() != theta.len() {
                        bail!(
                            "zsel AdamW: gradient has {} elements, variable {}",
                            g.len(),
                            theta.len()
                        )
                    }
                    let mut next = crate::layout::uninit_vec(theta.len());
                    let (mp, vp) = (
                        crate::layout::SharedMut(m.as_mut_ptr()),
                        crate::layout::SharedMut(v.as_mut_ptr()),
                    );
                    crate::par::chunks_mut(&mut next, CHUNK, |ci, out| {
                        let lo = ci * CHUNK;
                        // SAFETY: chunk ci owns m[lo..lo + out.len()] and v[..] alike.
                        let (m, v) = unsafe {
                            (
                                std::slice::from_raw_parts_mut(mp.get().add(lo), out.len()),
                                std::slice::from_raw_parts_mut(vp.get().add(lo), out.len()),
                            )
                        };
                        let (g, theta) = (&g[lo..lo + out.len()], &theta[lo..lo + out.len()]);
                        for i in 0..out.len() {
                            let gi = g[i];
                            let nm = m[i] * b1f + gi * ob1;
                            let nv = v[i] * b2f + gi * gi * ob2;
                            m[i] = nm;
                            v[i] = nv;
                            let adj = (nm * scale_m) / ((nv * scale_v).sqrt() + eps);
                            out[i] = theta[i] * decay - adj * lr;
                        }
                    });
                    Ok(next)
                })
            })?;
            var.set(&Tensor::from_vec(next, var.shape(), var.device())?)?;
        }
        Ok(())
    }
}
