//! One PPO update (habitat-baselines `PPO.update`): `ppo_epoch` passes over the rollout, each split
//! into recurrent minibatches by environment; the policy re-runs each sequence from its stored
//! start state, and every minibatch takes one clipped-gradient Adam step.

use anyhow::Result;
use candle_core::{Device, Tensor};
use rand::Rng;
use zsel_node::nn::Policy;

use crate::collect::MASKED_LOGIT;
use crate::optim::{clip_grad_norm, Adam};
use crate::ppo::loss::{ppo_loss, PpoBatch, PpoCoefficients};
use crate::rollout::{RecurrentMinibatch, RolloutShape, RolloutStorage};

const STOP: usize = zsel_msgs::Action::Stop as usize;

/// Settings of an update.
#[derive(Clone, Copy, Debug)]
pub struct UpdateSettings {
    /// Loss coefficients.
    pub coefficients: PpoCoefficients,
    /// Passes over the rollout.
    pub ppo_epoch: usize,
    /// Minibatches per pass.
    pub num_mini_batch: usize,
    /// Gradient-norm clip.
    pub max_grad_norm: f32,
    /// STOP was masked in the rollouts (`Collector::mask_stop`): mask it here too.
    pub stop_masked: bool,
}

/// Means over the minibatches of an update.
#[derive(Clone, Copy, Debug, Default)]
pub struct UpdateStats {
    /// Clipped surrogate loss.
    pub action_loss: f64,
    /// Value loss.
    pub value_loss: f64,
    /// Policy entropy.
    pub entropy: f64,
    /// Fraction of clipped ratios.
    pub clip_fraction: f64,
    /// KL estimate.
    pub approx_kl: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
}

/// The minibatch's sequence inputs as tensors: (obs, goal, prev, masks, hidden0), sized by the
/// storage's `shape`.
pub fn minibatch_inputs(mb: &RecurrentMinibatch, shape: &RolloutShape) -> Result<[Tensor; 5]> {
    let dev = Device::Cpu;
    let (t, n) = (mb.num_steps, mb.num_envs);
    Ok([
        Tensor::from_slice(&mb.obs, (t, n, shape.obs_dim), &dev)?,
        Tensor::from_slice(&mb.goal, (t, n, shape.goal_dim), &dev)?,
        Tensor::from_slice(&mb.prev_actions, (t, n), &dev)?,
        Tensor::from_slice(&mb.masks, (t, n), &dev)?,
        Tensor::from_slice(
            &mb.hidden0,
            (shape.hidden_layers, n, shape.hidden_size),
            &dev,
        )?,
    ])
}

/// `logits` `[B, A]` with STOP's column replaced by [`MASKED_LOGIT`] (no gradient reaches it).
pub fn mask_stop_logits(logits: &Tensor) -> Result<Tensor> {
    let (b, a) = logits.dims2()?;
    let keep: Vec<f32> = (0..a).map(|i| if i == STOP { 0.0 } else { 1.0 }).collect();
    let fill: Vec<f32> = (0..a)
        .map(|i| if i == STOP { MASKED_LOGIT } else { 0.0 })
        .collect();
    let dev = logits.device();
    let keep = Tensor::from_vec(keep, (1, a), dev)?.broadcast_as((b, a))?;
    let fill = Tensor::from_vec(fill, (1, a), dev)?.broadcast_as((b, a))?;
    Ok((logits.mul(&keep)? + fill)?)
}

/// Runs the update on a full rollout whose returns are computed.
pub fn ppo_update(
    policy: &Policy,
    opt: &mut Adam,
    storage: &RolloutStorage,
    s: &UpdateSettings,
    rng: &mut impl Rng,
) -> Result<UpdateStats> {
    let shape = storage.shape();
    let vars = opt.vars();
    let mut stats = UpdateStats::default();
    let mut count = 0.0;
    let dev = Device::Cpu;
    for _ in 0..s.ppo_epoch {
        for mb in storage.recurrent_minibatches(s.num_mini_batch, rng)? {
            let [obs, goal, prev, masks, h0] = minibatch_inputs(&mb, &shape)?;
            let out = policy.forward_sequence(&obs, &goal, &prev, &masks, &h0)?;
            let b = mb.num_steps * mb.num_envs;
            let mut logits = out.logits.reshape((b, ()))?;
            if s.stop_masked {
                logits = mask_stop_logits(&logits)?;
            }
            let values = out.values.reshape(b)?;
            let loss = ppo_loss(
                &PpoBatch {
                    logits: &logits,
                    values: &values,
                    actions: &Tensor::from_slice(&mb.actions, b, &dev)?,
                    old_log_probs: &Tensor::from_slice(&mb.old_log_probs, b, &dev)?,
                    old_values: &Tensor::from_slice(&mb.old_values, b, &dev)?,
                    returns: &Tensor::from_slice(&mb.returns, b, &dev)?,
                    advantages: &Tensor::from_slice(&mb.advantages, b, &dev)?,
                },
                &s.coefficients,
            )?;
            let mut grads = loss.total.backward()?;
            let norm = clip_grad_norm(&vars, &mut grads, s.max_grad_norm)?;
            opt.step(&grads)?;
            stats.action_loss += loss.action_loss as f64;
            stats.value_loss += loss.value_loss as f64;
            stats.entropy += loss.entropy as f64;
            stats.clip_fraction += loss.clip_fraction as f64;
            stats.approx_kl += loss.approx_kl as f64;
            stats.grad_norm += norm as f64;
            count += 1.0;
        }
    }
    if count > 0.0 {
        stats.action_loss /= count;
        stats.value_loss /= count;
        stats.entropy /= count;
        stats.clip_fraction /= count;
        stats.approx_kl /= count;
        stats.grad_norm /= count;
    }
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collect::{Acting, Collector, FrozenEncoders};
    use crate::envs::toy::ToyEnvs;
    use crate::imitation::tests::{named_vars, tiny_nets};
    use crate::optim::AdamConfig;
    use crate::rollout::RolloutShape;
    use rand::SeedableRng;

    /// Storage for `num_steps` steps of the 4 toy environments.
    fn toy_storage(num_steps: usize) -> RolloutStorage {
        RolloutStorage::new(RolloutShape {
            num_steps,
            num_envs: 4,
            obs_dim: 16,
            goal_dim: 16,
            hidden_layers: 2,
            hidden_size: 16,
        })
        .unwrap()
    }

    fn toy_settings(ppo_epoch: usize, stop_masked: bool) -> UpdateSettings {
        UpdateSettings {
            coefficients: PpoCoefficients {
                clip: 0.2,
                value_loss_coef: 0.5,
                entropy_coef: 0.01,
                clipped_value_loss: true,
            },
            ppo_epoch,
            num_mini_batch: 2,
            max_grad_norm: 0.5,
            stop_masked,
        }
    }

    #[test]
    fn ppo_improves_the_return_on_the_toy_task() {
        let (enc, policy, vars) = tiny_nets();
        let f = |x: &Tensor| enc.forward(x);
        let frozen = FrozenEncoders {
            observation: &f,
            goal: &f,
        };
        let mut col = Collector::new(ToyEnvs::new(4, 32, 8, 9), &frozen, 16, 2, 16, 2, 16).unwrap();
        let mut st = toy_storage(32);
        col.start(&mut st).unwrap();
        let mut opt = Adam::new(
            named_vars(&vars),
            AdamConfig {
                lr: 1e-2,
                ..Default::default()
            },
        )
        .unwrap();
        let settings = toy_settings(4, false);
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let mut first = None;
        for _ in 0..25 {
            col.collect(&mut st, &policy, &frozen, Acting::Sample)
                .unwrap();
            let mean_reward = st.rewards().iter().sum::<f32>() / st.rewards().len() as f32;
            first.get_or_insert(mean_reward);
            let boot = col.bootstrap_values(&policy).unwrap();
            st.compute_returns(&boot, 0.9, 0.95).unwrap();
            let stats = ppo_update(&policy, &mut opt, &st, &settings, &mut rng).unwrap();
            assert!(stats.grad_norm.is_finite() && stats.entropy > 0.0);
            st.after_update();
        }
        col.collect(&mut st, &policy, &frozen, Acting::Sample)
            .unwrap();
        let last = st.rewards().iter().sum::<f32>() / st.rewards().len() as f32;
        let first = first.unwrap();
        assert!(
            first < 0.45 && last > 0.7,
            "mean step reward {first} -> {last}"
        );
    }

    #[test]
    fn masked_stop_gets_no_probability_and_no_gradient() {
        let v = candle_core::Var::from_vec(
            vec![3.0f32, 0.0, 1.0, -1.0, 9.0, 2.0, 0.5, 0.0],
            (2, 4),
            &Device::Cpu,
        )
        .unwrap();
        let masked = mask_stop_logits(v.as_tensor()).unwrap();
        let p: Vec<Vec<f32>> = candle_nn::ops::softmax(&masked, 1)
            .unwrap()
            .to_vec2()
            .unwrap();
        for row in &p {
            assert_eq!(row[STOP], 0.0);
            assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        // The other actions keep their relative odds: 0 and 1 differ by one nat in row 0.
        assert!((p[0][2] / p[0][1] - 1f32.exp()).abs() < 1e-3);
        let (lp, ent) = crate::ppo::loss::action_log_probs_and_entropy(
            &masked,
            &Tensor::new(&[1u32, 3], &Device::Cpu).unwrap(),
        )
        .unwrap();
        assert!(ent.to_scalar::<f32>().unwrap().is_finite());
        let g = lp.sum_all().unwrap().backward().unwrap();
        let g: Vec<Vec<f32>> = g.get(v.as_tensor()).unwrap().to_vec2().unwrap();
        assert_eq!((g[0][STOP], g[1][STOP]), (0.0, 0.0));
        assert!(g[0][1] != 0.0);
    }

    #[test]
    fn a_stop_masked_collector_never_stops_and_its_update_runs() {
        let (enc, policy, vars) = tiny_nets();
        let f = |x: &Tensor| enc.forward(x);
        let frozen = FrozenEncoders {
            observation: &f,
            goal: &f,
        };
        let mut col = Collector::new(ToyEnvs::new(4, 32, 8, 9), &frozen, 16, 2, 16, 2, 16)
            .unwrap()
            .mask_stop(true);
        let mut st = toy_storage(16);
        col.start(&mut st).unwrap();
        col.collect(&mut st, &policy, &frozen, Acting::Sample)
            .unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let batches = st.recurrent_minibatches(1, &mut rng).unwrap();
        let actions: Vec<u32> = batches.iter().flat_map(|b| b.actions.clone()).collect();
        assert_eq!(actions.len(), 16 * 4);
        assert!(actions.iter().all(|a| *a != STOP as u32), "{actions:?}");
        st.compute_returns(&[0.0; 4], 0.99, 0.95).unwrap();
        let mut opt = Adam::new(named_vars(&vars), AdamConfig::default()).unwrap();
        let settings = toy_settings(1, true);
        let stats = ppo_update(&policy, &mut opt, &st, &settings, &mut rng).unwrap();
        // The stored log-probabilities are the masked distribution's: before any change the
        // ratio is 1, so the first minibatch's KL estimate is ~0 (unmasked it would not be).
        assert!(stats.approx_kl.abs() < 0.05, "{stats:?}");
        assert!(stats.entropy.is_finite());
    }
}
