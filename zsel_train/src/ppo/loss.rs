//! The PPO objective of habitat-baselines as the official ZER config uses it: clipped surrogate,
//! clipped value loss (0.5 · max of squared errors), entropy bonus; advantages not normalised.

use anyhow::Result;
use candle_core::{DType, Tensor, D};

/// PPO coefficients.
#[derive(Clone, Copy, Debug)]
pub struct PpoCoefficients {
    /// Surrogate and value clip range (0.2).
    pub clip: f32,
    /// Weight of the value loss in the total (0.5).
    pub value_loss_coef: f32,
    /// Weight of the entropy bonus (0.01).
    pub entropy_coef: f32,
    /// Whether the value loss is clipped around the old values (true in habitat-baselines).
    pub clipped_value_loss: bool,
}

/// The loss to back-propagate plus scalar diagnostics.
pub struct PpoLoss {
    /// value_loss_coef · value_loss + action_loss − entropy_coef · entropy.
    pub total: Tensor,
    /// Clipped surrogate loss (−mean min(r·A, clip(r)·A)).
    pub action_loss: f32,
    /// 0.5 · mean max((v − R)², (v_clipped − R)²).
    pub value_loss: f32,
    /// Mean policy entropy in nats.
    pub entropy: f32,
    /// Fraction of samples whose ratio left [1 − clip, 1 + clip].
    pub clip_fraction: f32,
    /// Mean (old_log_prob − new_log_prob), a KL estimate.
    pub approx_kl: f32,
}

/// Inputs of one minibatch; `logits` `[B, A]` and `values` `[B]` are from the current policy.
pub struct PpoBatch<'a> {
    /// Action logits of the current policy.
    pub logits: &'a Tensor,
    /// Value predictions of the current policy, `[B]`.
    pub values: &'a Tensor,
    /// Actions taken, u32 `[B]`.
    pub actions: &'a Tensor,
    /// Log-probabilities of those actions under the acting policy, `[B]`.
    pub old_log_probs: &'a Tensor,
    /// Value predictions of the acting policy, `[B]`.
    pub old_values: &'a Tensor,
    /// GAE returns, `[B]`.
    pub returns: &'a Tensor,
    /// GAE advantages, `[B]`.
    pub advantages: &'a Tensor,
}

/// Log-probabilities of `actions` (u32 `[B]`) and the mean entropy, from logits `[B, A]`.
pub fn action_log_probs_and_entropy(logits: &Tensor, actions: &Tensor) -> Result<(Tensor, Tensor)> {
    let log_p = candle_nn::ops::log_softmax(logits, D::Minus1)?;
    let chosen = log_p
        .gather(&actions.to_dtype(DType::U32)?.unsqueeze(1)?, 1)?
        .squeeze(1)?;
    let p = log_p.exp()?;
    let entropy = (p * &log_p)?.sum(D::Minus1)?.neg()?.mean_all()?;
    Ok((chosen, entropy))
}

/// The PPO loss of one minibatch.
pub fn ppo_loss(batch: &PpoBatch<'_>, c: &PpoCoefficients) -> Result<PpoLoss> {
    let clip = c.clip as f64;
    let (new_log_probs, entropy) = action_log_probs_and_entropy(batch.logits, batch.actions)?;
    let log_ratio = (&new_log_probs - batch.old_log_probs)?;
    let ratio = log_ratio.exp()?;
    let surr1 = (&ratio * batch.advantages)?;
    let surr2 = (ratio.clamp(1.0 - clip, 1.0 + clip)? * batch.advantages)?;
    let action_loss = surr1.minimum(&surr2)?.mean_all()?.neg()?;

    let value_err = (batch.values - batch.returns)?.sqr()?;
    let value_loss = if c.clipped_value_loss {
        let delta = (batch.values - batch.old_values)?.clamp(-clip, clip)?;
        let clipped = ((batch.old_values + delta)? - batch.returns)?.sqr()?;
        (value_err.maximum(&clipped)?.mean_all()? * 0.5)?
    } else {
        (value_err.mean_all()? * 0.5)?
    };
    let total = ((&value_loss * c.value_loss_coef as f64)? + &action_loss)?;
    let total = (total - (&entropy * c.entropy_coef as f64)?)?;

    let ratio_host: Vec<f32> = ratio.detach().to_vec1()?;
    let outside = ratio_host
        .iter()
        .filter(|r| (**r - 1.0).abs() > c.clip)
        .count();
    let approx_kl = log_ratio.detach().neg()?.mean_all()?.to_scalar::<f32>()?;
    Ok(PpoLoss {
        action_loss: action_loss.detach().to_scalar()?,
        value_loss: value_loss.detach().to_scalar()?,
        entropy: entropy.detach().to_scalar()?,
        clip_fraction: outside as f32 / ratio_host.len().max(1) as f32,
        approx_kl,
        total,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn t(v: &[f32]) -> Tensor {
        Tensor::new(v, &Device::Cpu).unwrap()
    }

    fn log_softmax_host(row: &[f32]) -> Vec<f32> {
        let m = row.iter().cloned().fold(f32::MIN, f32::max);
        let z: f32 = row.iter().map(|x| (x - m).exp()).sum::<f32>().ln() + m;
        row.iter().map(|x| x - z).collect()
    }

    #[test]
    fn matches_a_hand_computed_case() {
        let logits_host = [
            [1.0f32, 0.0, -1.0, 0.5],
            [0.2, 0.3, 0.1, -0.4],
            [2.0, -2.0, 0.0, 0.0],
        ];
        let actions = [0u32, 3, 1];
        let old_lp = [-1.2f32, -1.0, -5.0];
        let adv = [1.0f32, -2.0, 3.0];
        let values = [0.5f32, 2.0, -0.4];
        let old_values = [0.0f32, 1.0, 0.0];
        let returns = [1.0f32, 0.5, 1.0];
        let c = PpoCoefficients {
            clip: 0.2,
            value_loss_coef: 0.5,
            entropy_coef: 0.01,
            clipped_value_loss: true,
        };

        let flat: Vec<f32> = logits_host.iter().flatten().cloned().collect();
        let logits = Tensor::from_vec(flat, (3, 4), &Device::Cpu).unwrap();
        let out = ppo_loss(
            &PpoBatch {
                logits: &logits,
                values: &t(&values),
                actions: &Tensor::new(&actions[..], &Device::Cpu).unwrap(),
                old_log_probs: &t(&old_lp),
                old_values: &t(&old_values),
                returns: &t(&returns),
                advantages: &t(&adv),
            },
            &c,
        )
        .unwrap();

        // The same formulas, written out on the host.
        let mut action_loss = 0.0;
        let mut value_loss = 0.0;
        let mut entropy = 0.0;
        for i in 0..3 {
            let lp = log_softmax_host(&logits_host[i]);
            entropy += -lp.iter().map(|l| l.exp() * l).sum::<f32>() / 3.0;
            let r = (lp[actions[i] as usize] - old_lp[i]).exp();
            let s1 = r * adv[i];
            let s2 = r.clamp(0.8, 1.2) * adv[i];
            action_loss += -s1.min(s2) / 3.0;
            let vc = old_values[i] + (values[i] - old_values[i]).clamp(-0.2, 0.2);
            let e1 = (values[i] - returns[i]).powi(2);
            let e2 = (vc - returns[i]).powi(2);
            value_loss += 0.5 * e1.max(e2) / 3.0;
        }
        let total = 0.5 * value_loss + action_loss - 0.01 * entropy;
        assert!(
            (out.action_loss - action_loss).abs() < 1e-5,
            "{} {}",
            out.action_loss,
            action_loss
        );
        assert!((out.value_loss - value_loss).abs() < 1e-5);
        assert!((out.entropy - entropy).abs() < 1e-5);
        let got_total: f32 = out.total.to_scalar().unwrap();
        assert!((got_total - total).abs() < 1e-5);
        // Sample 2's ratio exp(lp - (-5)) is far above 1.2: at least that one is clipped.
        assert!(out.clip_fraction >= 1.0 / 3.0);
    }

    #[test]
    fn clipped_surrogate_gives_no_gradient_beyond_the_clip() {
        // A positive advantage with the ratio already above 1 + clip: no incentive to go further.
        let logits =
            Var::from_tensor(&Tensor::new(&[[3.0f32, 0.0, 0.0, 0.0]], &Device::Cpu).unwrap())
                .unwrap();
        let lp0 = log_softmax_host(&[3.0, 0.0, 0.0, 0.0])[0];
        let c = PpoCoefficients {
            clip: 0.2,
            value_loss_coef: 0.0,
            entropy_coef: 0.0,
            clipped_value_loss: true,
        };
        let zero = t(&[0.0]);
        let out = ppo_loss(
            &PpoBatch {
                logits: logits.as_tensor(),
                values: &zero,
                actions: &Tensor::new(&[0u32], &Device::Cpu).unwrap(),
                old_log_probs: &t(&[lp0 - 1.0]),
                old_values: &zero,
                returns: &zero,
                advantages: &t(&[1.0]),
            },
            &c,
        )
        .unwrap();
        let grads = out.total.backward().unwrap();
        let g: Vec<Vec<f32>> = grads.get(logits.as_tensor()).unwrap().to_vec2().unwrap();
        assert!(g[0].iter().all(|x| x.abs() < 1e-7), "{g:?}");

        // Inside the clip range the gradient pushes the chosen logit up.
        let out = ppo_loss(
            &PpoBatch {
                logits: logits.as_tensor(),
                values: &zero,
                actions: &Tensor::new(&[0u32], &Device::Cpu).unwrap(),
                old_log_probs: &t(&[lp0]),
                old_values: &zero,
                returns: &zero,
                advantages: &t(&[1.0]),
            },
            &c,
        )
        .unwrap();
        let grads = out.total.backward().unwrap();
        let g: Vec<Vec<f32>> = grads.get(logits.as_tensor()).unwrap().to_vec2().unwrap();
        assert!(g[0][0] < 0.0, "{g:?}");
    }
}
