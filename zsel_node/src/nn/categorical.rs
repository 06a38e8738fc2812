//! The categorical action distribution over the policy's logits: probabilities, log-probs of
//! taken actions and entropy (for PPO), all differentiable, over the last dimension.

use candle_core::{Result, Tensor, D};
use candle_nn::ops::{log_softmax, softmax_last_dim};

/// Probabilities [.., A] from logits [.., A].
pub fn probabilities(logits: &Tensor) -> Result<Tensor> {
    softmax_last_dim(logits)
}

/// Log-probabilities [.., A] from logits [.., A].
pub fn log_probabilities(logits: &Tensor) -> Result<Tensor> {
    log_softmax(logits, D::Minus1)
}

/// Log-probability of each taken action: logits [.., A], actions [..] (u32) → [..].
pub fn action_log_probs(logits: &Tensor, actions: &Tensor) -> Result<Tensor> {
    let logp = log_probabilities(logits)?;
    let idx = actions
        .to_dtype(candle_core::DType::U32)?
        .unsqueeze(D::Minus1)?;
    logp.contiguous()?
        .gather(&idx.contiguous()?, D::Minus1)?
        .squeeze(D::Minus1)
}

/// Entropy −Σ p log p of each distribution: logits [.., A] → [..].
pub fn entropy(logits: &Tensor) -> Result<Tensor> {
    let logp = log_probabilities(logits)?;
    (logp.exp()? * &logp)?.sum(D::Minus1)?.neg()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn log_probs_and_entropy_match_closed_forms() -> Result<()> {
        let dev = Device::Cpu;
        let logits = Tensor::new(&[[0f32, 0., 0., 0.], [1., 2., 3., 4.]], &dev)?;
        let ent = entropy(&logits)?.to_vec1::<f32>()?;
        assert!((ent[0] - 4f32.ln()).abs() < 1e-6);
        let lp = action_log_probs(&logits, &Tensor::new(&[2u32, 3], &dev)?)?.to_vec1::<f32>()?;
        let z: f32 = (1..=4).map(|v| (v as f32).exp()).sum();
        assert!((lp[0] + 4f32.ln()).abs() < 1e-6);
        assert!((lp[1] - (4.0 - z.ln())).abs() < 1e-5);
        let p = probabilities(&logits)?.sum(1)?.to_vec1::<f32>()?;
        assert!(p.iter().all(|s| (s - 1.0).abs() < 1e-6));
        Ok(())
    }
}
