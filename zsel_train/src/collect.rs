//! Experience collection over frozen encoders: steps the environments with the policy (sampled,
//! greedy, or mixed with the oracle for DAgger), embeds each new observation once with f_O and
//! each new goal once with f_G, and fills a rollout storage with the embeddings.

use std::collections::VecDeque;
use std::time::Instant;

use anyhow::{bail, Result};
use candle_core::{DType, Device, Tensor};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use zsel_msgs::Action;
use zsel_node::agent::{step_and_append, VisitFeatures, VISIT_FEATURES};
use zsel_node::nn::Policy;

use crate::embed::encode_images;
use crate::envs::{EpisodeEnd, TrainEnvs};
use crate::rollout::{RolloutStorage, StepRecord};

/// What one policy step gives the collector: each env's logits, the values and the new
/// hidden state (flat).
type PolicyStepOut = (Vec<Vec<f32>>, Vec<f32>, Vec<f32>);

/// A frozen network as a batch function (NCHW pixels → embeddings).
pub type EncodeFn<'a> = &'a dyn Fn(&Tensor) -> candle_core::Result<Tensor>;

/// The frozen encoders used while collecting.
pub struct FrozenEncoders<'a> {
    /// f_O.
    pub observation: EncodeFn<'a>,
    /// f_G^I.
    pub goal: EncodeFn<'a>,
}

/// Index of STOP in `Action::ALL`.
const STOP: usize = Action::Stop as usize;

/// The action DAgger executes: the oracle's `label` on an oracle draw, else the learner's
/// `sampled` action — except a learner STOP where the oracle would go on, which would end the
/// episode before the states after it are ever labelled: the oracle's move is executed instead.
pub fn dagger_action(label: usize, sampled: usize, oracle_draw: bool) -> usize {
    if oracle_draw || (sampled == STOP && label != STOP) {
        label
    } else {
        sampled
    }
}

/// How actions are chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Acting {
    /// Sample from the policy (PPO); stored actions are the executed ones.
    Sample,
    /// DAgger: execute the oracle's action with probability `beta`, else a policy sample (a
    /// sampled STOP where the oracle would go on is replaced by the oracle's action); stored
    /// actions are the oracle's labels.
    OracleMix {
        /// Probability of executing the oracle's action.
        beta: f32,
    },
}

/// Moving window of finished episodes.
#[derive(Clone, Debug, Default)]
pub struct EpisodeWindow {
    capacity: usize,
    episodes: VecDeque<(EpisodeEnd, f32)>,
    /// Episodes finished since the window was made.
    pub total: u64,
}

impl EpisodeWindow {
    /// A window over the last `capacity` episodes.
    pub fn new(capacity: usize) -> Self {
        EpisodeWindow {
            capacity: capacity.max(1),
            episodes: VecDeque::new(),
            total: 0,
        }
    }

    /// Records an episode with its return.
    pub fn push(&mut self, end: EpisodeEnd, ret: f32) {
        if self.episodes.len() == self.capacity {
            self.episodes.pop_front();
        }
        self.episodes.push_back((end, ret));
        self.total += 1;
    }

    /// Episodes in the window.
    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    /// Whether no episode has finished yet.
    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// (mean return, success rate, mean SPL, mean episode length); NaN when empty.
    pub fn means(&self) -> (f64, f64, f64, f64) {
        let n = self.episodes.len() as f64;
        if n == 0.0 {
            return (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
        }
        let sum =
            |f: &dyn Fn(&(EpisodeEnd, f32)) -> f64| self.episodes.iter().map(f).sum::<f64>() / n;
        (
            sum(&|e| e.1 as f64),
            sum(&|e| e.0.success as u32 as f64),
            sum(&|e| e.0.spl as f64),
            sum(&|e| e.0.steps as f64),
        )
    }
}

/// Where the time of a collection went.
#[derive(Clone, Copy, Debug, Default)]
pub struct CollectTiming {
    /// Env steps taken (steps × envs).
    pub env_steps: u64,
    /// Seconds in the simulator (step + oracle).
    pub env_s: f64,
    /// Seconds encoding observations and goals.
    pub encode_s: f64,
    /// Seconds in the policy.
    pub policy_s: f64,
}

/// The per-environment state carried between rollouts.
pub struct Collector<E: TrainEnvs> {
    /// The environments.
    pub envs: E,
    obs: Vec<f32>,
    goal: Vec<f32>,
    prev: Vec<u32>,
    masks: Vec<f32>,
    hidden: Vec<f32>,
    returns: Vec<f32>,
    rng: StdRng,
    dims: (usize, usize, usize, usize),
    /// Finished episodes.
    pub window: EpisodeWindow,
    /// Env steps taken by this collector.
    pub env_steps: u64,
    /// Sampling never picks STOP (`mask_stop`).
    stop_masked: bool,
    /// Each env's visit features, where the policy takes them (`with_visit_features`); `obs`
    /// then holds [embedding ‖ features] rows.
    visits: Option<Vec<VisitFeatures>>,
}

/// The logit STOP gets where it is masked: no sample picks it, and log-softmax and entropy stay
/// finite (−∞ would give NaN in p·log p).
pub const MASKED_LOGIT: f32 = -1.0e4;

/// Index of the largest value.
pub fn argmax(v: &[f32]) -> usize {
    v.iter()
        .enumerate()
        .fold(
            (0, f32::MIN),
            |b, (i, x)| if *x > b.1 { (i, *x) } else { b },
        )
        .0
}

/// Samples an index from logits; returns (index, its log-probability).
pub fn sample_logits(logits: &[f32], rng: &mut impl Rng) -> (usize, f32) {
    let m = logits.iter().cloned().fold(f32::MIN, f32::max);
    let exps: Vec<f32> = logits.iter().map(|l| (l - m).exp()).collect();
    let z: f32 = exps.iter().sum();
    let u: f32 = rng.random::<f32>() * z;
    let mut acc = 0.0;
    let mut pick = exps.len() - 1;
    for (i, e) in exps.iter().enumerate() {
        acc += e;
        if u < acc {
            pick = i;
            break;
        }
    }
    (pick, logits[pick] - m - z.ln())
}

impl<E: TrainEnvs> Collector<E> {
    /// Wraps `envs`, embedding their first observations and goals. `dims` = (embedding size,
    /// GRU layers, hidden size) of the policy.
    pub fn new(
        envs: E,
        enc: &FrozenEncoders<'_>,
        embedding: usize,
        layers: usize,
        hidden: usize,
        seed: u64,
        window: usize,
    ) -> Result<Self> {
        let n = envs.num_envs();
        let res = envs.resolution();
        let dev = Device::Cpu;
        let obs = encode_images(enc.observation, envs.observations(), n, res, 32, &dev)?;
        let goal = encode_images(enc.goal, envs.goal_images(), n, res, 32, &dev)?;
        if obs.len() != n * embedding || goal.len() != n * embedding {
            bail!(
                "encoders give {} / {} values for {n} envs, expected {embedding} each",
                obs.len() / n.max(1),
                goal.len() / n.max(1)
            );
        }
        Ok(Collector {
            envs,
            obs,
            goal,
            prev: vec![0; n],
            masks: vec![0.0; n],
            hidden: vec![0.0; layers * n * hidden],
            returns: vec![0.0; n],
            rng: StdRng::seed_from_u64(seed),
            dims: (n, embedding, layers, hidden),
            window: EpisodeWindow::new(window),
            env_steps: 0,
            stop_masked: false,
            visits: None,
        })
    }

    /// Appends the visit features to every observation (for a policy whose
    /// `extra_inputs` are `VISIT_FEATURES`); call before `start`.
    pub fn with_visit_features(mut self, on: bool) -> Self {
        if on && self.visits.is_none() {
            let (n, e, _, _) = self.dims;
            let mut visits = vec![VisitFeatures::default(); n];
            self.obs = step_and_append(&mut visits, &self.obs, e, &vec![None; n]);
            self.visits = Some(visits);
        }
        self
    }

    /// Values per observation row the policy takes.
    pub fn observation_size(&self) -> usize {
        self.dims.1 + self.visits.as_ref().map_or(0, |_| VISIT_FEATURES)
    }

    /// Never samples STOP (its logit is set to [`MASKED_LOGIT`] before sampling, so the stored
    /// log-probabilities are those of the masked distribution the update must use too).
    pub fn mask_stop(mut self, on: bool) -> Self {
        self.stop_masked = on;
        self
    }

    /// Puts the current per-env state into `storage` as its first row.
    pub fn start(&self, storage: &mut RolloutStorage) -> Result<()> {
        storage.set_first(&self.obs, &self.goal, &self.prev, &self.masks, &self.hidden)?;
        if storage.pixel_len() > 0 {
            storage.set_first_pixels(self.envs.observations())?;
        }
        Ok(())
    }

    /// One GRU step for every env: (logits per env, values, the new hidden state).
    fn policy_step(&self, policy: &Policy) -> Result<PolicyStepOut> {
        let (n, e, l, h) = self.dims;
        let dev = Device::Cpu;
        let out = policy.forward_step(
            &Tensor::from_slice(&self.obs, (n, self.observation_size()), &dev)?,
            &Tensor::from_slice(&self.goal, (n, e), &dev)?,
            &Tensor::from_slice(&self.prev, n, &dev)?,
            &Tensor::from_slice(&self.masks, n, &dev)?,
            &Tensor::from_slice(&self.hidden, (l, n, h), &dev)?,
        )?;
        let logits: Vec<Vec<f32>> = out.logits.detach().to_dtype(DType::F32)?.to_vec2()?;
        let values: Vec<f32> = out.values.detach().to_vec1()?;
        let hidden: Vec<f32> = out.hidden.detach().flatten_all()?.to_vec1()?;
        Ok((logits, values, hidden))
    }

    /// Fills `storage` (which must hold this collector's current state as its first row, via
    /// `start` or a previous rollout + `after_update`) with `num_steps` steps.
    pub fn collect(
        &mut self,
        storage: &mut RolloutStorage,
        policy: &Policy,
        enc: &FrozenEncoders<'_>,
        acting: Acting,
    ) -> Result<CollectTiming> {
        let (n, e, _, _) = self.dims;
        let res = self.envs.resolution();
        let img_len = res * res * 3;
        let dev = Device::Cpu;
        let mut timing = CollectTiming::default();
        for _ in storage.step()..storage.shape().num_steps {
            let t0 = Instant::now();
            let (mut logits, values, hidden_after) = self.policy_step(policy)?;
            if self.stop_masked {
                for l in &mut logits {
                    l[STOP] = MASKED_LOGIT;
                }
            }
            timing.policy_s += t0.elapsed().as_secs_f64();

            let t1 = Instant::now();
            let oracle = match acting {
                Acting::OracleMix { .. } => Some(self.envs.oracle_actions()?),
                Acting::Sample => None,
            };
            let mut executed = Vec::with_capacity(n);
            let mut stored = Vec::with_capacity(n);
            let mut log_probs = Vec::with_capacity(n);
            for i in 0..n {
                let (a, lp) = sample_logits(&logits[i], &mut self.rng);
                match (acting, &oracle) {
                    (Acting::OracleMix { beta }, Some(o)) => {
                        let label = o[i].id() as usize;
                        let run = dagger_action(label, a, self.rng.random::<f32>() < beta);
                        executed.push(run as u32);
                        stored.push(label as u32);
                        log_probs.push(lp);
                    }
                    _ => {
                        executed.push(a as u32);
                        stored.push(a as u32);
                        log_probs.push(lp);
                    }
                }
            }
            let actions: Vec<Action> = executed.iter().map(|a| Action::ALL[*a as usize]).collect();
            let results = self.envs.step(&actions)?;
            timing.env_s += t1.elapsed().as_secs_f64();
            if results.len() != n {
                bail!(
                    "environments returned {} step results for {n} envs",
                    results.len()
                );
            }

            let t2 = Instant::now();
            self.obs = encode_images(enc.observation, self.envs.observations(), n, res, 32, &dev)?;
            if let Some(visits) = &mut self.visits {
                // A finished env shows its next episode's first view.
                let previous: Vec<Option<Action>> = (0..n)
                    .map(|i| (!results[i].done).then_some(actions[i]))
                    .collect();
                self.obs = step_and_append(visits, &self.obs, e, &previous);
            }
            let done: Vec<usize> = (0..n).filter(|i| results[*i].done).collect();
            if !done.is_empty() {
                let goals = self.envs.goal_images();
                let mut batch = Vec::with_capacity(done.len() * img_len);
                for &i in &done {
                    batch.extend_from_slice(&goals[i * img_len..(i + 1) * img_len]);
                }
                let emb = encode_images(enc.goal, &batch, done.len(), res, 32, &dev)?;
                for (k, &i) in done.iter().enumerate() {
                    self.goal[i * e..(i + 1) * e].copy_from_slice(&emb[k * e..(k + 1) * e]);
                }
            }
            timing.encode_s += t2.elapsed().as_secs_f64();

            let rewards: Vec<f32> = results.iter().map(|r| r.reward).collect();
            for (i, r) in results.iter().enumerate() {
                self.returns[i] += r.reward;
                if r.done {
                    if let Some(end) = r.end {
                        self.window.push(end, self.returns[i]);
                    }
                    self.returns[i] = 0.0;
                }
            }
            self.masks = results
                .iter()
                .map(|r| if r.done { 0.0 } else { 1.0 })
                .collect();
            self.prev = executed;
            self.hidden = hidden_after;
            let next_obs_pixels = if storage.pixel_len() > 0 {
                self.envs.observations()
            } else {
                &[]
            };
            storage.insert(&StepRecord {
                actions: &stored,
                log_probs: &log_probs,
                values: &values,
                rewards: &rewards,
                hidden_after: &self.hidden,
                next_obs: &self.obs,
                next_goal: &self.goal,
                next_prev_actions: &self.prev,
                next_masks: &self.masks,
                next_obs_pixels,
            })?;
            timing.env_steps += n as u64;
        }
        self.env_steps += timing.env_steps;
        Ok(timing)
    }

    /// Value estimates of the current states (the GAE bootstrap).
    pub fn bootstrap_values(&self, policy: &Policy) -> Result<Vec<f32>> {
        Ok(self.policy_step(policy)?.1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn sampling_follows_the_distribution_and_reports_log_probs() {
        let mut rng = StdRng::seed_from_u64(3);
        let logits = [0.0f32, (3.0f32).ln(), f32::MIN / 2.0, 0.0];
        let mut counts = [0usize; 4];
        for _ in 0..5000 {
            let (a, lp) = sample_logits(&logits, &mut rng);
            counts[a] += 1;
            let want = [0.2f32, 0.6, 0.0, 0.2][a].ln();
            assert!((lp - want).abs() < 1e-4, "{lp} {want}");
        }
        assert_eq!(counts[2], 0);
        assert!((counts[1] as f32 / 5000.0 - 0.6).abs() < 0.03, "{counts:?}");
        assert_eq!(argmax(&[0.1, 0.5, -1.0, 0.4]), 1);
    }

    #[test]
    fn dagger_executes_the_learner_except_a_wrong_stop() {
        assert_eq!(dagger_action(1, 2, false), 2);
        assert_eq!(dagger_action(1, 2, true), 1);
        assert_eq!(dagger_action(1, STOP, false), 1);
        assert_eq!(dagger_action(STOP, STOP, false), STOP);
        assert_eq!(dagger_action(STOP, 3, false), 3);
    }

    #[test]
    fn visit_features_ride_along_each_observation_and_restart_with_episodes() {
        use crate::envs::toy::ToyEnvs;
        use crate::rollout::RolloutShape;
        use zsel_node::nn::{seeded_var_builder, PolicyConfig};
        let (enc, _, _) = crate::imitation::tests::tiny_nets();
        let f = |x: &Tensor| enc.forward(x);
        let frozen = FrozenEncoders {
            observation: &f,
            goal: &f,
        };
        let vars = candle_nn::VarMap::new();
        let cfg = PolicyConfig {
            embedding_size: 16,
            prev_action_size: 4,
            hidden_size: 16,
            num_layers: 2,
            goal_match: true,
            extra_inputs: VISIT_FEATURES,
        };
        let policy = Policy::new(cfg, seeded_var_builder(&vars, 12, &Device::Cpu)).unwrap();
        let mut col = Collector::new(ToyEnvs::new(2, 32, 8, 5), &frozen, 16, 2, 16, 1, 20)
            .unwrap()
            .with_visit_features(true);
        let width = col.observation_size();
        assert_eq!(width, 16 + VISIT_FEATURES);
        let shape = RolloutShape {
            num_steps: 12,
            num_envs: 2,
            obs_dim: width,
            goal_dim: 16,
            hidden_layers: 2,
            hidden_size: 16,
        };
        let mut st = RolloutStorage::new(shape).unwrap();
        col.start(&mut st).unwrap();
        col.collect(&mut st, &policy, &frozen, Acting::Sample)
            .unwrap();
        let mb = st
            .recurrent_minibatches(1, &mut StdRng::seed_from_u64(1))
            .unwrap()
            .remove(0);
        // The own cell's visits (the second-last feature): one at every episode start (the
        // toy episodes last 8 steps, so step 8 starts anew), more where the walk stayed.
        let own = |k: usize| mb.obs[k * width + width - 2];
        let one = 2f32.ln() / 3.0;
        let starts: Vec<usize> = (0..mb.masks.len())
            .filter(|&k| mb.masks[k] == 0.0)
            .collect();
        assert!(starts.len() >= 4, "{:?}", mb.masks);
        for k in starts {
            assert!((own(k) - one).abs() < 1e-6, "step {k}: {}", own(k));
        }
        assert!((0..mb.masks.len()).any(|k| own(k) > one + 1e-3));
    }

    #[test]
    fn window_means() {
        let mut w = EpisodeWindow::new(2);
        let end = |s: bool, spl: f32| EpisodeEnd {
            success: s,
            spl,
            soft_spl: 0.0,
            steps: 10,
            distance_to_goal: 0.0,
        };
        w.push(end(false, 0.0), 100.0);
        w.push(end(true, 0.5), 2.0);
        w.push(end(true, 0.7), 4.0);
        let (r, s, spl, len) = w.means();
        assert_eq!((r, s, len), (3.0, 1.0, 10.0));
        assert!((spl - 0.6).abs() < 1e-6);
        assert_eq!(w.total, 3);
    }
}
