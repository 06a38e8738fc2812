//! The navigation policy π of ZER: previous-action embedding + [obs, goal, prev action] → 2-layer
//! GRU with episode-start masking → actor (4 logits) and critic (value). Usable one step at a
//! time (runtime) or over [T, N] sequences (PPO recurrent minibatches). Optionally the input also
//! carries the goal-match features (unit obs ⊙ unit goal): a GRU's input projection is linear and
//! cannot form the obs·goal similarity itself, which frozen encoders (not trained end-to-end
//! through the policy) leave it to compute.

use super::gru::Gru;
use super::layers::linear_with_init;
use candle_core::{bail, DType, Device, Result, Tensor, D};
use candle_nn::{Embedding, Init, Module, VarBuilder};
use zsel_msgs::Action;

/// Sizes of the policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PolicyConfig {
    /// Size of the observation and of the goal embedding (128).
    pub embedding_size: usize,
    /// Size of the previous-action embedding (32).
    pub prev_action_size: usize,
    /// GRU hidden size (128).
    pub hidden_size: usize,
    /// GRU layers (2).
    pub num_layers: usize,
    /// Append the goal-match features `E · (obs/‖obs‖) ⊙ (goal/‖goal‖)` to the GRU input.
    pub goal_match: bool,
    /// Features appended to each observation embedding (`agent::VisitFeatures`; 0: none). The
    /// observation the policy takes is then [embedding ‖ features], and the GRU input ends with
    /// the features, so a policy widened with zero weights for them acts as before.
    pub extra_inputs: usize,
}

impl PolicyConfig {
    /// The reference sizes: 128 + 128 + 32 = 288 → GRU(128) × 2.
    pub fn reference() -> Self {
        PolicyConfig {
            embedding_size: 128,
            prev_action_size: 32,
            hidden_size: 128,
            num_layers: 2,
            goal_match: false,
            extra_inputs: 0,
        }
    }

    /// Size of the GRU input: obs, goal, (goal match,) previous action, extra features.
    pub fn input_size(&self) -> usize {
        (2 + self.goal_match as usize) * self.embedding_size
            + self.prev_action_size
            + self.extra_inputs
    }

    /// Size of the observation the policy takes: the embedding and the extra features.
    pub fn observation_size(&self) -> usize {
        self.embedding_size + self.extra_inputs
    }
}

/// Number of actions (STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT).
pub const NUM_ACTIONS: usize = Action::ALL.len();

/// What the policy computes for a step or a sequence.
#[derive(Clone, Debug)]
pub struct PolicyOutput {
    /// Action logits [N, 4] (step) or [T, N, 4] (sequence), in `Action::ALL` order.
    pub logits: Tensor,
    /// Value estimates [N] or [T, N].
    pub values: Tensor,
    /// The GRU state after the last step [layers, N, hidden].
    pub hidden: Tensor,
}

/// The recurrent actor-critic.
#[derive(Clone, Debug)]
pub struct Policy {
    config: PolicyConfig,
    prev_action_embedding: Embedding,
    gru: Gru,
    actor: candle_nn::Linear,
    critic: candle_nn::Linear,
}

impl Policy {
    /// Builds the policy; tensor names `prev_action_embedding.weight`, `gru.*`, `actor.*`,
    /// `critic.*`. The actor starts near uniform (std 0.01/√hidden) as habitat's CategoricalNet.
    pub fn new(config: PolicyConfig, vb: VarBuilder) -> Result<Self> {
        let emb = vb.pp("prev_action_embedding").get_with_hints(
            (NUM_ACTIONS + 1, config.prev_action_size),
            "weight",
            Init::Randn {
                mean: 0.0,
                stdev: 1.0,
            },
        )?;
        let prev_action_embedding = Embedding::new(emb, config.prev_action_size);
        let gru = Gru::new(
            config.input_size(),
            config.hidden_size,
            config.num_layers,
            vb.pp("gru"),
        )?;
        let h = config.hidden_size as f64;
        let actor = linear_with_init(
            config.hidden_size,
            NUM_ACTIONS,
            Init::Randn {
                mean: 0.0,
                stdev: 0.01 / h.sqrt(),
            },
            Init::Const(0.0),
            vb.pp("actor"),
        )?;
        let critic = linear_with_init(
            config.hidden_size,
            1,
            Init::Randn {
                mean: 0.0,
                stdev: 1.0 / h.sqrt(),
            },
            Init::Const(0.0),
            vb.pp("critic"),
        )?;
        Ok(Policy {
            config,
            prev_action_embedding,
            gru,
            actor,
            critic,
        })
    }

    /// Its sizes.
    pub fn config(&self) -> &PolicyConfig {
        &self.config
    }

    /// A zero recurrent state for `n` environments [layers, n, hidden].
    pub fn zero_state(&self, n: usize, device: &Device) -> Result<Tensor> {
        self.gru.zero_state(n, device)
    }

    /// Runs a sequence. `obs` [T,N,E+X] (the embedding, then `extra_inputs` features); `goal` [T,N,E] or [N,E] (the same goal every step);
    /// `prev_actions` [T,N] action ids (u32, any value where the mask is 0); `masks` [T,N] (0 =
    /// first step of an episode: hidden state and previous action are reset); `hidden` [L,N,H].
    pub fn forward_sequence(
        &self,
        obs: &Tensor,
        goal: &Tensor,
        prev_actions: &Tensor,
        masks: &Tensor,
        hidden: &Tensor,
    ) -> Result<PolicyOutput> {
        let (t, n, width) = obs.dims3()?;
        if width != self.config.observation_size() {
            bail!(
                "policy: observations must have {} values ({} embedding + {} extra), got obs {:?}",
                self.config.observation_size(),
                self.config.embedding_size,
                self.config.extra_inputs,
                obs.dims()
            )
        }
        let e = self.config.embedding_size;
        let extra = match self.config.extra_inputs {
            0 => None,
            x => Some(obs.narrow(2, e, x)?),
        };
        let obs = &obs.narrow(2, 0, e)?;
        // A goal given once per episode is normalised once, then broadcast over the steps.
        let per_step = |g: &Tensor| -> Result<Tensor> {
            match g.dims() {
                [_, _] => g.unsqueeze(0)?.broadcast_as((t, n, e)),
                _ => Ok(g.clone()),
            }
        };
        match goal.dims() {
            [gn, ge] if *gn == n && *ge == e => {}
            [gt, gn, ge] if *gt == t && *gn == n && *ge == e => {}
            d => bail!("policy: goal must be [{n}, {e}] or [{t}, {n}, {e}], got {d:?}"),
        }
        let unit_goal = if self.config.goal_match {
            Some(per_step(&unit_rows(goal)?)?)
        } else {
            None
        };
        let goal = per_step(goal)?;
        if prev_actions.dims() != [t, n] || masks.dims() != [t, n] {
            bail!(
                "policy: prev_actions {:?} and masks {:?} must both be [T={t}, N={n}]",
                prev_actions.dims(),
                masks.dims()
            )
        }
        let masks = masks.to_dtype(DType::F32)?;
        let prev = prev_actions.to_dtype(DType::F32)?;
        let max_id = prev.flatten_all()?.max(0)?.to_scalar::<f32>()?;
        if max_id >= NUM_ACTIONS as f32 {
            bail!("policy: previous action id {max_id} out of range 0..{NUM_ACTIONS}")
        }
        // Embedding index: 0 at episode start, action id + 1 otherwise (as in the official code).
        let index = ((prev + 1.0)? * &masks)?.to_dtype(DType::U32)?;
        let prev_emb = self
            .prev_action_embedding
            .forward(&index.flatten_all()?)?
            .reshape((t, n, ()))?;
        let mut parts = vec![obs.clone(), goal];
        if let Some(unit_goal) = unit_goal {
            parts.push(((unit_rows(obs)? * unit_goal)? * e as f64)?);
        }
        parts.push(prev_emb);
        parts.extend(extra);
        let x = Tensor::cat(&parts, 2)?;
        let (features, hidden) = self.gru.forward_sequence(&x, hidden, &masks)?;
        let logits = self.actor.forward(&features)?;
        let values = self.critic.forward(&features)?.squeeze(2)?;
        Ok(PolicyOutput {
            logits,
            values,
            hidden,
        })
    }

    /// One step for N environments: `obs`, `goal` [N,E], `prev_actions` [N] u32, `masks` [N],
    /// `hidden` [L,N,H] → logits [N,4], values [N], the next hidden state.
    pub fn forward_step(
        &self,
        obs: &Tensor,
        goal: &Tensor,
        prev_actions: &Tensor,
        masks: &Tensor,
        hidden: &Tensor,
    ) -> Result<PolicyOutput> {
        let out = self.forward_sequence(
            &obs.unsqueeze(0)?,
            goal,
            &prev_actions.unsqueeze(0)?,
            &masks.unsqueeze(0)?,
            hidden,
        )?;
        Ok(PolicyOutput {
            logits: out.logits.squeeze(0)?,
            values: out.values.squeeze(0)?,
            hidden: out.hidden,
        })
    }
}

/// Rows scaled to unit L2 norm along the last axis (all-zero rows stay zero).
fn unit_rows(x: &Tensor) -> Result<Tensor> {
    let norm = (x.sqr()?.sum_keepdim(D::Minus1)?.sqrt()? + 1e-6)?;
    x.broadcast_div(&norm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded_var_builder;
    use candle_nn::VarMap;

    fn policy() -> (Policy, VarMap) {
        let vm = VarMap::new();
        (
            Policy::new(
                PolicyConfig::reference(),
                seeded_var_builder(&vm, 5, &Device::Cpu),
            )
            .unwrap(),
            vm,
        )
    }

    #[test]
    fn shapes_and_names() -> Result<()> {
        let dev = Device::Cpu;
        let (p, vm) = policy();
        {
            let data = vm.data().lock().unwrap();
            assert_eq!(
                data["prev_action_embedding.weight"].shape().dims(),
                &[5, 32]
            );
            assert_eq!(data["gru.weight_ih_l0"].shape().dims(), &[384, 288]);
            assert_eq!(data["gru.weight_hh_l1"].shape().dims(), &[384, 128]);
            assert_eq!(data["actor.weight"].shape().dims(), &[4, 128]);
            assert_eq!(data["critic.weight"].shape().dims(), &[1, 128]);
        }
        let obs = Tensor::rand(0f32, 1., (3, 128), &dev)?;
        let goal = Tensor::rand(0f32, 1., (3, 128), &dev)?;
        let out = p.forward_step(
            &obs,
            &goal,
            &Tensor::new(&[0u32, 1, 3], &dev)?,
            &Tensor::new(&[0f32, 1., 1.], &dev)?,
            &p.zero_state(3, &dev)?,
        )?;
        assert_eq!(out.logits.dims(), &[3, 4]);
        assert_eq!(out.values.dims(), &[3]);
        assert_eq!(out.hidden.dims(), &[2, 3, 128]);
        let seq = p.forward_sequence(
            &Tensor::rand(0f32, 1., (5, 3, 128), &dev)?,
            &goal,
            &Tensor::zeros((5, 3), DType::U32, &dev)?,
            &Tensor::ones((5, 3), DType::F32, &dev)?,
            &p.zero_state(3, &dev)?,
        )?;
        assert_eq!(seq.logits.dims(), &[5, 3, 4]);
        assert_eq!(seq.values.dims(), &[5, 3]);
        Ok(())
    }

    #[test]
    fn goal_match_widens_the_gru_input_and_runs() -> Result<()> {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let cfg = PolicyConfig {
            goal_match: true,
            ..PolicyConfig::reference()
        };
        assert_eq!(cfg.input_size(), 3 * 128 + 32);
        let p = Policy::new(cfg, seeded_var_builder(&vm, 5, &dev))?;
        assert_eq!(
            vm.data().lock().unwrap()["gru.weight_ih_l0"].shape().dims(),
            &[384, 416]
        );
        let obs = Tensor::rand(0f32, 1., (2, 128), &dev)?;
        let out = p.forward_step(
            &obs,
            &Tensor::rand(0f32, 1., (2, 128), &dev)?,
            &Tensor::new(&[0u32, 2], &dev)?,
            &Tensor::new(&[0f32, 1.], &dev)?,
            &p.zero_state(2, &dev)?,
        )?;
        assert_eq!(out.logits.dims(), &[2, 4]);
        Ok(())
    }

    #[test]
    fn extra_inputs_end_the_gru_input_and_zero_weights_ignore_them() -> Result<()> {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let cfg = PolicyConfig {
            goal_match: true,
            extra_inputs: 3,
            ..PolicyConfig::reference()
        };
        assert_eq!((cfg.input_size(), cfg.observation_size()), (419, 131));
        let p = Policy::new(cfg, seeded_var_builder(&vm, 5, &dev))?;
        // Zero the extra inputs' columns: the features then change nothing.
        {
            let data = vm.data().lock().unwrap();
            let w = &data["gru.weight_ih_l0"];
            let kept = w.as_tensor().narrow(1, 0, 416)?;
            w.set(&Tensor::cat(
                &[&kept, &Tensor::zeros((384, 3), DType::F32, &dev)?],
                1,
            )?)?;
        }
        let emb = Tensor::rand(0f32, 1., (2, 128), &dev)?;
        let goal = Tensor::rand(0f32, 1., (2, 128), &dev)?;
        let run = |extra: f32| -> Result<Vec<Vec<f32>>> {
            let obs = Tensor::cat(&[&emb, &Tensor::full(extra, (2, 3), &dev)?], 1)?;
            let out = p.forward_step(
                &obs,
                &goal,
                &Tensor::new(&[0u32, 2], &dev)?,
                &Tensor::new(&[0f32, 1.], &dev)?,
                &p.zero_state(2, &dev)?,
            )?;
            out.logits.to_vec2()
        };
        assert_eq!(run(0.0)?, run(5.0)?);
        // Without the features the observation is the wrong size.
        let err = p
            .forward_step(
                &emb,
                &goal,
                &Tensor::new(&[0u32, 2], &dev)?,
                &Tensor::new(&[0f32, 1.], &dev)?,
                &p.zero_state(2, &dev)?,
            )
            .unwrap_err()
            .to_string();
        assert!(err.contains("131 values"), "{err}");
        Ok(())
    }

    #[test]
    fn unit_rows_have_norm_one_and_zero_rows_stay_zero() -> Result<()> {
        let x = Tensor::new(&[[3f32, 4.0], [0.0, 0.0]], &Device::Cpu)?;
        let u: Vec<Vec<f32>> = unit_rows(&x)?.to_vec2()?;
        assert!((u[0][0] - 0.6).abs() < 1e-5 && (u[0][1] - 0.8).abs() < 1e-5);
        assert_eq!(u[1], vec![0.0, 0.0]);
        Ok(())
    }

    #[test]
    fn episode_start_ignores_previous_action_and_state() -> Result<()> {
        let dev = Device::Cpu;
        let (p, _) = policy();
        let obs = Tensor::rand(0f32, 1., (1, 128), &dev)?;
        let goal = Tensor::rand(0f32, 1., (1, 128), &dev)?;
        let warm = Tensor::rand(-1f32, 1., (2, 1, 128), &dev)?;
        let start = Tensor::new(&[0f32], &dev)?;
        let a = p.forward_step(&obs, &goal, &Tensor::new(&[3u32], &dev)?, &start, &warm)?;
        let b = p.forward_step(
            &obs,
            &goal,
            &Tensor::new(&[1u32], &dev)?,
            &start,
            &p.zero_state(1, &dev)?,
        )?;
        assert_eq!(a.logits.to_vec2::<f32>()?, b.logits.to_vec2::<f32>()?);
        let c = p.forward_step(
            &obs,
            &goal,
            &Tensor::new(&[1u32], &dev)?,
            &Tensor::new(&[1f32], &dev)?,
            &warm,
        )?;
        assert_ne!(a.values.to_vec1::<f32>()?, c.values.to_vec1::<f32>()?);
        Ok(())
    }

    #[test]
    fn bad_inputs_are_errors() -> Result<()> {
        let dev = Device::Cpu;
        let (p, _) = policy();
        let obs = Tensor::zeros((1, 128), DType::F32, &dev)?;
        let bad_goal = Tensor::zeros((1, 64), DType::F32, &dev)?;
        let prev = Tensor::new(&[0u32], &dev)?;
        let m = Tensor::new(&[1f32], &dev)?;
        let h = p.zero_state(1, &dev)?;
        assert!(p
            .forward_step(&obs, &bad_goal, &prev, &m, &h)
            .unwrap_err()
            .to_string()
            .contains("[1, 64]"));
        let goal = Tensor::zeros((1, 128), DType::F32, &dev)?;
        let err = p
            .forward_step(&obs, &goal, &Tensor::new(&[7u32], &dev)?, &m, &h)
            .unwrap_err()
            .to_string();
        assert!(err.contains('7'), "{err}");
        Ok(())
    }

    #[test]
    fn gradients_reach_every_parameter() -> Result<()> {
        let dev = Device::Cpu;
        let (p, vm) = policy();
        let out = p.forward_sequence(
            &Tensor::rand(0f32, 1., (4, 2, 128), &dev)?,
            &Tensor::rand(0f32, 1., (2, 128), &dev)?,
            &Tensor::new(&[[0u32, 0], [1, 2], [3, 0], [2, 1]], &dev)?,
            &Tensor::new(&[[0f32, 0.], [1., 1.], [1., 0.], [1., 1.]], &dev)?,
            &p.zero_state(2, &dev)?,
        )?;
        let loss = (out.logits.sqr()?.sum_all()? + out.values.sum_all()?)?;
        let grads = loss.backward()?;
        for var in vm.all_vars() {
            assert!(
                grads.get(var.as_tensor()).is_some(),
                "no gradient for a {:?} variable",
                var.shape()
            );
        }
        Ok(())
    }
}
