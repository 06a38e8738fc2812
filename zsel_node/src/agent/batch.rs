//! The batched runtime: N independent episodes stepped together, one f_O batch and one GRU step
//! for all of them per call. Evaluation and bag playback of many episodes use it directly; the
//! single-episode `Agent` is a batch of one.

use super::selection::{
    head_action, policy_stop_or, reach_in_a_row, select_action, HeadMoves, HeadState,
};
use super::visit_features::{step_and_append, VisitFeatures, VISIT_FEATURES};
use super::{ActionSelection, AgentStep};
use crate::frame::{frames_to_batch, Frame};
use crate::goal::{Goal, GoalEncoder, ReachView};
use crate::model_files::{Decoding, Model, StopSource};
use crate::nn::categorical::probabilities;
use crate::nn::{
    GoalLocator, GoalOffsetHead, Policy, ReachFeatures, ReachHead, SplitMix64, VisualEncoder,
    LOCATOR_MAP_BLOCK, NUM_ACTIONS,
};
use anyhow::{bail, Context, Result};
use candle_core::{DType, Device, Tensor};
use std::collections::HashMap;
use zsel_msgs::{Action, GoalModality};

/// One environment's episode: its cached goal embedding and recurrent state.
struct Episode {
    modality: GoalModality,
    goal: Tensor,
    /// The goal's map [1, C, H, W] after its reach head's block, kept where the head compares maps.
    goal_map: Option<Tensor>,
    /// The goal's first-block map [1, C, H, W], kept where its modality has a goal locator.
    locator_goal_map: Option<Tensor>,
    hidden: Tensor,
    prev_action: Option<Action>,
    steps: u64,
    /// The reach head's last probabilities, oldest first (a few, for `reach_steps`).
    reach_recent: Vec<f32>,
    /// What the head rule carries between steps (an approach under way, looks around).
    head: HeadState,
    /// Where the episode has been, for a policy that takes visit features.
    visits: VisitFeatures,
}

/// How one modality's goals STOP, resolved from the decoding.
#[derive(Clone, Copy, Debug)]
struct StopRule {
    /// The threshold on the STOP probability (the head's where it decides).
    threshold: Option<f32>,
    /// Whether the reach head decides STOP.
    from_head: bool,
    /// On how many steps in a row the head must reach the threshold.
    reach_steps: u32,
    /// How the head's decisions are carried out (steps forward, last mile, homing).
    moves: HeadMoves,
    /// The temperature sampled actions are drawn at.
    temperature: f32,
}

impl StopRule {
    const POLICY: StopRule = StopRule {
        threshold: None,
        from_head: false,
        reach_steps: 1,
        moves: HeadMoves::NONE,
        temperature: 1.0,
    };
}

/// What each modality's reach head compared in one step: its episodes' rows, their views'
/// features and their goals'.
type ReachInputs = HashMap<GoalModality, (Vec<u32>, ReachFeatures, ReachFeatures)>;

/// How many reach probabilities an episode keeps.
const REACH_HISTORY: usize = 8;

/// N plug & play episodes sharing f_O, the goal encoders and π.
pub struct BatchAgent {
    observation: VisualEncoder,
    policy: Policy,
    goal_encoders: HashMap<GoalModality, Box<dyn GoalEncoder>>,
    /// The reach head each modality's STOP may come from (absent: none for it), and how it
    /// sees the view.
    reach_heads: HashMap<GoalModality, (ReachHead, ReachView)>,
    /// The goal-offset head a modality's last mile walks by (absent: none for it); it sees
    /// what that modality's reach head sees.
    goal_offsets: HashMap<GoalModality, GoalOffsetHead>,
    /// The goal locator a modality's last mile walks by instead (absent: none for it); it
    /// compares the view's and the goal's first-block f_G^I maps.
    goal_locators: HashMap<GoalModality, GoalLocator>,
    episodes: Vec<Option<Episode>>,
    selection: ActionSelection,
    decoding: Decoding,
    /// `decoding` resolved per modality once, so a step does not parse the manifest's names.
    stop_thresholds: HashMap<GoalModality, StopRule>,
    rng: SplitMix64,
    device: Device,
}

impl BatchAgent {
    /// Composes `num_envs` episodes' worth of agent from the networks (greedy selection).
    pub fn new(
        observation: VisualEncoder,
        policy: Policy,
        goal_encoders: impl IntoIterator<Item = Box<dyn GoalEncoder>>,
        num_envs: usize,
    ) -> Result<Self> {
        if num_envs == 0 {
            bail!("a batch agent needs at least one environment")
        }
        if observation.embedding_size() != policy.config().embedding_size {
            bail!(
                "observation encoder gives {} features but the policy expects {}",
                observation.embedding_size(),
                policy.config().embedding_size
            )
        }
        Ok(BatchAgent {
            observation,
            policy,
            goal_encoders: goal_encoders
                .into_iter()
                .map(|e| (e.modality(), e))
                .collect(),
            reach_heads: HashMap::new(),
            goal_offsets: HashMap::new(),
            goal_locators: HashMap::new(),
            episodes: (0..num_envs).map(|_| None).collect(),
            selection: ActionSelection::Greedy,
            decoding: Decoding::default(),
            stop_thresholds: HashMap::new(),
            rng: SplitMix64::new(0),
            device: Device::Cpu,
        })
    }

    /// A batch agent from every part of a model.
    pub fn from_model(model: Model, num_envs: usize) -> Result<Self> {
        let decoding = model.manifest.decoding.clone();
        let reach_heads: HashMap<GoalModality, (ReachHead, ReachView)> = GoalModality::ALL
            .iter()
            .filter_map(|&m| {
                let view = model.manifest.reach_view_for(m);
                Some((m, (model.reach_head_for(m)?.clone(), view)))
            })
            .collect();
        let goal_offsets = model
            .goal_offset_heads
            .into_iter()
            .map(|(m, p)| (m, p.net))
            .collect();
        let goal_locators = model
            .goal_locators
            .into_iter()
            .map(|(m, p)| (m, p.net))
            .collect();
        let encoders = model.goal_encoders.into_values().map(|p| p.net);
        let mut agent =
            BatchAgent::new(model.observation.net, model.policy.net, encoders, num_envs)?;
        agent.reach_heads = reach_heads;
        agent.goal_offsets = goal_offsets;
        agent.goal_locators = goal_locators;
        agent.set_decoding(decoding)?;
        Ok(agent)
    }

    /// Plugs in (or removes) the reach head that `StopSource::ReachHead` decoding uses, for
    /// goals of every modality, seeing the view through f_G^I.
    pub fn set_reach_head(&mut self, head: Option<ReachHead>) -> Result<()> {
        if self.decoding.uses_reach_head() && head.is_none() {
            bail!("the decoding takes STOP from the reach head; set another decoding first")
        }
        // A head that compares maps compares like with like: image goals only.
        self.reach_heads = match head {
            Some(h) => GoalModality::ALL
                .iter()
                .filter(|&&m| !h.sees_maps() || m == GoalModality::Image)
                .map(|&m| (m, (h.clone(), ReachView::Image)))
                .collect(),
            None => HashMap::new(),
        };
        Ok(())
    }

    /// STOP only when its probability reaches `threshold` (None: plain greedy / sampling), for
    /// goals of every modality.
    pub fn set_stop_threshold(&mut self, threshold: Option<f32>) {
        self.set_decoding(Decoding::uniform(threshold))
            .expect("policy-sourced decoding needs no reach head");
    }

    /// Decodes with `decoding`'s per-modality STOP thresholds (a model's manifest holds them);
    /// an error, changing nothing, if it takes STOP from a reach head this agent lacks.
    pub fn set_decoding(&mut self, decoding: Decoding) -> Result<()> {
        decoding.check()?;
        for m in GoalModality::ALL {
            if decoding.stop_source_for(m) == StopSource::ReachHead
                && !self.reach_heads.contains_key(&m)
            {
                bail!("the decoding takes STOP for {m} goals from a reach head but this agent has none for them")
            }
            let locates = self.goal_locators.contains_key(&m);
            if decoding.last_mile_side_for(m).is_some()
                && !self.goal_offsets.contains_key(&m)
                && !locates
            {
                bail!("the decoding walks a last mile for {m} goals but this agent has no goal-offset head or goal locator for them")
            }
            if decoding.offset_gate_from_for(m).is_some()
                && !self.goal_offsets.get(&m).is_some_and(GoalOffsetHead::gated)
                && !locates
            {
                bail!("the decoding gates the goal-offset guesses for {m} goals but this agent's goal-offset head for them has no gate and it has no goal locator for them")
            }
        }
        self.stop_thresholds = GoalModality::ALL
            .iter()
            .map(|&m| {
                let entry = match decoding.stop_source_for(m) {
                    StopSource::ReachHead => StopRule {
                        threshold: Some(decoding.reach_threshold_for(m)),
                        from_head: true,
                        reach_steps: decoding.reach_steps_for(m),
                        moves: HeadMoves::from_decoding(&decoding, m),
                        temperature: decoding.move_temperature_for(m),
                    },
                    StopSource::Policy => StopRule {
                        threshold: decoding.stop_threshold_for(m),
                        temperature: decoding.move_temperature_for(m),
                        ..StopRule::POLICY
                    },
                };
                (m, entry)
            })
            .collect();
        self.decoding = decoding;
        Ok(())
    }

    /// Each episode's reach probability from its modality's head (None where it has none),
    /// rows of one modality going through their head together, their views `pixels` embedded
    /// as the head sees them; with what each head compared, which the goal-offset heads read.
    fn reach_probabilities(
        &self,
        pixels: &Tensor,
        goals: &Tensor,
        episodes: &[&Episode],
    ) -> Result<(Vec<Option<f32>>, ReachInputs)> {
        let mut out = vec![None; episodes.len()];
        let mut inputs = ReachInputs::new();
        for (m, (head, _)) in &self.reach_heads {
            let rows: Vec<u32> = (0..episodes.len() as u32)
                .filter(|&i| episodes[i as usize].modality == *m)
                .collect();
            if rows.is_empty() {
                continue;
            }
            let (seen, goal) = self.reach_inputs(*m, &rows, pixels, goals, episodes)?;
            let p = head.probabilities(&seen, &goal)?;
            for (&i, p) in rows.iter().zip(p.to_vec1::<f32>()?) {
                out[i as usize] = Some(p);
            }
            inputs.insert(*m, (rows, seen, goal));
        }
        Ok((out, inputs))
    }

    /// What `modality`'s reach head compares for episodes `rows` (all of that modality): their
    /// views `pixels` embedded as the head sees them, and their goals.
    fn reach_inputs(
        &self,
        modality: GoalModality,
        rows: &[u32],
        pixels: &Tensor,
        goals: &Tensor,
        episodes: &[&Episode],
    ) -> Result<(ReachFeatures, ReachFeatures)> {
        let m = modality;
        let (head, view) = self
            .reach_heads
            .get(&m)
            .with_context(|| format!("no reach head for {m} goals"))?;
        let encoder = self
            .goal_encoders
            .get(&view.encoder_modality())
            .with_context(|| {
                format!(
                    "the {m} reach head needs the {} goal encoder to embed the view",
                    view.encoder_modality()
                )
            })?;
        let idx = Tensor::new(rows, &self.device)?;
        let block = head.map_block();
        let seen = view.features(encoder.as_ref(), &pixels.index_select(&idx, 0)?, block)?;
        let goal_map = match block {
            Some(_) => Some(Tensor::cat(
                &rows
                    .iter()
                    .map(|&i| {
                        episodes[i as usize].goal_map.as_ref().with_context(|| {
                            format!("the {m} reach head compares maps but the goal has none")
                        })
                    })
                    .collect::<Result<Vec<_>>>()?,
                0,
            )?),
            None => None,
        };
        let goal = ReachFeatures {
            embedding: goals.index_select(&idx, 0)?,
            map: goal_map,
        };
        Ok((seen, goal))
    }

    /// Where episode `row`'s goal-offset head puts its goal from its view [ahead, left] (m),
    /// from the features its reach head compared this step (`inputs`); None where its gate is
    /// below `gate_from`.
    fn goal_offset(
        &self,
        row: usize,
        modality: GoalModality,
        inputs: &ReachInputs,
        gate_from: Option<f32>,
        pixels: &Tensor,
        episode: &Episode,
    ) -> Result<Option<[f32; 2]>> {
        if let Some(locator) = self.goal_locators.get(&modality) {
            return self.locate(locator, row, gate_from, pixels, episode);
        }
        let (Some(head), Some((rows, seen, goal))) =
            (self.goal_offsets.get(&modality), inputs.get(&modality))
        else {
            return Ok(None);
        };
        let Some(k) = rows.iter().position(|&r| r as usize == row) else {
            return Ok(None);
        };
        let idx = Tensor::new(&[k as u32], &self.device)?;
        Ok(head
            .gated_offsets(&seen.rows(&idx)?, &goal.rows(&idx)?, gate_from)?
            .first()
            .copied()
            .flatten())
    }

    /// Where `locator` puts episode `row`'s goal from its view in `pixels`; None where its
    /// facing probability is below `gate_from`. It costs one more f_G^I pass over that one
    /// view (the reach head's stops at another block), only on steps that ask for a guess.
    fn locate(
        &self,
        locator: &GoalLocator,
        row: usize,
        gate_from: Option<f32>,
        pixels: &Tensor,
        episode: &Episode,
    ) -> Result<Option<[f32; 2]>> {
        let goal_map = episode
            .locator_goal_map
            .as_ref()
            .context("a goal locator needs the goal's map, kept at reset")?;
        let encoder = self
            .goal_encoders
            .get(&GoalModality::Image)
            .context("the goal locator needs the image goal encoder to see the view")?;
        let view = ReachView::Image
            .features(
                encoder.as_ref(),
                &pixels.narrow(0, row, 1)?,
                Some(LOCATOR_MAP_BLOCK),
            )?
            .map
            .context("f_G^I gave no map")?;
        Ok(locator.gated_offset(&view, goal_map, gate_from)?)
    }

    /// The decoding in use.
    pub fn decoding(&self) -> &Decoding {
        &self.decoding
    }

    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.episodes.len()
    }

    /// Plugs in (or replaces) one modality's encoder; returns the replaced one.
    pub fn set_goal_encoder(
        &mut self,
        encoder: Box<dyn GoalEncoder>,
    ) -> Option<Box<dyn GoalEncoder>> {
        self.goal_encoders.insert(encoder.modality(), encoder)
    }

    /// The modalities goals can be given in, sorted by name.
    pub fn modalities(&self) -> Vec<GoalModality> {
        let mut m: Vec<_> = self.goal_encoders.keys().copied().collect();
        m.sort_by_key(|m| m.name());
        m
    }

    /// Switches between greedy and seeded sampling (re-seeds the sampler).
    pub fn set_selection(&mut self, selection: ActionSelection) {
        if let ActionSelection::Sample { seed } = selection {
            self.rng = SplitMix64::new(seed);
        }
        self.selection = selection;
    }

    /// The current selection.
    pub fn selection(&self) -> ActionSelection {
        self.selection
    }

    /// The resolution frames are resized to.
    pub fn resolution(&self) -> usize {
        self.observation.backbone().config().resolution
    }

    fn check_env(&self, env: usize) -> Result<()> {
        if env >= self.episodes.len() {
            bail!(
                "environment {env} out of range (the batch has {})",
                self.episodes.len()
            )
        }
        Ok(())
    }

    /// Starts environment `env`'s episode towards `goal` (encoded once, here). On error the
    /// previous episode is left as it was.
    pub fn reset(&mut self, env: usize, goal: &Goal) -> Result<()> {
        self.check_env(env)?;
        let modality = goal.modality();
        let Some(encoder) = self.goal_encoders.get(&modality) else {
            bail!(
                "this agent has no {modality} goal encoder (it has: {:?})",
                self.modalities()
            )
        };
        let map_block = self
            .reach_heads
            .get(&modality)
            .and_then(|(h, _)| h.map_block());
        let encoded = match map_block {
            None => encoder.encode(goal).map(|e| (e, None)),
            Some(block) => encoder
                .prepare(goal)
                .and_then(|x| Ok(encoder.forward_with_map(&x.unsqueeze(0)?, block)?)),
        };
        let (embedding, goal_map) =
            encoded.with_context(|| format!("encoding the {modality} goal"))?;
        let locator_goal_map = match self.goal_locators.contains_key(&modality) {
            true => Some(
                encoder
                    .prepare(goal)
                    .and_then(
                        |x| Ok(encoder.forward_with_map(&x.unsqueeze(0)?, LOCATOR_MAP_BLOCK)?),
                    )
                    .with_context(|| format!("mapping the {modality} goal for its locator"))?
                    .1
                    .context("the goal encoder gave no map")?,
            ),
            false => None,
        };
        self.start(env, modality, embedding, goal_map)?;
        if let Some(Some(e)) = self.episodes.get_mut(env) {
            e.locator_goal_map = locator_goal_map.map(|m| m.detach());
        }
        Ok(())
    }

    /// Starts `env`'s episode from a precomputed goal embedding [1, E] or [E].
    pub fn reset_with_embedding(
        &mut self,
        env: usize,
        modality: GoalModality,
        embedding: Tensor,
    ) -> Result<()> {
        if self
            .reach_heads
            .get(&modality)
            .is_some_and(|(h, _)| h.sees_maps())
        {
            bail!("the {modality} reach head compares the goal's map: reset with the goal itself")
        }
        if self.goal_locators.contains_key(&modality) {
            bail!("the {modality} goal locator compares the goal's map: reset with the goal itself")
        }
        self.start(env, modality, embedding, None)
    }

    fn start(
        &mut self,
        env: usize,
        modality: GoalModality,
        embedding: Tensor,
        goal_map: Option<Tensor>,
    ) -> Result<()> {
        self.check_env(env)?;
        let e = self.policy.config().embedding_size;
        let goal = match embedding.dims() {
            [n] if *n == e => embedding.unsqueeze(0)?,
            [1, n] if *n == e => embedding,
            d => bail!("goal embedding must be [1, {e}], got {d:?}"),
        };
        if goal
            .flatten_all()?
            .to_vec1::<f32>()?
            .iter()
            .any(|v| !v.is_finite())
        {
            bail!("goal embedding holds non-finite values")
        }
        let hidden = self.policy.zero_state(1, &self.device)?;
        self.episodes[env] = Some(Episode {
            modality,
            goal: goal.detach(),
            goal_map: goal_map.map(|m| m.detach()),
            locator_goal_map: None,
            hidden,
            prev_action: None,
            steps: 0,
            reach_recent: Vec::new(),
            head: HeadState::default(),
            visits: VisitFeatures::default(),
        });
        Ok(())
    }

    /// The modality of `env`'s goal, if its episode is running.
    pub fn goal_modality(&self, env: usize) -> Option<GoalModality> {
        self.episodes.get(env)?.as_ref().map(|e| e.modality)
    }

    /// `env`'s cached goal embedding [1, E].
    pub fn goal_embedding(&self, env: usize) -> Option<&Tensor> {
        self.episodes.get(env)?.as_ref().map(|e| &e.goal)
    }

    /// Steps taken in `env`'s episode.
    pub fn episode_steps(&self, env: usize) -> u64 {
        self.episodes
            .get(env)
            .and_then(|e| e.as_ref())
            .map_or(0, |e| e.steps)
    }

    /// One decision for every environment: `frames[i]` is env i's observation. Every env must
    /// have been reset. On error no episode changes.
    pub fn step(&mut self, frames: &[Frame]) -> Result<Vec<AgentStep>> {
        let n = self.episodes.len();
        if frames.len() != n {
            bail!(
                "step needs one frame per environment: got {}, the batch has {n}",
                frames.len()
            )
        }
        let mut episodes = Vec::with_capacity(n);
        for (i, e) in self.episodes.iter().enumerate() {
            match e {
                Some(e) => episodes.push(e),
                None => bail!("step called before reset(goal) for environment {i}"),
            }
        }
        let pixels = frames_to_batch(frames, self.resolution(), &self.device)?;
        let obs = self.observation.forward(&pixels)?;
        let mut visits: Vec<VisitFeatures> = episodes.iter().map(|e| e.visits.clone()).collect();
        let policy_obs = if self.policy.config().extra_inputs > 0 {
            let rows: Vec<Vec<f32>> = obs.to_dtype(DType::F32)?.to_vec2()?;
            let previous: Vec<Option<Action>> = episodes.iter().map(|e| e.prev_action).collect();
            let e = rows.first().map_or(0, Vec::len);
            let flat = step_and_append(&mut visits, &rows.concat(), e, &previous);
            Tensor::from_vec(flat, (n, e + VISIT_FEATURES), &self.device)?
        } else {
            obs.clone()
        };
        let goals = Tensor::cat(&episodes.iter().map(|e| &e.goal).collect::<Vec<_>>(), 0)?;
        let hidden = Tensor::cat(&episodes.iter().map(|e| &e.hidden).collect::<Vec<_>>(), 1)?;
        let prev: Vec<u32> = episodes
            .iter()
            .map(|e| e.prev_action.map_or(0, |a| a.id() as u32))
            .collect();
        let masks: Vec<f32> = episodes
            .iter()
            .map(|e| if e.prev_action.is_some() { 1.0 } else { 0.0 })
            .collect();
        let out = self.policy.forward_step(
            &policy_obs,
            &goals,
            &Tensor::new(prev.as_slice(), &self.device)?,
            &Tensor::new(masks.as_slice(), &self.device)?,
            &hidden,
        )?;
        let probs = probabilities(&out.logits)?
            .to_dtype(DType::F32)?
            .to_vec2::<f32>()?;
        let values = out.values.to_vec1::<f32>()?;
        // The head costs one more ResNet9 pass: run it only when some goal's STOP comes from it.
        let any_from_head = episodes.iter().any(|e| {
            self.stop_thresholds
                .get(&e.modality)
                .is_some_and(|r| r.from_head)
        });
        let (reach, reach_inputs) = if any_from_head && !self.reach_heads.is_empty() {
            let (p, inputs) = self.reach_probabilities(&pixels, &goals, &episodes)?;
            (Some(p), inputs)
        } else {
            (None, ReachInputs::new())
        };
        if probs
            .iter()
            .flatten()
            .chain(values.iter())
            .any(|v| !v.is_finite())
        {
            bail!("the policy produced non-finite outputs (probabilities {probs:?}, values {values:?})")
        }
        let mut steps = Vec::with_capacity(n);
        let mut heads = Vec::with_capacity(n);
        for (i, (p, e)) in probs.iter().zip(&episodes).enumerate() {
            let mut probabilities = [0f32; NUM_ACTIONS];
            probabilities.copy_from_slice(p);
            let u = match self.selection {
                ActionSelection::Greedy => 0.0,
                ActionSelection::Sample { .. } => self.rng.next_f64() as f32,
            };
            let rule = self
                .stop_thresholds
                .get(&e.modality)
                .copied()
                .unwrap_or(StopRule::POLICY);
            let p_reach = reach.as_ref().and_then(|r| r[i]);
            // With the reach head deciding, its probability stands in for the policy's STOP.
            let mut decide = probabilities;
            if let (true, Some(p)) = (rule.from_head, p_reach) {
                decide[Action::Stop as usize] =
                    reach_in_a_row(p, &e.reach_recent, rule.reach_steps);
            }
            let id = select_action(&decide, self.selection, rule.threshold, rule.temperature, u);
            let mut action =
                Action::from_id(id as u8).expect("the policy has one output per action");
            let mut head = e.head.clone();
            if let (true, Some(p)) = (rule.from_head, p_reach) {
                action = head_action(
                    action,
                    p,
                    e.reach_recent.last().copied(),
                    e.prev_action,
                    &mut head,
                    rule.moves,
                    || {
                        self.goal_offset(
                            i,
                            e.modality,
                            &reach_inputs,
                            rule.moves.offset_gate_from,
                            &pixels,
                            e,
                        )
                    },
                )?;
                action = policy_stop_or(action, probabilities[Action::Stop as usize], rule.moves);
            }
            heads.push(head);
            steps.push(AgentStep {
                action,
                probabilities,
                value: values[i],
                reach: p_reach,
            });
        }
        let updates = self.episodes.iter_mut().zip(&steps).zip(heads).zip(visits);
        for (i, (((slot, s), head), visits)) in updates.enumerate() {
            let e = slot.as_mut().expect("checked above");
            e.head = head;
            e.visits = visits;
            e.hidden = out.hidden.narrow(1, i, 1)?;
            e.prev_action = Some(s.action);
            e.steps += 1;
            if let Some(p) = s.reach {
                if e.reach_recent.len() == REACH_HISTORY {
                    e.reach_recent.remove(0);
                }
                e.reach_recent.push(p);
            }
        }
        Ok(steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::Agent;
    use crate::frame::PixelEncoding;
    use crate::model_files::Manifest;
    use crate::nn::Kernels;

    fn model() -> Model {
        Model::init(Manifest::reference(64), 21, Kernels::Stock, &Device::Cpu).unwrap()
    }

    /// `model()` with a fresh reach head serving image goals (and every other modality).
    fn model_with_image_head() -> Result<Model> {
        let mut m = model();
        m.manifest.reach_head = Some("reach_head.safetensors".into());
        m.reach_head = Some(crate::model_files::build_reach_head(
            &m.manifest,
            GoalModality::Image,
            3,
            &Device::Cpu,
        )?);
        Ok(m)
    }

    fn frame(seed: u64) -> Frame<'static> {
        let mut rng = SplitMix64::new(seed);
        let rgb: Vec<u8> = (0..64 * 48 * 3)
            .map(|_| (rng.next_u64() % 256) as u8)
            .collect();
        Frame::packed(64, 48, PixelEncoding::Rgb8, rgb).unwrap()
    }

    /// The greedy choice for probabilities `p` (no threshold).
    fn greedy_of(p: &[f32; NUM_ACTIONS]) -> usize {
        select_action(p, ActionSelection::Greedy, None, 1.0, 0.0)
    }

    #[test]
    fn a_batch_equals_independent_single_agents() -> Result<()> {
        let goals = [
            Goal::Label("bed".into()),
            Goal::Image(frame(9)),
            Goal::Label("office".into()),
        ];
        let mut batch = BatchAgent::from_model(model(), 3)?;
        let mut singles: Vec<Agent> = (0..3)
            .map(|_| Agent::from_model(model()).unwrap())
            .collect();
        for (i, g) in goals.iter().enumerate() {
            batch.reset(i, g)?;
            singles[i].reset(g)?;
        }
        for t in 0..4u64 {
            // Env 1 restarts mid-way: only its state is cleared.
            if t == 2 {
                batch.reset(1, &goals[1])?;
                singles[1].reset(&goals[1])?;
            }
            let frames: Vec<Frame> = (0..3).map(|i| frame(10 * t + i)).collect();
            let got = batch.step(&frames)?;
            for i in 0..3 {
                let want = singles[i].step(&frames[i])?;
                assert_eq!(want.action, got[i].action, "t {t} env {i}");
                for (a, b) in want.probabilities.iter().zip(got[i].probabilities) {
                    assert!((a - b).abs() < 1e-5, "t {t} env {i}: {a} vs {b}");
                }
                assert!((want.value - got[i].value).abs() < 1e-4, "t {t} env {i}");
            }
        }
        assert_eq!(batch.episode_steps(1), 2);
        Ok(())
    }

    /// `model()` with the visit features, their weights set to 0.05 so that they matter.
    fn model_with_visit_features() -> Result<Model> {
        let m = {
            let mut m = model();
            m.widen_policy_for_visit_features(&Device::Cpu)?;
            m
        };
        {
            let data = m.policy.vars.data().lock().unwrap();
            let w = &data["gru.weight_ih_l0"];
            let (rows, cols) = w.dims2()?;
            let kept = w.as_tensor().narrow(1, 0, cols - VISIT_FEATURES)?;
            let extra = Tensor::full(0.05f32, (rows, VISIT_FEATURES), &Device::Cpu)?;
            w.set(&Tensor::cat(&[&kept, &extra], 1)?)?;
        }
        Ok(m)
    }

    #[test]
    fn visit_features_reach_the_policy_and_are_kept_per_episode() -> Result<()> {
        let goal = Goal::Image(frame(9));
        let mut batch = BatchAgent::from_model(model_with_visit_features()?, 2)?;
        let mut singles: Vec<Agent> = (0..2)
            .map(|_| Agent::from_model(model_with_visit_features().unwrap()).unwrap())
            .collect();
        let mut plain = Agent::from_model(model())?;
        for (i, single) in singles.iter_mut().enumerate() {
            batch.reset(i, &goal)?;
            single.reset(&goal)?;
        }
        plain.reset(&goal)?;
        for t in 0..6u64 {
            // Env 0 always sees one view (its forward moves are blocked), env 1 new ones.
            let frames = [frame(100), frame(10 * t + 1)];
            let got = batch.step(&frames)?;
            for i in 0..2 {
                let want = singles[i].step(&frames[i])?;
                assert_eq!(want.action, got[i].action, "t {t} env {i}");
                for (a, b) in want.probabilities.iter().zip(got[i].probabilities) {
                    assert!((a - b).abs() < 1e-5, "t {t} env {i}: {a} vs {b}");
                }
            }
            if t == 0 {
                // The features (the own cell's visit at least) move the policy's output.
                let without = plain.step(&frames[0])?;
                assert_ne!(without.probabilities, got[0].probabilities);
            }
        }
        Ok(())
    }

    #[test]
    fn the_reach_head_decides_stop_when_the_decoding_says_so() -> Result<()> {
        let mut m = model_with_image_head()?;
        m.manifest.decoding.stop_source = StopSource::ReachHead;
        // Image: any reach probability passes 0; label: none reaches 1 (a fresh head is unsure).
        m.manifest
            .decoding
            .set_stop_threshold_for(GoalModality::Image, Some(0.0));
        m.manifest
            .decoding
            .set_stop_threshold_for(GoalModality::Label, Some(1.0));
        let mut batch = BatchAgent::from_model(m, 2)?;
        batch.reset(0, &Goal::Image(frame(3)))?;
        batch.reset(1, &Goal::Label("tv".into()))?;
        for t in 0..3 {
            let got = batch.step(&[frame(2 * t), frame(2 * t + 1)])?;
            let p = got[1].reach.expect("the model has a reach head");
            assert!((0.0..1.0).contains(&p), "reach probability {p}");
            assert_eq!(got[0].action, Action::Stop, "t {t}");
            assert_ne!(got[1].action, Action::Stop, "t {t}");
            // The label goal's action is the greedy choice among the moves.
            let mut moves = got[1].probabilities;
            moves[Action::Stop as usize] = 0.0;
            let greedy = greedy_of(&moves);
            assert_eq!(got[1].action.id() as usize, greedy, "t {t}");
        }
        // Per modality: image from the head, label from the policy (no threshold: greedy).
        let mut mixed = Decoding::default();
        mixed.set_stop_source_for(GoalModality::Image, StopSource::ReachHead);
        mixed.set_stop_threshold_for(GoalModality::Image, Some(0.0));
        batch.set_decoding(mixed)?;
        batch.reset(0, &Goal::Image(frame(3)))?;
        batch.reset(1, &Goal::Label("tv".into()))?;
        let got = batch.step(&[frame(5), frame(6)])?;
        assert_eq!(got[0].action, Action::Stop);
        let greedy = greedy_of(&got[1].probabilities);
        assert_eq!(got[1].action.id() as usize, greedy);
        // Without the head the reach decoding is refused and the agent keeps its decoding.
        assert!(batch.set_reach_head(None).is_err());
        let mut plain = BatchAgent::from_model(model(), 1)?;
        let d = Decoding {
            stop_source: StopSource::ReachHead,
            ..Decoding::default()
        };
        assert!(plain.set_decoding(d).is_err());
        assert_eq!(plain.decoding().stop_source, StopSource::Policy);
        Ok(())
    }

    #[test]
    fn the_policys_own_stop_decides_beside_the_head_where_the_decoding_says_so() -> Result<()> {
        // The image head never reaches 1; the policy's STOP probability is above 0.
        let mut d = Decoding::default();
        d.set_stop_source_for(GoalModality::Image, StopSource::ReachHead);
        d.set_stop_threshold_for(GoalModality::Image, Some(1.0));
        let mut batch = BatchAgent::from_model(model_with_image_head()?, 1)?;
        let mut actions = |d: &Decoding| -> Result<Vec<Action>> {
            batch.set_decoding(d.clone())?;
            batch.reset(0, &Goal::Image(frame(3)))?;
            (0..3)
                .map(|t| Ok(batch.step(&[frame(t)])?[0].action))
                .collect()
        };
        assert!(actions(&d)?.iter().all(|a| *a != Action::Stop));
        d.policy_stop_from_by_modality.insert("image".into(), 0.0);
        assert!(actions(&d)?.iter().all(|a| *a == Action::Stop));
        // A label goal takes its STOP from the policy already: the setting is refused.
        d.policy_stop_from_by_modality.insert("label".into(), 0.0);
        assert!(batch.set_decoding(d).is_err());
        Ok(())
    }

    #[test]
    fn a_cold_move_temperature_samples_the_greedy_move_for_its_modality_only() -> Result<()> {
        let mut d = Decoding::uniform(Some(1.0));
        // A fresh policy is nearly uniform over the moves, so only a very low T is greedy.
        d.move_temperature_by_modality.insert("image".into(), 1e-6);
        let mut batch = BatchAgent::from_model(model(), 2)?;
        batch.set_decoding(d)?;
        batch.set_selection(ActionSelection::Sample { seed: 7 });
        let (mut image_greedy, mut label_greedy) = (0, 0);
        for t in 0..60 {
            if t % 10 == 0 {
                batch.reset(0, &Goal::Image(frame(3)))?;
                batch.reset(1, &Goal::Image(frame(3)))?;
                // Row 1 is re-reset as a label goal: it keeps temperature 1.
                batch.reset(1, &Goal::Label("tv".into()))?;
            }
            let got = batch.step(&[frame(t), frame(t + 1)])?;
            let greedy = |s: &AgentStep| {
                let mut moves = s.probabilities;
                moves[Action::Stop as usize] = 0.0;
                greedy_of(&moves)
            };
            image_greedy += (got[0].action.id() as usize == greedy(&got[0])) as usize;
            label_greedy += (got[1].action.id() as usize == greedy(&got[1])) as usize;
        }
        assert_eq!(
            image_greedy, 60,
            "at T = 1e-6 every image move is the greedy one"
        );
        assert!(
            label_greedy < 60,
            "label goals still sample at T = 1 ({label_greedy} greedy)"
        );
        Ok(())
    }

    #[test]
    fn a_modalitys_own_reach_head_decides_its_stop_alone() -> Result<()> {
        let mut m = model();
        m.manifest
            .reach_head_by_modality
            .insert("label".into(), "reach_head_label.safetensors".into());
        m.reach_heads_by_modality.insert(
            GoalModality::Label,
            crate::model_files::build_reach_head(
                &m.manifest,
                GoalModality::Label,
                5,
                &Device::Cpu,
            )?,
        );
        let d = &mut m.manifest.decoding;
        d.set_stop_source_for(GoalModality::Label, StopSource::ReachHead);
        d.set_stop_threshold_for(GoalModality::Label, Some(0.0));
        let mut batch = BatchAgent::from_model(m, 2)?;
        batch.reset(0, &Goal::Image(frame(3)))?;
        batch.reset(1, &Goal::Label("tv".into()))?;
        let got = batch.step(&[frame(1), frame(2)])?;
        assert_eq!(got[1].action, Action::Stop);
        assert!(got[1].reach.is_some_and(|p| p > 0.0 && p < 1.0));
        assert_eq!(got[0].reach, None, "image goals have no head here");
        let greedy = greedy_of(&got[0].probabilities);
        assert_eq!(
            got[0].action.id() as usize,
            greedy,
            "image goals keep the policy's STOP"
        );
        // Two steps in a row: the first step of an episode never STOPs, the second does.
        let mut twice = batch.decoding().clone();
        twice.reach_steps_by_modality.insert("label".into(), 2);
        batch.set_decoding(twice)?;
        batch.reset(1, &Goal::Label("tv".into()))?;
        let first = batch.step(&[frame(3), frame(4)])?;
        assert_ne!(first[1].action, Action::Stop);
        let second = batch.step(&[frame(5), frame(6)])?;
        assert_eq!(second[1].action, Action::Stop);
        // One MOVE_FORWARD first: the head's STOP becomes a forward move, then the STOP.
        let mut forward = batch.decoding().clone();
        forward.reach_steps_by_modality.clear();
        forward.reach_forward_by_modality.insert("label".into(), 1);
        batch.set_decoding(forward)?;
        batch.reset(1, &Goal::Label("tv".into()))?;
        let walked: Vec<Action> = (0..3)
            .map(|t| Ok(batch.step(&[frame(t), frame(t + 1)])?[1].action))
            .collect::<Result<_>>()?;
        assert_eq!(walked, [Action::MoveForward, Action::Stop, Action::Stop]);
        batch.reset(1, &Goal::Label("tv".into()))?;
        assert_eq!(
            batch.step(&[frame(8), frame(9)])?[1].action,
            Action::MoveForward,
            "a reset starts without an approach"
        );
        // Image goals have no head here, so taking their STOP from one is refused.
        let mut all = batch.decoding().clone();
        all.set_stop_source_for(GoalModality::Image, StopSource::ReachHead);
        assert!(batch.set_decoding(all).is_err());
        Ok(())
    }

    #[test]
    fn the_shipped_model_loads_and_steps_with_its_own_decoding() -> Result<()> {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(crate::model_files::DEFAULT_MODEL_DIR);
        let model = Model::load(&dir, Kernels::Stock, &Device::Cpu)?;
        let decoding = model.manifest.decoding.clone();
        let mut batch = BatchAgent::from_model(model, 2)?;
        assert_eq!(batch.decoding(), &decoding);
        batch.reset(0, &Goal::Image(frame(3)))?;
        batch.reset(1, &Goal::Label("bed".into()))?;
        for t in 0..3 {
            let got = batch.step(&[frame(2 * t), frame(2 * t + 1)])?;
            assert!(
                got.iter().all(|s| s.reach.is_some()),
                "every modality has a head"
            );
        }
        Ok(())
    }

    /// The image-head model with a seeded goal-offset head, image goals taking STOP from the
    /// reach head.
    fn model_with_image_and_offset_heads() -> Result<Model> {
        let mut m = model_with_image_head()?;
        let offset = crate::model_files::build_goal_offset_head(
            &m.manifest,
            GoalModality::Image,
            4,
            &Device::Cpu,
        )?;
        m.goal_offset_heads.insert(GoalModality::Image, offset);
        m.manifest
            .decoding
            .set_stop_source_for(GoalModality::Image, StopSource::ReachHead);
        Ok(m)
    }

    /// A goal-offset head that puts every goal at `[ahead, left]` metres.
    fn fixed_offset_head(offset: [f32; 2]) -> Result<GoalOffsetHead> {
        fixed_gated_offset_head(offset, None)
    }

    /// The same with a gate whose logit is `gate` everywhere (None: no gate).
    fn fixed_gated_offset_head(offset: [f32; 2], gate: Option<f32>) -> Result<GoalOffsetHead> {
        let vm = candle_nn::VarMap::new();
        let vb = crate::nn::seeded_var_builder(&vm, 1, &Device::Cpu);
        let grid = crate::model_files::Manifest::reference(64).reach_map_grid(GoalModality::Image);
        let head = GoalOffsetHead::new(128, grid, gate.is_some(), vb)?;
        for (name, var) in vm.data().lock().unwrap().iter() {
            let value = match name.as_str() {
                "ahead.out.bias" => offset[0],
                "left.out.bias" => offset[1],
                "gate.out.bias" => gate.unwrap_or(0.0),
                _ => 0.0,
            };
            if name.contains(".out.") {
                var.set(&var.as_tensor().ones_like()?.affine(0.0, value as f64)?)?;
            }
        }
        Ok(head)
    }

    #[test]
    fn a_look_around_turns_on_the_spot_until_homing_takes_over() -> Result<()> {
        let mut m = model_with_image_and_offset_heads()?;
        let d = &mut m.manifest.decoding;
        d.set_stop_threshold_for(GoalModality::Image, Some(1.0));
        d.last_mile_side_by_modality.insert("image".into(), 0.5);
        d.homing_from_by_modality.insert("image".into(), 1.0);
        d.look_around_every_by_modality.insert("image".into(), 3);
        let mut batch = BatchAgent::from_model(m, 1)?;
        batch
            .goal_offsets
            .insert(GoalModality::Image, fixed_offset_head([5.0, 0.0])?);
        let walk = |batch: &mut BatchAgent, homing_from: f32| -> Result<Vec<Action>> {
            let mut d = batch.decoding().clone();
            d.homing_from_by_modality
                .insert("image".into(), homing_from);
            batch.set_decoding(d)?;
            batch.reset(0, &Goal::Image(frame(3)))?;
            (0..30)
                .map(|t| Ok(batch.step(&[frame(t)])?[0].action))
                .collect()
        };
        // A head never sure enough to steer: eleven turns at the start, and again three
        // steps after.
        let looked = walk(&mut batch, 1.0)?;
        assert_eq!(looked[..11], [Action::TurnLeft; 11], "{looked:?}");
        assert_eq!(looked[14..25], [Action::TurnLeft; 11], "{looked:?}");
        // Homing from 0 steers every step: the goal is put ahead, so no look, only walking.
        assert_eq!(walk(&mut batch, 0.0)?, [Action::MoveForward; 30]);
        Ok(())
    }

    #[test]
    fn a_last_mile_walks_to_the_side_the_offset_head_puts_the_goal_then_stops() -> Result<()> {
        let mut m = model_with_image_and_offset_heads()?;
        let d = &mut m.manifest.decoding;
        d.set_stop_threshold_for(GoalModality::Image, Some(0.0));
        d.reach_forward_by_modality.insert("image".into(), 1);
        let mut batch = BatchAgent::from_model(m, 1)?;
        let walk = |batch: &mut BatchAgent, side: f32| -> Result<Vec<Action>> {
            let mut d = batch.decoding().clone();
            d.last_mile_side_by_modality.insert("image".into(), side);
            batch.set_decoding(d)?;
            batch.reset(0, &Goal::Image(frame(3)))?;
            (0..8)
                .map(|t| Ok(batch.step(&[frame(t)])?[0].action))
                .collect()
        };
        // No side guess is that far: the plain step forward, then the STOP.
        let plain = walk(&mut batch, 1e6)?;
        assert_eq!(plain[..2], [Action::MoveForward, Action::Stop]);
        // Every guess is past a tiny side distance: a quarter turn, 1–3 steps, the STOP.
        let walked = walk(&mut batch, 1e-6)?;
        let turn = walked[0];
        assert!(
            matches!(turn, Action::TurnLeft | Action::TurnRight),
            "{walked:?}"
        );
        assert_eq!(walked[..3], [turn; 3], "{walked:?}");
        let forwards = walked[3..]
            .iter()
            .take_while(|a| **a == Action::MoveForward)
            .count();
        assert!((1..=3).contains(&forwards), "{walked:?}");
        assert!(
            walked[3 + forwards..].iter().all(|a| *a == Action::Stop),
            "{walked:?}"
        );
        // Homing from 0 and a STOP threshold no head reaches: every move is the offset
        // head's. With the goal put 5 m to the left, that is a left turn every step.
        batch
            .goal_offsets
            .insert(GoalModality::Image, fixed_offset_head([0.0, 5.0])?);
        let mut d = batch.decoding().clone();
        d.set_stop_threshold_for(GoalModality::Image, Some(1.0));
        d.last_mile_side_by_modality.insert("image".into(), 0.5);
        d.homing_from_by_modality.insert("image".into(), 0.0);
        batch.set_decoding(d.clone())?;
        batch.reset(0, &Goal::Image(frame(3)))?;
        let steered: Vec<Action> = (0..4)
            .map(|t| Ok(batch.step(&[frame(t)])?[0].action))
            .collect::<Result<_>>()?;
        assert_eq!(steered, [Action::TurnLeft; 4]);
        // Without homing the same head leaves the moves to the policy.
        d.homing_from_by_modality.clear();
        batch.set_decoding(d)?;
        batch.reset(0, &Goal::Image(frame(3)))?;
        let policy: Vec<Action> = (0..4)
            .map(|t| Ok(batch.step(&[frame(t)])?[0].action))
            .collect::<Result<_>>()?;
        assert_ne!(policy, steered);
        // A gate that is sure the view tells nothing leaves the moves to the policy too; one
        // that trusts it, to homing. Gating a head without a gate is refused.
        let mut gated = batch.decoding().clone();
        gated.homing_from_by_modality.insert("image".into(), 0.0);
        gated
            .offset_gate_from_by_modality
            .insert("image".into(), 0.5);
        let e = format!("{:#}", batch.set_decoding(gated.clone()).unwrap_err());
        assert!(e.contains("has no gate"), "{e}");
        for (logit, want_steered) in [(-20.0, false), (20.0, true)] {
            batch.goal_offsets.insert(
                GoalModality::Image,
                fixed_gated_offset_head([0.0, 5.0], Some(logit))?,
            );
            batch.set_decoding(gated.clone())?;
            batch.reset(0, &Goal::Image(frame(3)))?;
            let walked: Vec<Action> = (0..4)
                .map(|t| Ok(batch.step(&[frame(t)])?[0].action))
                .collect::<Result<_>>()?;
            assert_eq!(
                walked == steered,
                want_steered,
                "gate logit {logit}: {walked:?}"
            );
            assert_eq!(
                walked == policy,
                !want_steered,
                "gate logit {logit}: {walked:?}"
            );
        }
        // The rule without an offset head is refused, naming what is missing.
        let mut no_offsets = BatchAgent::from_model(model_with_image_head()?, 1)?;
        let e = format!(
            "{:#}",
            no_offsets
                .set_decoding(batch.decoding().clone())
                .unwrap_err()
        );
        assert!(e.contains("goal-offset head"), "{e}");
        Ok(())
    }

    #[test]
    fn an_edgemap_head_sees_the_views_edgemap_through_the_edgemap_encoder() -> Result<()> {
        let mut m = model();
        m.manifest
            .reach_head_by_modality
            .insert("edgemap".into(), "reach_head_edgemap.safetensors".into());
        m.manifest
            .reach_view_by_modality
            .insert("edgemap".into(), ReachView::Edgemap);
        let head = crate::model_files::build_reach_head(
            &m.manifest,
            GoalModality::Edgemap,
            8,
            &Device::Cpu,
        )?;
        let net = head.net.clone();
        m.reach_heads_by_modality
            .insert(GoalModality::Edgemap, head);
        let d = &mut m.manifest.decoding;
        d.set_stop_source_for(GoalModality::Edgemap, StopSource::ReachHead);
        m.manifest.check()?;
        let goal = Goal::Edgemap(frame(7));
        let enc = &m.goal_encoders[&GoalModality::Edgemap].net;
        let goal_emb = enc.forward(&enc.prepare(&goal)?.unsqueeze(0)?)?;
        let view = frame(2);
        let pixels = frames_to_batch(std::slice::from_ref(&view), 64, &Device::Cpu)?;
        let edges = crate::goal::edgemap::edgemap_views(&pixels)?;
        let expect = |seen: &Tensor| -> Result<f32> {
            let f = |x: &Tensor| ReachFeatures::embeddings(x.clone());
            Ok(net
                .probabilities(&f(seen), &f(&goal_emb))?
                .to_vec1::<f32>()?[0])
        };
        let as_edges = expect(&enc.forward(&edges)?)?;
        let as_rgb = expect(&enc.forward(&pixels)?)?;
        let mut manifest = m.manifest.clone();
        let mut batch = BatchAgent::from_model(m, 1)?;
        batch.reset(0, &goal)?;
        let p = batch.step(&[view])?[0]
            .reach
            .expect("edgemap goals have a head");
        assert!((p - as_edges).abs() < 1e-6, "{p} vs {as_edges}");
        assert!(
            (p - as_rgb).abs() > 1e-6,
            "the head must not see the raw frame"
        );
        // Without the edgemap encoder the manifest is refused.
        manifest.goal_encoders.remove("edgemap");
        assert!(manifest.check().is_err());
        Ok(())
    }

    #[test]
    fn a_head_that_compares_maps_gets_the_goals_and_the_views_maps() -> Result<()> {
        // The third block's maps (the default) and the second's.
        for (block, dims) in [(None, [1, 128, 4, 4]), (Some(2), [1, 64, 8, 8])] {
            compares_maps_of_block(block, dims)?;
        }
        Ok(())
    }

    fn compares_maps_of_block(block: Option<usize>, dims: [usize; 4]) -> Result<()> {
        let mut m = model();
        m.manifest.reach_head = Some("reach_head.safetensors".into());
        m.manifest.reach_head_sees_maps.insert("image".into());
        if let Some(b) = block {
            m.manifest
                .reach_map_block_by_modality
                .insert("image".into(), b);
        }
        // The shared head compares maps, so every other goal needs a head of its own.
        assert!(m.manifest.check().is_err());
        for other in ["label", "sketch", "audio", "edgemap"] {
            m.manifest.goal_encoders.remove(other);
        }
        m.goal_encoders.retain(|k, _| *k == GoalModality::Image);
        m.manifest.check()?;
        let grid = m.manifest.reach_map_grid(GoalModality::Image).unwrap();
        assert_eq!(grid.cells, dims[2] * dims[3]);
        let head = crate::model_files::build_reach_head(
            &m.manifest,
            GoalModality::Image,
            4,
            &Device::Cpu,
        )?;
        assert!(head.net.sees_maps());
        let net = head.net.clone();
        m.reach_head = Some(head);
        m.manifest
            .decoding
            .set_stop_source_for(GoalModality::Image, StopSource::ReachHead);
        let goal = Goal::Image(frame(7));
        let enc = &m.goal_encoders[&GoalModality::Image].net;
        let prepared = enc.prepare(&goal)?.unsqueeze(0)?;
        let (goal_emb, goal_map) = enc.forward_with_map(&prepared, grid.block)?;
        let view = frame(2);
        let pixels = frames_to_batch(std::slice::from_ref(&view), 64, &Device::Cpu)?;
        let (view_emb, view_map) = enc.forward_with_map(&pixels, grid.block)?;
        assert_eq!(
            view_map.as_ref().map(|m| m.dims().to_vec()),
            Some(dims.to_vec())
        );
        let want = net.probabilities(
            &ReachFeatures {
                embedding: view_emb,
                map: view_map,
            },
            &ReachFeatures {
                embedding: goal_emb.clone(),
                map: goal_map,
            },
        )?;
        let want = want.to_vec1::<f32>()?[0];
        let mut batch = BatchAgent::from_model(m, 1)?;
        batch.reset(0, &goal)?;
        let p = batch.step(&[view])?[0]
            .reach
            .expect("image goals have a head");
        assert!((p - want).abs() < 1e-6, "{p} vs {want}");
        // Its goal map comes from the goal itself, not from a cached embedding.
        assert!(batch
            .reset_with_embedding(0, GoalModality::Image, goal_emb)
            .is_err());
        Ok(())
    }

    #[test]
    fn maps_are_compared_only_where_one_encoder_sees_goal_and_view() {
        let mut m = Manifest::reference(64);
        m.reach_head_by_modality
            .insert("label".into(), "reach_head_label.safetensors".into());
        m.reach_head_sees_maps.insert("label".into());
        let err = format!("{:#}", m.check().unwrap_err());
        assert!(err.contains("one encoder"), "{err}");
        m.reach_head_sees_maps.clear();
        m.reach_head_sees_maps.insert("edgemap".into());
        let err = format!("{:#}", m.check().unwrap_err());
        assert!(err.contains("no reach head serves edgemap"), "{err}");
        m.reach_head_by_modality
            .insert("edgemap".into(), "reach_head_edgemap.safetensors".into());
        m.reach_view_by_modality
            .insert("edgemap".into(), ReachView::Edgemap);
        m.check().unwrap();
        // A map block only for a head that compares maps, and only blocks 2–4.
        for (key, block, says) in [
            ("edgemap", 1, "block 2, 3 or 4"),
            ("edgemap", 5, "block 2, 3 or 4"),
            ("image", 2, "does not list image"),
        ] {
            let mut bad = m.clone();
            bad.reach_map_block_by_modality.insert(key.into(), block);
            let err = format!("{:#}", bad.check().unwrap_err());
            assert!(
                err.contains(says) && err.contains("reach_map_block_by_modality"),
                "{err}"
            );
        }
        m.reach_map_block_by_modality.insert("edgemap".into(), 2);
        m.check().unwrap();
        assert_eq!(
            m.reach_map_grid(GoalModality::Edgemap),
            Some(crate::nn::MapGrid {
                block: 2,
                cells: 64
            })
        );
    }

    #[test]
    fn each_goal_is_decoded_with_its_modalitys_stop_threshold() -> Result<()> {
        // Threshold 0 always STOPs; the default (none, greedy) of a fresh policy does not here.
        let mut m = model();
        m.manifest
            .decoding
            .set_stop_threshold_for(GoalModality::Image, Some(0.0));
        let mut batch = BatchAgent::from_model(m, 2)?;
        assert_eq!(
            batch.decoding().stop_threshold_for(GoalModality::Label),
            None
        );
        batch.reset(0, &Goal::Image(frame(3)))?;
        batch.reset(1, &Goal::Label("tv".into()))?;
        for t in 0..3 {
            let got = batch.step(&[frame(2 * t), frame(2 * t + 1)])?;
            assert_eq!(got[0].action, Action::Stop, "t {t}");
            let greedy = greedy_of(&got[1].probabilities);
            assert_eq!(got[1].action.id() as usize, greedy, "t {t}");
        }
        batch.set_stop_threshold(None);
        let got = batch.step(&[frame(7), frame(8)])?;
        let greedy = greedy_of(&got[0].probabilities);
        assert_eq!(got[0].action.id() as usize, greedy);
        Ok(())
    }

    #[test]
    fn batch_misuse_is_an_error() -> Result<()> {
        let mut batch = BatchAgent::from_model(model(), 2)?;
        assert!(BatchAgent::from_model(model(), 0).is_err());
        batch.reset(0, &Goal::Label("tv".into()))?;
        let err = batch.step(&[frame(1), frame(2)]).unwrap_err().to_string();
        assert!(err.contains("environment 1"), "{err}");
        assert!(batch
            .step(&[frame(1)])
            .unwrap_err()
            .to_string()
            .contains("got 1"));
        assert!(batch
            .reset(5, &Goal::Label("tv".into()))
            .unwrap_err()
            .to_string()
            .contains("5"));
        Ok(())
    }
}
