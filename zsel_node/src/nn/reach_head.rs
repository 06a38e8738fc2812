//! The reach head: a frame-wise classifier of "a STOP here would succeed" from the current view
//! and the goal, both in the image-goal space: the view is embedded by f_G^I (not f_O, which
//! the policy's training moved away from that space), the goal by its modality's encoder. The
//! imitation policy learns STOP from a few percent of its labels and stays unsure near goals;
//! this head is trained offline on rendered (goal view, nearby view) pairs of many thousands of
//! distinct goals with f_G^I frozen, so it works zero-shot with every goal encoder distilled into
//! f_G^I's space. When the decoding says so, STOP comes from it instead of from the policy.

use super::layers::linear;
use candle_core::{bail, Result, Tensor, D};
use candle_nn::{Module, VarBuilder};

/// Widths of the two hidden layers.
pub const REACH_HIDDEN: [usize; 2] = [256, 128];

/// MLP over [obs, goal, E · unit obs ⊙ unit goal, |obs − goal|] → one logit.
#[derive(Clone, Debug)]
pub struct ReachHead {
    embedding_size: usize,
    l1: candle_nn::Linear,
    l2: candle_nn::Linear,
    out: candle_nn::Linear,
}

impl ReachHead {
    /// Builds the head for `embedding_size`-wide embeddings; tensors `l1.*`, `l2.*`, `out.*`.
    pub fn new(embedding_size: usize, vb: VarBuilder) -> Result<Self> {
        Ok(ReachHead {
            embedding_size,
            l1: linear(4 * embedding_size, REACH_HIDDEN[0], vb.pp("l1"))?,
            l2: linear(REACH_HIDDEN[0], REACH_HIDDEN[1], vb.pp("l2"))?,
            out: linear(REACH_HIDDEN[1], 1, vb.pp("out"))?,
        })
    }

    /// Logits [N] for the view's f_G^I embedding `obs` and the `goal` embedding, both [N, E].
    pub fn logits(&self, obs: &Tensor, goal: &Tensor) -> Result<Tensor> {
        let e = self.embedding_size;
        if obs.dims() != goal.dims() || obs.dims().len() != 2 || obs.dim(1)? != e {
            bail!(
                "reach head: obs {:?} and goal {:?} must both be [N, {e}]",
                obs.dims(),
                goal.dims()
            )
        }
        let unit = |x: &Tensor| -> Result<Tensor> {
            x.broadcast_div(&(x.sqr()?.sum_keepdim(D::Minus1)?.sqrt()? + 1e-6)?)
        };
        let matched = ((unit(obs)? * unit(goal)?)? * e as f64)?;
        let x = Tensor::cat(&[obs, goal, &matched, &(obs - goal)?.abs()?], 1)?;
        let x = self.l1.forward(&x)?.relu()?;
        let x = self.l2.forward(&x)?.relu()?;
        self.out.forward(&x)?.squeeze(1)
    }

    /// Probabilities [N] that a STOP here succeeds.
    pub fn probabilities(&self, obs: &Tensor, goal: &Tensor) -> Result<Tensor> {
        candle_nn::ops::sigmoid(&self.logits(obs, goal)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded_var_builder;
    use candle_core::Device;
    use candle_nn::VarMap;

    #[test]
    fn gives_one_probability_per_row_and_rejects_mismatched_shapes() -> Result<()> {
        let vm = VarMap::new();
        let head = ReachHead::new(8, seeded_var_builder(&vm, 1, &Device::Cpu))?;
        let obs = Tensor::rand(0f32, 1., (3, 8), &Device::Cpu)?;
        let goal = Tensor::rand(0f32, 1., (3, 8), &Device::Cpu)?;
        let p: Vec<f32> = head.probabilities(&obs, &goal)?.to_vec1()?;
        assert_eq!(p.len(), 3);
        assert!(p.iter().all(|v| (0.0..=1.0).contains(v)));
        assert!(head.logits(&obs, &goal.narrow(0, 0, 2)?).is_err());
        assert!(head
            .logits(&obs.narrow(1, 0, 4)?, &goal.narrow(1, 0, 4)?)
            .is_err());
        Ok(())
    }
}
