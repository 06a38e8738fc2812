//! Imitation warm start (behaviour cloning with DAgger aggregation): rollouts collected with
//! `Acting::OracleMix` carry the oracle's action as label at every visited state; the policy is
//! trained on whole recurrent sequences with cross-entropy, and its critic on the returns, so
//! PPO starts from an actor that reaches goals and a critic that is not random.

use anyhow::{bail, Result};
use candle_core::{DType, Device, Tensor, Var, D};
use rand::seq::{index, SliceRandom};
use rand::Rng;
use zsel_node::nn::{Policy, VisualEncoder};

use crate::embed::hwc_to_nchw;

use crate::goal_noise::perturb_goals;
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
    /// Relative noise on the goal embeddings the policy is trained on (0: none; `goal_noise`).
    pub goal_noise: f32,
}

/// The observation encoder f_O trained through the policy's sequences (end to end), where the
/// frozen embeddings limit what the policy can learn. Each minibatch re-encodes its stored
/// pixels without gradients, takes the loss gradient at the embeddings, then back-propagates it
/// through f_O for a random `grad_fraction` of the steps (scaled to stay unbiased), so memory
/// and time stay bounded while every step's embedding is current.
pub struct EncoderTraining<'a> {
    /// f_O over variables.
    pub net: &'a VisualEncoder,
    /// Its optimiser (its own learning rate, lower than the policy's).
    pub opt: &'a mut Adam,
    /// Side of the stored square images.
    pub resolution: usize,
    /// Fraction of a minibatch's steps whose embedding gradient reaches f_O.
    pub grad_fraction: f32,
    /// Images per encoder forward chunk.
    pub chunk: usize,
}

impl EncoderTraining<'_> {
    /// Embeddings `[b, e]` of a minibatch's pixels, without gradients.
    fn embed(&self, x: &Tensor) -> Result<Tensor> {
        let b = x.dim(0)?;
        let mut parts = Vec::new();
        let mut start = 0;
        while start < b {
            let m = self.chunk.min(b - start);
            parts.push(self.net.forward(&x.narrow(0, start, m)?)?.detach());
            start += m;
        }
        Ok(Tensor::cat(&parts, 0)?)
    }

    /// One f_O step from the loss gradient `grad` `[b, e]` at the embeddings of `x`.
    fn step(&mut self, x: &Tensor, grad: &Tensor, rng: &mut impl Rng) -> Result<()> {
        let b = x.dim(0)?;
        let k = ((b as f32 * self.grad_fraction).ceil() as usize).clamp(1, b);
        let mut rows: Vec<u32> = index::sample(rng, b, k)
            .into_iter()
            .map(|i| i as u32)
            .collect();
        rows.sort_unstable();
        let mut grads = encoder_grads(self.net, x, grad, &rows)?;
        clip_grad_norm(&self.opt.vars(), &mut grads, 1.0)?;
        self.opt.step(&grads)
    }
}

/// Gradients of f_O's variables given the loss gradient `grad` `[b, e]` at its embeddings of
/// `x`, estimated from the batch rows `rows` (scaled by b / |rows|; all rows give the exact
/// end-to-end gradient): the backward of the surrogate Σ f_O(x_rows) ⊙ grad_rows.
pub fn encoder_grads(
    net: &VisualEncoder,
    x: &Tensor,
    grad: &Tensor,
    rows: &[u32],
) -> Result<candle_core::backprop::GradStore> {
    let b = x.dim(0)?;
    let k = rows.len();
    if k == 0 || rows.iter().any(|r| *r as usize >= b) {
        bail!("encoder_grads: rows must be non-empty indices below {b}");
    }
    let idx = Tensor::from_slice(rows, k, x.device())?;
    let g = (grad.index_select(&idx, 0)? * (b as f64 / k as f64))?;
    let y = net.forward(&x.index_select(&idx, 0)?)?;
    Ok((y * g)?.sum_all()?.backward()?)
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
    mut encoder: Option<&mut EncoderTraining<'_>>,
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
            let mut mb = RecurrentMinibatch::concat_envs(group, shape.hidden_layers)?;
            perturb_goals(&mut mb.goal, shape.goal_dim, s.goal_noise, rng);
            let [obs, goal, prev, masks, h0] = minibatch_inputs(&mb, &shape)?;
            let b = mb.num_steps * mb.num_envs;
            // With f_O in training, the embeddings come fresh from the stored pixels, as a
            // variable whose gradient is then pushed through f_O.
            let fresh = match encoder.as_deref() {
                Some(enc) => {
                    if mb.obs_pixels.is_empty() {
                        bail!("imitation: training f_O needs rollouts that keep pixels");
                    }
                    let x = hwc_to_nchw(&mb.obs_pixels, b, enc.resolution, &dev)?;
                    let e = Var::from_tensor(&enc.embed(&x)?.reshape(obs.dims())?)?;
                    Some((x, e))
                }
                None => None,
            };
            let obs = fresh
                .as_ref()
                .map(|(_, e)| e.as_tensor().clone())
                .unwrap_or(obs);
            let out = policy.forward_sequence(&obs, &goal, &prev, &masks, &h0)?;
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
            if let (Some(enc), Some((x, e))) = (encoder.as_deref_mut(), &fresh) {
                if let Some(g) = grads.get(e.as_tensor()) {
                    enc.step(x, &g.reshape((b, ()))?, rng)?;
                }
            }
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

    /// A tiny encoder (32×32 input, 16 features) over variables seeded by `seed`, with them.
    fn tiny_encoder(seed: u64) -> (VisualEncoder, VarMap) {
        let cfg = ResNet9Config {
            resolution: 32,
            base_planes: 8,
            num_groups: 4,
            flat_size: 64,
            ..ResNet9Config::reference()
        };
        let vars = VarMap::new();
        let enc = VisualEncoder::new(cfg, 16, seeded_var_builder(&vars, seed, &Device::Cpu));
        (enc.unwrap(), vars)
    }

    /// A tiny frozen encoder and a small policy for loop tests.
    pub(crate) fn tiny_nets() -> (VisualEncoder, Policy, VarMap) {
        let (enc, _) = tiny_encoder(11);
        let pol_vars = VarMap::new();
        let pcfg = PolicyConfig {
            embedding_size: 16,
            prev_action_size: 4,
            hidden_size: 16,
            num_layers: 2,
            goal_match: true,
            extra_inputs: 0,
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

    /// The rollout shape of the toy loop tests (4 envs, 16 steps, tiny nets).
    const TOY_SHAPE: RolloutShape = RolloutShape {
        num_steps: 16,
        num_envs: 4,
        obs_dim: 16,
        goal_dim: 16,
        hidden_layers: 2,
        hidden_size: 16,
    };

    /// A collector over 4 toy envs of 32×32 pixels.
    fn toy_collector(enc: &FrozenEncoders<'_>) -> Collector<ToyEnvs> {
        Collector::new(ToyEnvs::new(4, 32, 8, 5), enc, 16, 2, 16, 1, 20).unwrap()
    }

    /// `rollouts` oracle rollouts (returns computed) in a buffer; `pixel_len` > 0 keeps pixels.
    fn oracle_buffer(
        col: &mut Collector<ToyEnvs>,
        policy: &Policy,
        enc: &FrozenEncoders<'_>,
        rollouts: usize,
        pixel_len: usize,
    ) -> ImitationBuffer {
        let mut buffer = ImitationBuffer::new(10_000);
        for _ in 0..rollouts {
            let mut st = RolloutStorage::new(TOY_SHAPE)
                .unwrap()
                .keep_pixels(pixel_len);
            col.start(&mut st).unwrap();
            col.collect(&mut st, policy, enc, Acting::OracleMix { beta: 1.0 })
                .unwrap();
            let boot = col.bootstrap_values(policy).unwrap();
            st.compute_returns(&boot, 0.99, 0.95).unwrap();
            buffer.push(st);
        }
        buffer
    }

    #[test]
    fn behaviour_cloning_learns_the_oracle_on_the_toy_task() {
        let (enc, policy, vars) = tiny_nets();
        let f = |x: &Tensor| enc.forward(x);
        let frozen = FrozenEncoders {
            observation: &f,
            goal: &f,
        };
        let mut col = toy_collector(&frozen);
        let shape = TOY_SHAPE;
        let buffer = oracle_buffer(&mut col, &policy, &frozen, 6, 0);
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
            goal_noise: 0.0,
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(0);
        let first = imitation_update(
            &policy,
            &mut opt,
            None,
            &buffer,
            &ImitationSettings { epochs: 1, ..s },
            &mut rng,
        )
        .unwrap();
        imitation_update(&policy, &mut opt, None, &buffer, &s, &mut rng).unwrap();
        let last = imitation_update(
            &policy,
            &mut opt,
            None,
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

    /// The encoder that the end-to-end tests train.
    fn trainable_encoder() -> (VisualEncoder, VarMap) {
        tiny_encoder(21)
    }

    #[test]
    fn the_surrogate_gives_the_end_to_end_encoder_gradient() {
        let (_, policy, _) = tiny_nets();
        let (enc, enc_vars) = trainable_encoder();
        let (t, n) = (3, 2);
        let x = Tensor::rand(0f32, 255.0, (t * n, 3, 32, 32), &Device::Cpu).unwrap();
        let goal = Tensor::rand(0f32, 1.0, (n, 16), &Device::Cpu).unwrap();
        let prev = Tensor::zeros((t, n), DType::U32, &Device::Cpu).unwrap();
        let masks = Tensor::ones((t, n), DType::F32, &Device::Cpu).unwrap();
        let h0 = Tensor::zeros((2, n, 16), DType::F32, &Device::Cpu).unwrap();
        let loss_of = |obs: &Tensor| -> Tensor {
            let out = policy
                .forward_sequence(&obs.reshape((t, n, 16)).unwrap(), &goal, &prev, &masks, &h0)
                .unwrap();
            (out.logits.sqr().unwrap().mean_all().unwrap() + out.values.mean_all().unwrap())
                .unwrap()
        };
        // End to end: one graph from pixels to loss.
        let direct = loss_of(&enc.forward(&x).unwrap()).backward().unwrap();
        // Surrogate: the loss gradient at detached embeddings, pushed through f_O.
        let e = Var::from_tensor(&enc.forward(&x).unwrap().detach()).unwrap();
        let g = loss_of(e.as_tensor()).backward().unwrap();
        let g = g.get(e.as_tensor()).unwrap().clone();
        let rows: Vec<u32> = (0..(t * n) as u32).collect();
        let via = encoder_grads(&enc, &x, &g, &rows).unwrap();
        let mut checked = 0;
        for (name, var) in named_vars(&enc_vars) {
            let (Some(a), Some(b)) = (direct.get(var.as_tensor()), via.get(var.as_tensor())) else {
                continue;
            };
            let diff = (a - b).unwrap().abs().unwrap().max_all().unwrap();
            let scale = a
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            let diff = diff.to_scalar::<f32>().unwrap();
            assert!(
                diff <= 1e-4 * scale.max(1e-6),
                "{name}: {diff} vs scale {scale}"
            );
            checked += 1;
        }
        assert!(checked > 4, "only {checked} encoder tensors had gradients");
        assert!(encoder_grads(&enc, &x, &g, &[]).is_err());
        assert!(encoder_grads(&enc, &x, &g, &[99]).is_err());
    }

    #[test]
    fn imitation_trains_the_observation_encoder_from_kept_pixels() {
        let (_, policy, pol_vars) = tiny_nets();
        let (enc, enc_vars) = trainable_encoder();
        let f = |x: &Tensor| enc.forward(x);
        let live = FrozenEncoders {
            observation: &f,
            goal: &f,
        };
        let mut col = toy_collector(&live);
        let buffer = oracle_buffer(&mut col, &policy, &live, 3, 32 * 32 * 3);
        let settings = ImitationSettings {
            epochs: 1,
            num_mini_batch: 2,
            merge: 1,
            value_loss_coef: 0.05,
            max_grad_norm: 1.0,
            goal_noise: 0.0,
        };
        let mut opt = Adam::new(named_vars(&pol_vars), AdamConfig::default()).unwrap();
        let mut enc_opt = Adam::new(
            crate::checkpoint::trainable_vars(&enc_vars),
            AdamConfig {
                lr: 1e-3,
                ..Default::default()
            },
        )
        .unwrap();
        // Copies: a detached tensor shares its variable's storage.
        let before: Vec<(String, Tensor)> = crate::checkpoint::varmap_tensors(&enc_vars, "")
            .into_iter()
            .map(|(k, t)| (k, t.copy().unwrap()))
            .collect();
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let mut training = EncoderTraining {
            net: &enc,
            opt: &mut enc_opt,
            resolution: 32,
            grad_fraction: 0.5,
            chunk: 8,
        };
        let stats = imitation_update(
            &policy,
            &mut opt,
            Some(&mut training),
            &buffer,
            &settings,
            &mut rng,
        )
        .unwrap();
        assert_eq!(stats.minibatches, 6);
        assert_eq!(enc_opt.steps(), 6);
        let after = crate::checkpoint::varmap_tensors(&enc_vars, "");
        let changed = before
            .iter()
            .zip(&after)
            .filter(|((_, a), (_, b))| {
                let d = (a - b).unwrap().abs().unwrap().max_all().unwrap();
                d.to_scalar::<f32>().unwrap() > 0.0
            })
            .count();
        assert!(changed > 4, "{changed} encoder tensors changed");
        // Rollouts without pixels cannot train f_O: a clear error, not silence.
        let plain = oracle_buffer(&mut col, &policy, &live, 1, 0);
        let mut training = EncoderTraining {
            net: &enc,
            opt: &mut enc_opt,
            resolution: 32,
            grad_fraction: 0.5,
            chunk: 8,
        };
        let err = imitation_update(
            &policy,
            &mut opt,
            Some(&mut training),
            &plain,
            &settings,
            &mut rng,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("keep pixels"), "{err}");
    }
}
