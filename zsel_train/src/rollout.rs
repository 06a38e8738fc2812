//! Rollout storage for recurrent PPO over frozen embeddings: `num_steps` steps of `num_envs`
//! environments, time-major, plus the recurrent minibatch split by environment that
//! habitat-baselines' `recurrent_generator` does (whole sequences per env, hidden state at start).

use anyhow::{bail, Result};
use rand::seq::SliceRandom;
use rand::Rng;

use crate::ppo::gae::gae;

/// The policy inputs of one step, as slices: (obs, goal, prev_actions, masks, hidden).
pub type StepInputs<'a> = (&'a [f32], &'a [f32], &'a [u32], &'a [f32], &'a [f32]);

/// Sizes of a rollout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RolloutShape {
    /// Steps per environment per rollout (128 in the official config).
    pub num_steps: usize,
    /// Parallel environments.
    pub num_envs: usize,
    /// Observation-embedding width (f_O output, 128).
    pub obs_dim: usize,
    /// Goal-embedding width (f_G output, 128).
    pub goal_dim: usize,
    /// GRU layers (2).
    pub hidden_layers: usize,
    /// GRU hidden size (128).
    pub hidden_size: usize,
}

impl RolloutShape {
    fn hidden_len(&self) -> usize {
        self.hidden_layers * self.num_envs * self.hidden_size
    }
}

/// What the policy saw and did at one step, for every environment (rows of `num_envs`).
#[derive(Clone, Debug)]
pub struct StepRecord<'a> {
    /// Action taken per env.
    pub actions: &'a [u32],
    /// Log-probability of that action under the acting policy.
    pub log_probs: &'a [f32],
    /// Value estimate of the state the action was taken in.
    pub values: &'a [f32],
    /// Reward received after the action.
    pub rewards: &'a [f32],
    /// GRU state after the step, layer-major `[layer][env][h]`.
    pub hidden_after: &'a [f32],
    /// The next observation's embedding per env (a fresh episode's first one after a done).
    pub next_obs: &'a [f32],
    /// The next goal embedding per env.
    pub next_goal: &'a [f32],
    /// The action id each env just executed (the policy's next previous action; the policy
    /// ignores it where the next mask is 0).
    pub next_prev_actions: &'a [u32],
    /// 0.0 where the episode ended with this action, else 1.0.
    pub next_masks: &'a [f32],
    /// The next observations' pixels (HWC bytes per env) where the storage keeps pixels, else
    /// empty.
    pub next_obs_pixels: &'a [u8],
}

/// The storage; `insert` fills it step by step, `compute_returns` finishes it.
pub struct RolloutStorage {
    shape: RolloutShape,
    obs: Vec<f32>,
    goal: Vec<f32>,
    prev_actions: Vec<u32>,
    masks: Vec<f32>,
    hidden_first: Vec<f32>,
    hidden_last: Vec<f32>,
    actions: Vec<u32>,
    log_probs: Vec<f32>,
    values: Vec<f32>,
    rewards: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
    /// Observation pixels, `(T + 1) * n * pixel_len` bytes, when kept (see `keep_pixels`).
    obs_pixels: Vec<u8>,
    pixel_len: usize,
    step: usize,
}

/// One recurrent minibatch: complete `num_steps` sequences of a subset of environments,
/// time-major (`t * num_envs + j`), with the GRU state at the first step.
#[derive(Clone, Debug)]
pub struct RecurrentMinibatch {
    /// Which storage environments these sequences are, in batch order.
    pub env_indices: Vec<usize>,
    /// Sequence length.
    pub num_steps: usize,
    /// Environments in this batch.
    pub num_envs: usize,
    /// Observation embeddings, `T * n * obs_dim`.
    pub obs: Vec<f32>,
    /// Goal embeddings, `T * n * goal_dim`.
    pub goal: Vec<f32>,
    /// Previous-action indices, `T * n`.
    pub prev_actions: Vec<u32>,
    /// Episode-start masks, `T * n`.
    pub masks: Vec<f32>,
    /// GRU state before step 0, `layers * n * hidden`.
    pub hidden0: Vec<f32>,
    /// Actions taken, `T * n`.
    pub actions: Vec<u32>,
    /// Log-probabilities under the acting policy.
    pub old_log_probs: Vec<f32>,
    /// Value predictions of the acting policy.
    pub old_values: Vec<f32>,
    /// GAE returns.
    pub returns: Vec<f32>,
    /// GAE advantages.
    pub advantages: Vec<f32>,
    /// Observation pixels (HWC bytes), `T * n * pixel_len`, when the storage kept them (an
    /// encoder trained through the sequence re-encodes them), else empty.
    pub obs_pixels: Vec<u8>,
}

impl RecurrentMinibatch {
    /// An empty minibatch for `env_indices` sequences of `t_len` steps, with room for the
    /// `[obs_dim, goal_dim, layers × hidden]` sizes given.
    fn empty(env_indices: Vec<usize>, t_len: usize, [obs, goal, hidden]: [usize; 3]) -> Self {
        let n = env_indices.len();
        let steps = t_len * n;
        RecurrentMinibatch {
            env_indices,
            num_steps: t_len,
            num_envs: n,
            obs: Vec::with_capacity(steps * obs),
            goal: Vec::with_capacity(steps * goal),
            prev_actions: Vec::with_capacity(steps),
            masks: Vec::with_capacity(steps),
            hidden0: Vec::with_capacity(n * hidden),
            actions: Vec::with_capacity(steps),
            old_log_probs: Vec::with_capacity(steps),
            old_values: Vec::with_capacity(steps),
            returns: Vec::with_capacity(steps),
            advantages: Vec::with_capacity(steps),
            obs_pixels: Vec::new(),
        }
    }

    /// Joins minibatches of equal length side by side (environments concatenated), so small
    /// rollouts train as one wide batch: the GRU's per-step cost barely grows with width.
    /// `hidden_layers` is the GRU depth (`hidden0` is `[layers, n, hidden]`).
    pub fn concat_envs(
        parts: &[RecurrentMinibatch],
        hidden_layers: usize,
    ) -> Result<RecurrentMinibatch> {
        let Some(first) = parts.first() else {
            bail!("concat_envs needs at least one minibatch")
        };
        let t_len = first.num_steps;
        if let Some(p) = parts.iter().find(|p| p.num_steps != t_len) {
            bail!(
                "concat_envs: sequence lengths differ ({} vs {t_len})",
                p.num_steps
            )
        }
        let steps = t_len * first.num_envs;
        let obs_dim = first.obs.len() / steps;
        let goal_dim = first.goal.len() / steps;
        let hs = first.hidden0.len() / (hidden_layers.max(1) * first.num_envs);
        let pixel_len = first.obs_pixels.len() / steps;
        for p in parts {
            let k = t_len * p.num_envs;
            if p.obs.len() != k * obs_dim
                || p.goal.len() != k * goal_dim
                || p.hidden0.len() != hidden_layers * p.num_envs * hs
                || p.obs_pixels.len() != k * pixel_len
            {
                bail!("concat_envs: minibatches differ in embedding, pixel or hidden sizes")
            }
        }
        let envs = parts.iter().flat_map(|p| p.env_indices.iter().copied());
        let mut out = RecurrentMinibatch::empty(
            envs.collect(),
            t_len,
            [obs_dim, goal_dim, hidden_layers * hs],
        );
        for t in 0..t_len {
            for p in parts {
                let (a, b) = (t * p.num_envs, (t + 1) * p.num_envs);
                out.obs.extend_from_slice(&p.obs[a * obs_dim..b * obs_dim]);
                out.goal
                    .extend_from_slice(&p.goal[a * goal_dim..b * goal_dim]);
                out.prev_actions.extend_from_slice(&p.prev_actions[a..b]);
                out.masks.extend_from_slice(&p.masks[a..b]);
                out.actions.extend_from_slice(&p.actions[a..b]);
                out.old_log_probs.extend_from_slice(&p.old_log_probs[a..b]);
                out.old_values.extend_from_slice(&p.old_values[a..b]);
                out.returns.extend_from_slice(&p.returns[a..b]);
                out.advantages.extend_from_slice(&p.advantages[a..b]);
                out.obs_pixels
                    .extend_from_slice(&p.obs_pixels[a * pixel_len..b * pixel_len]);
            }
        }
        for l in 0..hidden_layers {
            for p in parts {
                let start = l * p.num_envs * hs;
                out.hidden0
                    .extend_from_slice(&p.hidden0[start..start + p.num_envs * hs]);
            }
        }
        Ok(out)
    }
}

impl RolloutStorage {
    /// Empty storage of this shape.
    pub fn new(shape: RolloutShape) -> Result<Self> {
        let RolloutShape {
            num_steps: t,
            num_envs: n,
            obs_dim,
            goal_dim,
            ..
        } = shape;
        if t == 0
            || n == 0
            || obs_dim == 0
            || goal_dim == 0
            || shape.hidden_layers == 0
            || shape.hidden_size == 0
        {
            bail!("rollout shape must have no zero size: {shape:?}");
        }
        Ok(RolloutStorage {
            shape,
            obs: vec![0.0; (t + 1) * n * obs_dim],
            goal: vec![0.0; (t + 1) * n * goal_dim],
            prev_actions: vec![0; (t + 1) * n],
            masks: vec![0.0; (t + 1) * n],
            hidden_first: vec![0.0; shape.hidden_len()],
            hidden_last: vec![0.0; shape.hidden_len()],
            actions: vec![0; t * n],
            log_probs: vec![0.0; t * n],
            values: vec![0.0; (t + 1) * n],
            rewards: vec![0.0; t * n],
            advantages: vec![0.0; t * n],
            returns: vec![0.0; t * n],
            obs_pixels: Vec::new(),
            pixel_len: 0,
            step: 0,
        })
    }

    /// Also keeps every observation's pixels (`pixel_len` bytes per env and step), for training
    /// the observation encoder through the policy's sequences.
    pub fn keep_pixels(mut self, pixel_len: usize) -> Self {
        let n = self.shape.num_envs;
        self.obs_pixels = vec![0; (self.shape.num_steps + 1) * n * pixel_len];
        self.pixel_len = pixel_len;
        self
    }

    /// Bytes kept per observation (0 = pixels not kept).
    pub fn pixel_len(&self) -> usize {
        self.pixel_len
    }

    /// Sets the first row's pixels (with `set_first`, where pixels are kept).
    pub fn set_first_pixels(&mut self, pixels: &[u8]) -> Result<()> {
        let len = self.shape.num_envs * self.pixel_len;
        check_len("obs_pixels", pixels.len(), len)?;
        self.obs_pixels[..len].copy_from_slice(pixels);
        Ok(())
    }

    /// The shape it was made with.
    pub fn shape(&self) -> RolloutShape {
        self.shape
    }

    /// Steps inserted since the last `after_update`.
    pub fn step(&self) -> usize {
        self.step
    }

    /// Sets the first row (observations, goals, previous actions, masks, GRU state) before the
    /// first rollout; later rollouts start from the previous rollout's last row.
    pub fn set_first(
        &mut self,
        obs: &[f32],
        goal: &[f32],
        prev_actions: &[u32],
        masks: &[f32],
        hidden: &[f32],
    ) -> Result<()> {
        let n = self.shape.num_envs;
        check_len("obs", obs.len(), n * self.shape.obs_dim)?;
        check_len("goal", goal.len(), n * self.shape.goal_dim)?;
        check_len("prev_actions", prev_actions.len(), n)?;
        check_len("masks", masks.len(), n)?;
        check_len("hidden", hidden.len(), self.shape.hidden_len())?;
        self.obs[..obs.len()].copy_from_slice(obs);
        self.goal[..goal.len()].copy_from_slice(goal);
        self.prev_actions[..n].copy_from_slice(prev_actions);
        self.masks[..n].copy_from_slice(masks);
        self.hidden_first.copy_from_slice(hidden);
        self.hidden_last.copy_from_slice(hidden);
        self.step = 0;
        Ok(())
    }

    /// The policy inputs at the current step: (obs, goal, prev_actions, masks, hidden).
    pub fn current_inputs(&self) -> StepInputs<'_> {
        let (n, t) = (self.shape.num_envs, self.step);
        let (od, gd) = (self.shape.obs_dim, self.shape.goal_dim);
        (
            &self.obs[t * n * od..(t + 1) * n * od],
            &self.goal[t * n * gd..(t + 1) * n * gd],
            &self.prev_actions[t * n..(t + 1) * n],
            &self.masks[t * n..(t + 1) * n],
            &self.hidden_last,
        )
    }

    /// Appends one step for every environment.
    pub fn insert(&mut self, rec: &StepRecord<'_>) -> Result<()> {
        let RolloutShape {
            num_steps,
            num_envs: n,
            obs_dim,
            goal_dim,
            ..
        } = self.shape;
        if self.step >= num_steps {
            bail!("rollout storage is full ({num_steps} steps); call after_update first");
        }
        check_len("actions", rec.actions.len(), n)?;
        check_len("log_probs", rec.log_probs.len(), n)?;
        check_len("values", rec.values.len(), n)?;
        check_len("rewards", rec.rewards.len(), n)?;
        check_len(
            "hidden_after",
            rec.hidden_after.len(),
            self.shape.hidden_len(),
        )?;
        check_len("next_obs", rec.next_obs.len(), n * obs_dim)?;
        check_len("next_goal", rec.next_goal.len(), n * goal_dim)?;
        check_len("next_prev_actions", rec.next_prev_actions.len(), n)?;
        check_len("next_masks", rec.next_masks.len(), n)?;
        check_len(
            "next_obs_pixels",
            rec.next_obs_pixels.len(),
            n * self.pixel_len,
        )?;
        let t = self.step;
        self.actions[t * n..(t + 1) * n].copy_from_slice(rec.actions);
        self.log_probs[t * n..(t + 1) * n].copy_from_slice(rec.log_probs);
        self.values[t * n..(t + 1) * n].copy_from_slice(rec.values);
        self.rewards[t * n..(t + 1) * n].copy_from_slice(rec.rewards);
        let t1 = t + 1;
        self.obs[t1 * n * obs_dim..(t1 + 1) * n * obs_dim].copy_from_slice(rec.next_obs);
        self.goal[t1 * n * goal_dim..(t1 + 1) * n * goal_dim].copy_from_slice(rec.next_goal);
        self.prev_actions[t1 * n..(t1 + 1) * n].copy_from_slice(rec.next_prev_actions);
        self.masks[t1 * n..(t1 + 1) * n].copy_from_slice(rec.next_masks);
        let pl = self.pixel_len;
        self.obs_pixels[t1 * n * pl..(t1 + 1) * n * pl].copy_from_slice(rec.next_obs_pixels);
        self.hidden_last.copy_from_slice(rec.hidden_after);
        self.step += 1;
        Ok(())
    }

    /// GAE over the full rollout, given the bootstrap values of the last observations.
    pub fn compute_returns(&mut self, next_values: &[f32], gamma: f32, lambda: f32) -> Result<()> {
        let RolloutShape {
            num_steps,
            num_envs: n,
            ..
        } = self.shape;
        if self.step != num_steps {
            bail!(
                "compute_returns needs a full rollout: {} of {num_steps} steps inserted",
                self.step
            );
        }
        check_len("next_values", next_values.len(), n)?;
        self.values[num_steps * n..].copy_from_slice(next_values);
        let (adv, ret) = gae(
            &self.rewards,
            &self.values,
            &self.masks[n..],
            n,
            gamma,
            lambda,
        )?;
        self.advantages = adv;
        self.returns = ret;
        Ok(())
    }

    /// Advantages of the last `compute_returns`, time-major.
    pub fn advantages(&self) -> &[f32] {
        &self.advantages
    }

    /// Returns of the last `compute_returns`, time-major.
    pub fn returns(&self) -> &[f32] {
        &self.returns
    }

    /// Rewards of the current rollout, time-major.
    pub fn rewards(&self) -> &[f32] {
        &self.rewards
    }

    /// Splits the environments into `num_mini_batch` random groups and returns each group's
    /// full sequences (habitat-baselines' recurrent generator). `num_envs` must divide evenly.
    pub fn recurrent_minibatches(
        &self,
        num_mini_batch: usize,
        rng: &mut impl Rng,
    ) -> Result<Vec<RecurrentMinibatch>> {
        let RolloutShape {
            num_steps: t_len,
            num_envs: n,
            obs_dim,
            goal_dim,
            hidden_layers,
            hidden_size,
        } = self.shape;
        if num_mini_batch == 0 || n % num_mini_batch != 0 {
            bail!(
                "num_envs ({n}) must be a positive multiple of num_mini_batch ({num_mini_batch})"
            );
        }
        if self.step != t_len {
            bail!(
                "minibatches need a full rollout: {} of {t_len} steps inserted",
                self.step
            );
        }
        let per_batch = n / num_mini_batch;
        let mut perm: Vec<usize> = (0..n).collect();
        perm.shuffle(rng);
        let mut out = Vec::with_capacity(num_mini_batch);
        for chunk in perm.chunks(per_batch) {
            let mut mb = RecurrentMinibatch::empty(
                chunk.to_vec(),
                t_len,
                [obs_dim, goal_dim, hidden_layers * hidden_size],
            );
            for t in 0..t_len {
                for &e in chunk {
                    let i = t * n + e;
                    mb.obs
                        .extend_from_slice(&self.obs[i * obs_dim..(i + 1) * obs_dim]);
                    mb.goal
                        .extend_from_slice(&self.goal[i * goal_dim..(i + 1) * goal_dim]);
                    mb.prev_actions.push(self.prev_actions[i]);
                    mb.masks.push(self.masks[i]);
                    mb.actions.push(self.actions[i]);
                    mb.old_log_probs.push(self.log_probs[i]);
                    mb.old_values.push(self.values[i]);
                    mb.returns.push(self.returns[i]);
                    mb.advantages.push(self.advantages[i]);
                    let pl = self.pixel_len;
                    mb.obs_pixels
                        .extend_from_slice(&self.obs_pixels[i * pl..(i + 1) * pl]);
                }
            }
            for l in 0..hidden_layers {
                for &e in chunk {
                    let start = (l * n + e) * hidden_size;
                    mb.hidden0
                        .extend_from_slice(&self.hidden_first[start..start + hidden_size]);
                }
            }
            out.push(mb);
        }
        Ok(out)
    }

    /// Starts the next rollout from the last row of this one.
    pub fn after_update(&mut self) {
        let RolloutShape {
            num_steps: t,
            num_envs: n,
            obs_dim,
            goal_dim,
            ..
        } = self.shape;
        let last = self.step.min(t);
        self.obs
            .copy_within(last * n * obs_dim..(last + 1) * n * obs_dim, 0);
        self.goal
            .copy_within(last * n * goal_dim..(last + 1) * n * goal_dim, 0);
        self.prev_actions.copy_within(last * n..(last + 1) * n, 0);
        self.masks.copy_within(last * n..(last + 1) * n, 0);
        let pl = self.pixel_len;
        self.obs_pixels
            .copy_within(last * n * pl..(last + 1) * n * pl, 0);
        self.hidden_first.copy_from_slice(&self.hidden_last);
        self.step = 0;
    }
}

fn check_len(what: &str, got: usize, want: usize) -> Result<()> {
    if got != want {
        bail!("rollout {what}: length {got}, expected {want}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn shape() -> RolloutShape {
        RolloutShape {
            num_steps: 3,
            num_envs: 4,
            obs_dim: 2,
            goal_dim: 1,
            hidden_layers: 2,
            hidden_size: 2,
        }
    }

    /// Fills a storage where every value encodes (t, e) so that slices can be checked.
    fn filled() -> RolloutStorage {
        let s = shape();
        let mut st = RolloutStorage::new(s).unwrap();
        let n = s.num_envs;
        let hidden: Vec<f32> = (0..s.hidden_len()).map(|i| i as f32).collect();
        let obs0: Vec<f32> = (0..n * 2).map(|i| (i / 2) as f32).collect();
        st.set_first(&obs0, &vec![0.0; n], &vec![0; n], &vec![0.0; n], &hidden)
            .unwrap();
        for t in 0..s.num_steps {
            let code = |e: usize| (100 * (t + 1) + e) as f32;
            let actions: Vec<u32> = (0..n).map(|e| ((t + e) % 4) as u32).collect();
            let log_probs: Vec<f32> = (0..n).map(|e| -code(e)).collect();
            let values: Vec<f32> = (0..n).map(|e| code(e) + 0.5).collect();
            let rewards: Vec<f32> = (0..n).map(|e| code(e) * 0.01).collect();
            let next_obs: Vec<f32> = (0..n * 2).map(|i| code(i / 2)).collect();
            let next_goal: Vec<f32> = (0..n).map(code).collect();
            let prev: Vec<u32> = actions.iter().map(|a| a + 1).collect();
            let masks: Vec<f32> = (0..n)
                .map(|e| if (t + e) % 3 == 0 { 0.0 } else { 1.0 })
                .collect();
            let hidden_after: Vec<f32> = (0..s.hidden_len()).map(|i| code(i) * 10.0).collect();
            st.insert(&StepRecord {
                actions: &actions,
                log_probs: &log_probs,
                values: &values,
                rewards: &rewards,
                hidden_after: &hidden_after,
                next_obs: &next_obs,
                next_goal: &next_goal,
                next_prev_actions: &prev,
                next_masks: &masks,
                next_obs_pixels: &[],
            })
            .unwrap();
        }
        st.compute_returns(&vec![1.0; n], 0.99, 0.95).unwrap();
        st
    }

    #[test]
    fn minibatches_cover_every_env_once_with_its_own_sequence() {
        let st = filled();
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mbs = st.recurrent_minibatches(2, &mut rng).unwrap();
        assert_eq!(mbs.len(), 2);
        let mut seen: Vec<usize> = mbs.iter().flat_map(|m| m.env_indices.clone()).collect();
        seen.sort();
        assert_eq!(seen, vec![0, 1, 2, 3]);
        for mb in &mbs {
            assert_eq!(mb.num_envs, 2);
            assert_matches_storage(mb, &st);
        }
    }

    /// Every sequence of `mb` is its storage env's own, step by step and per GRU layer.
    fn assert_matches_storage(mb: &RecurrentMinibatch, st: &RolloutStorage) {
        let n = st.shape.num_envs;
        for t in 0..mb.num_steps {
            for (j, &e) in mb.env_indices.iter().enumerate() {
                let k = t * mb.num_envs + j;
                let i = t * n + e;
                assert_eq!(mb.actions[k], st.actions[i]);
                assert_eq!(mb.old_log_probs[k], st.log_probs[i]);
                assert_eq!(mb.advantages[k], st.advantages[i]);
                assert_eq!(mb.returns[k], st.returns[i]);
                assert_eq!(mb.masks[k], st.masks[i]);
                assert_eq!(mb.goal[k], st.goal[i]);
                assert_eq!(&mb.obs[k * 2..k * 2 + 2], &st.obs[i * 2..i * 2 + 2]);
            }
        }
        let m = mb.num_envs;
        for l in 0..2 {
            for (j, &e) in mb.env_indices.iter().enumerate() {
                let got = &mb.hidden0[(l * m + j) * 2..(l * m + j) * 2 + 2];
                let want = &st.hidden_first[(l * n + e) * 2..(l * n + e) * 2 + 2];
                assert_eq!(got, want);
            }
        }
    }

    #[test]
    fn joined_minibatches_keep_each_sequence_and_hidden_state() {
        let st = filled();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let mbs = st.recurrent_minibatches(4, &mut rng).unwrap();
        let joined = RecurrentMinibatch::concat_envs(&mbs[1..], 2).unwrap();
        assert_eq!(joined.num_envs, 3);
        assert_matches_storage(&joined, &st);
        assert!(RecurrentMinibatch::concat_envs(&[], 2).is_err());
        let mut short = mbs[0].clone();
        short.num_steps = 2;
        assert!(RecurrentMinibatch::concat_envs(&[mbs[0].clone(), short], 2).is_err());
    }

    #[test]
    fn uneven_split_and_partial_rollout_are_errors() {
        let st = filled();
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        assert!(st.recurrent_minibatches(3, &mut rng).is_err());
        let fresh = RolloutStorage::new(shape()).unwrap();
        assert!(fresh.recurrent_minibatches(2, &mut rng).is_err());
    }

    #[test]
    fn after_update_carries_last_row_and_hidden() {
        let mut st = filled();
        let n = st.shape.num_envs;
        let last_obs = st.obs[3 * n * 2..4 * n * 2].to_vec();
        let last_masks = st.masks[3 * n..4 * n].to_vec();
        let last_hidden = st.hidden_last.clone();
        st.after_update();
        let (obs, _, _, masks, hidden) = st.current_inputs();
        assert_eq!(obs, &last_obs[..]);
        assert_eq!(masks, &last_masks[..]);
        assert_eq!(hidden, &last_hidden[..]);
        assert_eq!(st.hidden_first, last_hidden);
        assert_eq!(st.step(), 0);
    }

    #[test]
    fn insert_past_capacity_and_bad_lengths_are_errors() {
        let mut st = filled();
        let n = 4;
        let z = vec![0.0f32; 64];
        let a = vec![0u32; n];
        let rec = StepRecord {
            actions: &a,
            log_probs: &z[..n],
            values: &z[..n],
            rewards: &z[..n],
            hidden_after: &z[..16],
            next_obs: &z[..8],
            next_goal: &z[..4],
            next_prev_actions: &a,
            next_masks: &z[..n],
            next_obs_pixels: &[],
        };
        assert!(st.insert(&rec).unwrap_err().to_string().contains("full"));
        st.after_update();
        let bad = StepRecord {
            next_obs: &z[..7],
            ..rec.clone()
        };
        assert!(st
            .insert(&bad)
            .unwrap_err()
            .to_string()
            .contains("next_obs"));
        assert!(st.insert(&rec).is_ok());
    }

    #[test]
    fn kept_pixels_follow_their_steps_through_minibatches_and_joins() {
        let s = shape();
        let n = s.num_envs;
        let code = |t: usize, e: usize| [(10 * t + e) as u8, 200 - (10 * t + e) as u8];
        let mut st = RolloutStorage::new(s).unwrap().keep_pixels(2);
        assert_eq!(st.pixel_len(), 2);
        let zeros = vec![0.0f32; 64];
        st.set_first(
            &zeros[..n * 2],
            &zeros[..n],
            &[0; 4],
            &zeros[..n],
            &zeros[..16],
        )
        .unwrap();
        let first: Vec<u8> = (0..n).flat_map(|e| code(0, e)).collect();
        st.set_first_pixels(&first).unwrap();
        assert!(st.set_first_pixels(&first[..3]).is_err());
        for t in 1..=s.num_steps {
            let px: Vec<u8> = (0..n).flat_map(|e| code(t, e)).collect();
            let rec = StepRecord {
                actions: &[0; 4],
                log_probs: &zeros[..n],
                values: &zeros[..n],
                rewards: &zeros[..n],
                hidden_after: &zeros[..16],
                next_obs: &zeros[..n * 2],
                next_goal: &zeros[..n],
                next_prev_actions: &[0; 4],
                next_masks: &zeros[..n],
                next_obs_pixels: &px,
            };
            assert!(st
                .insert(&StepRecord {
                    next_obs_pixels: &px[..2],
                    ..rec.clone()
                })
                .is_err());
            st.insert(&rec).unwrap();
        }
        st.compute_returns(&zeros[..n], 0.99, 0.95).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let mbs = st.recurrent_minibatches(2, &mut rng).unwrap();
        let joined = RecurrentMinibatch::concat_envs(&mbs, 2).unwrap();
        for mb in mbs.iter().chain([&joined]) {
            for t in 0..mb.num_steps {
                for (j, &e) in mb.env_indices.iter().enumerate() {
                    let k = t * mb.num_envs + j;
                    assert_eq!(&mb.obs_pixels[2 * k..2 * k + 2], &code(t, e));
                }
            }
        }
        st.after_update();
        assert_eq!(
            &st.obs_pixels[..2 * n],
            &(0..n).flat_map(|e| code(3, e)).collect::<Vec<_>>()[..]
        );
    }
}
