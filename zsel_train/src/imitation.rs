//! Imitation warm start (behaviour cloning with DAgger aggregation): rollouts collected with
//! `Acting::OracleMix` carry the oracle's action as label at every visited state; the policy is
//! trained on whole recurrent sequences with cross-entropy, and its critic on the returns, so
//! PPO starts from an actor that reaches goals and a critic that is not random.

use anyhow::Result;
use candle_core::{DType, Device, Tensor, D};
use rand::seq::SliceRandom;
use rand::Rng;
use zsel_node::nn::Policy;

use crate::optim::{clip_grad_norm, Adam};
use crate::ppo::update::minibatch_inputs;
use crate::rollout::{RecurrentMinibatch, RolloutStorage};

/// Settings of an imitation update.
#[derive(Clone, Copy, Debug)]
pub struct ImitationSettings {
    /// Passes over the aggregated buffer.
    pub epochs: usize,
    /// Recurrent minibatches per stored rollout (split by environment).
    pub num_mini_batch: usize,
    /// Minibatches joined side by side into one training batch (wider batches amortise the
    /// GRU's per-step overhead; 1 = train each minibatch alone).
    pub merge: usize,
    /// Weight of the critic's regression loss next to the cross-entropy.
    pub value_loss_coef: f32,
    /// Gradient-norm clip.
    pub max_grad_norm: f32,
}

/// Means over an update.
#[derive(Clone, Copy, Debug, Default)]
pub struct ImitationStats {
    /// Cross-entropy of the oracle labels.
    pub cross_entropy: f64,
    /// Fraction of steps where the policy's argmax equals the oracle's label.
    pub accuracy: f64,
    /// 0.5 · MSE of the value to the returns.
    pub value_loss: f64,
    /// Minibatches trained.
    pub minibatches: u64,
}

/// The aggregated DAgger data: whole rollouts, the oldest dropped past `max_steps`.
pub struct ImitationBuffer {
    rollouts: Vec<RolloutStorage>,
    max_steps: usize,
}

impl ImitationBuffer {
    /// An empty buffer holding at most `max_steps` env steps.
    pub fn new(max_steps: usize) -> Self {
        ImitationBuffer {
            rollouts: Vec::new(),
            max_steps,
        }
    }

    /// Adds a finished rollout (returns computed).
    pub fn push(&mut self, rollout: RolloutStorage) {
        self.rollouts.push(rollout);
        while self.steps() > self.max_steps && self.rollouts.len() > 1 {
            self.rollouts.remove(0);
        }
    }

    /// Env steps held.
    pub fn steps(&self) -> usize {
        self.rollouts
            .iter()
            .map(|r| r.shape().num_steps * r.shape().num_envs)
            .sum()
    }

    /// Rollouts held.
    pub fn len(&self) -> usize {
        self.rollouts.len()
    }

    /// Whether it holds nothing.
    pub fn is_empty(&self) -> bool {
        self.rollouts.is_empty()
    }
}

/// Trains `policy` on the buffer.
pub fn imitation_update(
    policy: &Policy,
    opt: &mut Adam,
    buffer: &ImitationBuffer,
    s: &ImitationSettings,
    rng: &mut impl Rng,
) -> Result<ImitationStats> {
    let vars = opt.vars();
    let mut stats = ImitationStats::default();
    let mut correct = 0.0;
    let mut total = 0.0;
    let dev = Device::Cpu;
    let Some(shape) = buffer.rollouts.first().map(|r| r.shape()) else {
        return Ok(stats);
    };
    for _ in 0..s.epochs {
        let mut pieces = Vec::new();
        for storage in &buffer.rollouts {
            pieces.extend(storage.recurrent_minibatches(s.num_mini_batch, rng)?);
        }
        pieces.shuffle(rng);
        for group in pieces.chunks(s.merge.max(1)) {
            let mb = RecurrentMinibatch::concat_envs(group, shape.hidden_layers)?;
            let [obs, goal, prev, masks, h0] =
                minibatch_inputs(&mb, shape.obs_dim, shape.hidden_layers, shape.hidden_size)?;
            let out = policy.forward_sequence(&obs, &goal, &prev, &masks, &h0)?;
            let b = mb.num_steps * mb.num_envs;
            let logits = out.logits.reshape((b, ()))?;
            let labels = Tensor::from_slice(&mb.actions, b, &dev)?;
            let log_p = candle_nn::ops::log_softmax(&logits, D::Minus1)?;
            let ce = log_p.gather(&labels.unsqueeze(1)?, 1)?.mean_all()?.neg()?;
            let returns = Tensor::from_slice(&mb.returns, b, &dev)?;
            let value_loss = ((out.values.reshape(b)? - returns)?.sqr()?.mean_all()? * 0.5)?;
            let loss = (&ce + (&value_loss * s.value_loss_coef as f64)?)?;
            let mut grads = loss.backward()?;
            clip_grad_norm(&vars, &mut grads, s.max_grad_norm)?;
            opt.step(&grads)?;
            let pred: Vec<u32> = logits
                .detach()
                .argmax(D::Minus1)?
                .to_dtype(DType::U32)?
                .to_vec1()?;
            correct += pred.iter().zip(&mb.actions).filter(|(p, l)| p == l).count() as f64;
            total += b as f64;
            stats.cross_entropy += ce.to_scalar::<f32>()? as f64;
            stats.value_loss += value_loss.to_scalar::<f32>()? as f64;
            stats.minibatches += 1;
        }
    }
    if stats.minibatches > 0 {
        stats.cross_entropy /= stats.minibatches as f64;
        stats.value_loss /= stats.minibatches as f64;
        stats.accuracy = correct / total.max(1.0);
    }
    Ok(stats)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::collect::{Acting, Collector, FrozenEncoders};
    use crate::envs::toy::ToyEnvs;
    use crate::optim::AdamConfig;
    use crate::rollout::RolloutShape;
    use candle_nn::VarMap;
    use rand::SeedableRng;
    use zsel_node::nn::{seeded_var_builder, PolicyConfig, ResNet9Config, VisualEncoder};

    /// A tiny frozen encoder and a small policy for loop tests.
    pub(crate) fn tiny_nets() -> (VisualEncoder, Policy, VarMap) {
        let cfg = ResNet9Config {
            resolution: 32,
            base_planes: 8,
            num_groups: 4,
            flat_size: 64,
            ..ResNet9Config::reference()
        };
        let enc_vars = VarMap::new();
        let enc =
            VisualEncoder::new(cfg, 16, seeded_var_builder(&enc_vars, 11, &Device::Cpu)).unwrap();
        let pol_vars = VarMap::new();
        let pcfg = PolicyConfig {
            embedding_size: 16,
            prev_action_size: 4,
            hidden_size: 16,
            num_layers: 2,
            goal_match: true,
        };
        let policy = Policy::new(pcfg, seeded_var_builder(&pol_vars, 12, &Device::Cpu)).unwrap();
        (enc, policy, pol_vars)
    }

    pub(crate) fn named_vars(vm: &VarMap) -> Vec<(String, candle_core::Var)> {
        vm.data()
            .lock()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect()
    }

    #[test]
    fn behaviour_cloning_learns_the_oracle_on_the_toy_task() {
        let (enc, policy, vars) = tiny_nets();
        let f = |x: &Tensor| enc.forward(x);
        let frozen = FrozenEncoders {
            observation: &f,
            goal: &f,
        };
        let mut col = Collector::new(ToyEnvs::new(4, 32, 8, 5), &frozen, 16, 2, 16, 1, 20).unwrap();
        let shape = RolloutShape {
            num_steps: 16,
            num_envs: 4,
            obs_dim: 16,
            goal_dim: 16,
            hidden_layers: 2,
            hidden_size: 16,
        };
        let mut buffer = ImitationBuffer::new(10_000);
        for _ in 0..6 {
            let mut st = RolloutStorage::new(shape).unwrap();
            col.start(&mut st).unwrap();
            col.collect(&mut st, &policy, &frozen, Acting::OracleMix { beta: 1.0 })
                .unwrap();
            let boot = col.bootstrap_values(&policy).unwrap();
            st.compute_returns(&boot, 0.99, 0.95).unwrap();
            buffer.push(st);
        }
        assert_eq!(buffer.steps(), 6 * 64);
        let mut opt = Adam::new(
            named_vars(&vars),
            AdamConfig {
                lr: 1e-2,
                ..Default::default()
            },
        )
        .unwrap();
        let s = ImitationSettings {
            epochs: 30,
            num_mini_batch: 2,
            merge: 2,
            value_loss_coef: 0.05,
            max_grad_norm: 1.0,
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(0);
        let first = imitation_update(
            &policy,
            &mut opt,
            &buffer,
            &ImitationSettings { epochs: 1, ..s },
            &mut rng,
        )
        .unwrap();
        imitation_update(&policy, &mut opt, &buffer, &s, &mut rng).unwrap();
        let last = imitation_update(
            &policy,
            &mut opt,
            &buffer,
            &ImitationSettings { epochs: 1, ..s },
            &mut rng,
        )
        .unwrap();
        assert!(
            last.cross_entropy < first.cross_entropy,
            "{first:?} -> {last:?}"
        );
        assert!(last.accuracy > 0.9, "{last:?}");
        // Acting on its own now, the policy matches the oracle almost always.
        col.window = crate::collect::EpisodeWindow::new(20);
        for _ in 0..2 {
            let mut st = RolloutStorage::new(shape).unwrap();
            col.start(&mut st).unwrap();
            col.collect(&mut st, &policy, &frozen, Acting::OracleMix { beta: 0.0 })
                .unwrap();
        }
        let (_, _, spl, _) = col.window.means();
        assert!(
            spl > 0.8,
            "mean fraction of oracle actions in the last episodes: {spl}"
        );
    }
}
