//! Global gradient-norm clipping, as PyTorch's `clip_grad_norm_` (coefficient max / (norm + 1e-6)).

use anyhow::Result;
use candle_core::backprop::GradStore;
use candle_core::Var;

/// Scales the gradients of `vars` in place so that their joint L2 norm is at most `max_norm`;
/// returns the norm before clipping. Vars without a gradient are skipped.
pub fn clip_grad_norm(vars: &[Var], grads: &mut GradStore, max_norm: f32) -> Result<f32> {
    let mut sum_sq = 0.0f64;
    for var in vars {
        if let Some(g) = grads.get(var.as_tensor()) {
            sum_sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
        }
    }
    let norm = sum_sq.sqrt() as f32;
    if !norm.is_finite() {
        anyhow::bail!("gradient norm is {norm}: the loss diverged");
    }
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        for var in vars {
            if let Some(g) = grads.get(var.as_tensor()) {
                let scaled = (g * coef as f64)?;
                grads.insert(var.as_tensor(), scaled);
            }
        }
    }
    Ok(norm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Tensor};

    #[test]
    fn clips_to_max_norm_and_reports_the_original() {
        let a = Var::new(&[1.0f32, 2.0], &Device::Cpu).unwrap();
        let b = Var::new(&[3.0f32], &Device::Cpu).unwrap();
        // loss = 3·a0 + 4·a1 + 12·b → grads (3, 4) and (12): norm 13.
        let loss = ((a.as_tensor() * &Tensor::new(&[3.0f32, 4.0], &Device::Cpu).unwrap())
            .unwrap()
            .sum_all()
            .unwrap()
            + (b.as_tensor() * 12.0).unwrap().sum_all().unwrap())
        .unwrap();
        let mut grads = loss.backward().unwrap();
        let vars = vec![a.clone(), b.clone()];
        let norm = clip_grad_norm(&vars, &mut grads, 1.3).unwrap();
        assert!((norm - 13.0).abs() < 1e-4);
        let ga: Vec<f32> = grads.get(a.as_tensor()).unwrap().to_vec1().unwrap();
        let gb: Vec<f32> = grads.get(b.as_tensor()).unwrap().to_vec1().unwrap();
        assert!(
            (ga[0] - 0.3).abs() < 1e-4 && (ga[1] - 0.4).abs() < 1e-4 && (gb[0] - 1.2).abs() < 1e-4
        );
    }

    #[test]
    fn small_gradients_are_untouched() {
        let a = Var::new(&[1.0f32], &Device::Cpu).unwrap();
        let loss = (a.as_tensor() * 0.1).unwrap().sum_all().unwrap();
        let mut grads = loss.backward().unwrap();
        let norm = clip_grad_norm(std::slice::from_ref(&a), &mut grads, 0.2).unwrap();
        assert!((norm - 0.1).abs() < 1e-6);
        let g: Vec<f32> = grads.get(a.as_tensor()).unwrap().to_vec1().unwrap();
        assert!((g[0] - 0.1).abs() < 1e-7);
    }
}
