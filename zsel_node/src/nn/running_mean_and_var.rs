//! Input normalisation by running per-channel mean and variance (habitat's RunningMeanAndVar):
//! the statistics are tensors saved with the weights, updated by the trainer, never by gradients.

use candle_core::{Result, Tensor, D};
use candle_nn::{Init, VarBuilder};

/// Per-channel running statistics `mean`, `var` [1,C,1,1] and the sample `count` [1].
#[derive(Clone, Debug)]
pub struct RunningMeanAndVar {
    mean: Tensor,
    var: Tensor,
    count: Tensor,
}

impl RunningMeanAndVar {
    /// Builds the statistics for `channels` (mean 0, var 1, count 0 before any update).
    pub fn new(channels: usize, vb: VarBuilder) -> Result<Self> {
        let mean = vb.get_with_hints((1, channels, 1, 1), "mean", Init::Const(0.0))?;
        let var = vb.get_with_hints((1, channels, 1, 1), "var", Init::Const(1.0))?;
        let count = vb.get_with_hints(1, "count", Init::Const(0.0))?;
        Ok(RunningMeanAndVar { mean, var, count })
    }

    /// Normalises [N,C,H,W]: (x − mean) / √max(var, 1e-2). The statistics are constants here
    /// (detached), so an optimiser over all variables leaves them alone.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let inv_std = self.var.detach().maximum(1e-2)?.sqrt()?.recip()?;
        x.broadcast_sub(&self.mean.detach())?
            .broadcast_mul(&inv_std)
    }

    /// Folds a batch [N,C,H,W] into the statistics in place (Chan et al. parallel update, the
    /// batch weighted by its N as in habitat). Call during training only.
    pub fn update(&self, x: &Tensor) -> Result<()> {
        let x = x.detach();
        let (n, c, _, _) = x.dims4()?;
        if n == 0 {
            candle_core::bail!(
                "RunningMeanAndVar::update needs a non-empty batch, got {:?}",
                x.dims()
            )
        }
        let per_channel = x.transpose(0, 1)?.contiguous()?.reshape((c, ()))?;
        let new_mean = per_channel.mean_keepdim(D::Minus1)?.reshape((1, c, 1, 1))?;
        let new_var = per_channel
            .broadcast_sub(&new_mean.reshape((c, 1))?)?
            .sqr()?
            .mean_keepdim(D::Minus1)?
            .reshape((1, c, 1, 1))?;
        let old_count = self.count.to_vec1::<f32>()?[0] as f64;
        let new_count = n as f64;
        let total = old_count + new_count;
        let mean = self.mean.detach();
        let m2 = ((self.var.detach() * old_count)? + (&new_var * new_count)?)?
            .add(&((&new_mean - &mean)?.sqr()? * (old_count * new_count / total))?)?;
        let var = (m2 / total)?;
        let mean = ((mean * old_count)? + (new_mean * new_count)?)? / total;
        self.mean.slice_set(&mean?.contiguous()?, 0, 0)?;
        self.var.slice_set(&var.contiguous()?, 0, 0)?;
        let count = Tensor::new(&[total as f32], self.count.device())?;
        self.count.slice_set(&count, 0, 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded_var_builder;
    use candle_core::Device;
    use candle_nn::VarMap;

    #[test]
    fn update_tracks_mean_and_variance_and_normalises() -> Result<()> {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let rmv = RunningMeanAndVar::new(2, seeded_var_builder(&vm, 0, &dev))?;
        // channel 0: values 1 and 3 (mean 2, var 1); channel 1: 10 everywhere.
        let a = Tensor::from_vec(vec![1f32, 1., 10., 10.], (1, 2, 1, 2), &dev)?;
        let b = Tensor::from_vec(vec![3f32, 3., 10., 10.], (1, 2, 1, 2), &dev)?;
        rmv.update(&a)?;
        rmv.update(&b)?;
        let mean = rmv.mean.flatten_all()?.to_vec1::<f32>()?;
        let var = rmv.var.flatten_all()?.to_vec1::<f32>()?;
        assert!(
            (mean[0] - 2.0).abs() < 1e-5 && (mean[1] - 10.0).abs() < 1e-5,
            "{mean:?}"
        );
        assert!(
            (var[0] - 1.0).abs() < 1e-5 && var[1].abs() < 1e-5,
            "{var:?}"
        );
        // The statistics live in the VarMap, so they are saved with the weights.
        let stored = vm.data().lock().unwrap()["mean"]
            .as_tensor()
            .flatten_all()?
            .to_vec1::<f32>()?;
        assert_eq!(stored, mean);
        let y = rmv.forward(&b)?.flatten_all()?.to_vec1::<f32>()?;
        assert!((y[0] - 1.0).abs() < 1e-5 && y[2].abs() < 1e-5, "{y:?}");
        Ok(())
    }
}
