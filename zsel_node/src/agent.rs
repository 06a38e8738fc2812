//! The plug & play agent (paper Eq. 4): a_t ~ π(f_O(o_t), f_G^M(g)). It composes the observation
//! encoder, one goal encoder per modality and the policy; the goal embedding is computed once
//! per `reset`, each `step` runs f_O and one GRU step. The same code serves the ROS node, bag
//! playback, evaluation and tests.

use crate::frame::Frame;
use crate::goal::{Goal, GoalEncoder};
use crate::model_files::Model;
use crate::nn::categorical::probabilities;
use crate::nn::{Kernels, Policy, SplitMix64, VisualEncoder, NUM_ACTIONS};
use anyhow::{bail, Context, Result};
use candle_core::{DType, Device, Tensor};
use std::collections::HashMap;
use std::path::Path;
use zsel_msgs::{Action, GoalModality};

/// How an action is chosen from the policy's distribution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActionSelection {
    /// The most probable action (ties → lowest id).
    Greedy,
    /// A draw from the distribution, reproducible from the seed.
    Sample {
        /// Seed of the sampler (re-seeded whenever the selection is set).
        seed: u64,
    },
}

/// What one step decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentStep {
    /// The chosen action.
    pub action: Action,
    /// The policy's probabilities in `Action::ALL` order.
    pub probabilities: [f32; NUM_ACTIONS],
    /// The critic's value estimate.
    pub value: f32,
}

/// The current episode: its goal embedding and recurrent state.
struct Episode {
    modality: GoalModality,
    goal: Tensor,
    hidden: Tensor,
    prev_action: Option<Action>,
    steps: u64,
}

/// The runtime agent.
pub struct Agent {
    observation: VisualEncoder,
    policy: Policy,
    goal_encoders: HashMap<GoalModality, Box<dyn GoalEncoder>>,
    episode: Option<Episode>,
    selection: ActionSelection,
    rng: SplitMix64,
    device: Device,
}

impl Agent {
    /// Composes an agent from its networks (greedy selection).
    pub fn new(
        observation: VisualEncoder,
        policy: Policy,
        goal_encoders: impl IntoIterator<Item = Box<dyn GoalEncoder>>,
    ) -> Result<Self> {
        if observation.embedding_size() != policy.config().embedding_size {
            bail!(
                "observation encoder gives {} features but the policy expects {}",
                observation.embedding_size(),
                policy.config().embedding_size
            )
        }
        let goal_encoders = goal_encoders
            .into_iter()
            .map(|e| (e.modality(), e))
            .collect();
        Ok(Agent {
            observation,
            policy,
            goal_encoders,
            episode: None,
            selection: ActionSelection::Greedy,
            rng: SplitMix64::new(0),
            device: Device::Cpu,
        })
    }

    /// An agent from every part of a loaded (or freshly initialised) model.
    pub fn from_model(model: Model) -> Result<Self> {
        let encoders = model.goal_encoders.into_values().map(|p| p.net);
        Agent::new(model.observation.net, model.policy.net, encoders)
    }

    /// Loads a model directory (see `model_files`) into an agent.
    pub fn load(dir: &Path, kernels: Kernels) -> Result<Self> {
        let model = Model::load(dir, kernels, &Device::Cpu)
            .with_context(|| format!("loading agent from {}", dir.display()))?;
        Agent::from_model(model)
    }

    /// Plugs in (or replaces) the encoder of its modality without touching the other parts;
    /// returns the one replaced. The current episode keeps its cached goal embedding.
    pub fn set_goal_encoder(
        &mut self,
        encoder: Box<dyn GoalEncoder>,
    ) -> Option<Box<dyn GoalEncoder>> {
        self.goal_encoders.insert(encoder.modality(), encoder)
    }

    /// The modalities this agent can take goals in.
    pub fn modalities(&self) -> Vec<GoalModality> {
        let mut m: Vec<_> = self.goal_encoders.keys().copied().collect();
        m.sort_by_key(|m| m.name());
        m
    }

    /// Switches between greedy and seeded sampling (takes effect on the next step).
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

    /// The model resolution frames are resized to.
    pub fn resolution(&self) -> usize {
        self.observation.backbone().config().resolution
    }

    /// Starts an episode towards `goal`: encodes it once with its modality's encoder and clears
    /// the recurrent state. On error the previous episode is left as it was.
    pub fn reset(&mut self, goal: &Goal) -> Result<()> {
        let modality = goal.modality();
        let Some(encoder) = self.goal_encoders.get(&modality) else {
            bail!(
                "this agent has no {modality} goal encoder (it has: {:?})",
                self.modalities()
            )
        };
        let embedding = encoder
            .encode(goal)
            .with_context(|| format!("encoding the {modality} goal"))?;
        self.reset_with_embedding(modality, embedding)
    }

    /// Starts an episode from a precomputed goal embedding [1, E] or [E] (e.g. cached).
    pub fn reset_with_embedding(
        &mut self,
        modality: GoalModality,
        embedding: Tensor,
    ) -> Result<()> {
        let e = self.policy.config().embedding_size;
        let goal = match embedding.dims() {
            [n] if *n == e => embedding.unsqueeze(0)?,
            [1, n] if *n == e => embedding,
            d => bail!("goal embedding must be [1, {e}], got {d:?}"),
        };
        let values = goal.flatten_all()?.to_vec1::<f32>()?;
        if values.iter().any(|v| !v.is_finite()) {
            bail!("goal embedding holds non-finite values")
        }
        let hidden = self.policy.zero_state(1, &self.device)?;
        self.episode = Some(Episode {
            modality,
            goal: goal.detach(),
            hidden,
            prev_action: None,
            steps: 0,
        });
        Ok(())
    }

    /// The modality of the current goal, if an episode is running.
    pub fn goal_modality(&self) -> Option<GoalModality> {
        self.episode.as_ref().map(|e| e.modality)
    }

    /// The cached goal embedding [1, E] of the current episode.
    pub fn goal_embedding(&self) -> Option<&Tensor> {
        self.episode.as_ref().map(|e| &e.goal)
    }

    /// Steps taken in the current episode.
    pub fn episode_steps(&self) -> u64 {
        self.episode.as_ref().map_or(0, |e| e.steps)
    }

    /// One decision: frame → f_O → GRU step → action, probabilities and value. On error the
    /// episode state is unchanged.
    pub fn step(&mut self, frame: &Frame) -> Result<AgentStep> {
        let Some(episode) = self.episode.as_ref() else {
            bail!("step called before reset(goal)")
        };
        let r = self.resolution();
        let pixels = frame.to_tensor(r, &self.device)?.unsqueeze(0)?;
        let obs = self.observation.forward(&pixels)?;
        let (prev, mask) = match episode.prev_action {
            Some(a) => (a.id() as u32, 1f32),
            None => (0, 0f32),
        };
        let out = self.policy.forward_step(
            &obs,
            &episode.goal,
            &Tensor::new(&[prev], &self.device)?,
            &Tensor::new(&[mask], &self.device)?,
            &episode.hidden,
        )?;
        let probs_vec = probabilities(&out.logits)?
            .squeeze(0)?
            .to_dtype(DType::F32)?
            .to_vec1::<f32>()?;
        let value = out.values.to_vec1::<f32>()?[0];
        if probs_vec.iter().any(|p| !p.is_finite()) || !value.is_finite() {
            bail!("the policy produced non-finite outputs (probabilities {probs_vec:?}, value {value})")
        }
        let mut probabilities = [0f32; NUM_ACTIONS];
        probabilities.copy_from_slice(&probs_vec);
        let id = match self.selection {
            ActionSelection::Greedy => argmax(&probabilities),
            ActionSelection::Sample { .. } => sample(&probabilities, self.rng.next_f64() as f32),
        };
        let action = Action::from_id(id as u8).expect("policy has exactly one output per action");
        let episode = self.episode.as_mut().expect("checked above");
        episode.hidden = out.hidden;
        episode.prev_action = Some(action);
        episode.steps += 1;
        Ok(AgentStep {
            action,
            probabilities,
            value,
        })
    }
}

fn argmax(p: &[f32]) -> usize {
    (0..p.len()).fold(0, |best, i| if p[i] > p[best] { i } else { best })
}

/// Inverse-CDF draw with `u` in [0, 1).
fn sample(p: &[f32], u: f32) -> usize {
    let total: f32 = p.iter().sum();
    let mut acc = 0.0;
    for (i, &pi) in p.iter().enumerate() {
        acc += pi / total;
        if u < acc {
            return i;
        }
    }
    p.len() - 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::PixelEncoding;
    use crate::goal::AudioClip;
    use crate::model_files::Manifest;

    fn agent() -> Agent {
        let model = Model::init(Manifest::reference(64), 21, Kernels::Stock, &Device::Cpu).unwrap();
        Agent::from_model(model).unwrap()
    }

    fn rgb_frame(w: u32, h: u32, seed: u64) -> (Vec<u8>, Frame<'static>) {
        let mut rng = SplitMix64::new(seed);
        let rgb: Vec<u8> = (0..w * h * 3)
            .map(|_| (rng.next_u64() % 256) as u8)
            .collect();
        (
            rgb.clone(),
            Frame::packed(w, h, PixelEncoding::Rgb8, rgb).unwrap(),
        )
    }

    #[test]
    fn bgr8_and_rgb8_of_the_same_scene_give_the_same_step() -> Result<()> {
        let (rgb, frame) = rgb_frame(96, 80, 4);
        let bgr: Vec<u8> = rgb.chunks(3).flat_map(|p| [p[2], p[1], p[0]]).collect();
        let bgr = Frame::packed(96, 80, PixelEncoding::Bgr8, bgr)?;
        let mut a = agent();
        let mut b = agent();
        a.reset(&Goal::Label("chair".into()))?;
        b.reset(&Goal::Label("chair".into()))?;
        for _ in 0..3 {
            let sa = a.step(&frame)?;
            let sb = b.step(&bgr)?;
            assert_eq!(sa, sb);
            assert!((sa.probabilities.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        Ok(())
    }

    #[test]
    fn reset_clears_the_recurrent_state_and_modalities_switch() -> Result<()> {
        let (_, frame) = rgb_frame(64, 64, 1);
        let mut a = agent();
        a.reset(&Goal::Image(frame.clone()))?;
        let first = a.step(&frame)?;
        let second = a.step(&frame)?;
        assert_ne!(
            first.value, second.value,
            "the GRU state carries over within an episode"
        );
        a.reset(&Goal::Image(frame.clone()))?;
        assert_eq!(a.step(&frame)?, first);
        // Switch modality at run time: same agent, another encoder.
        a.reset(&Goal::Audio(AudioClip {
            samples: (0..4000).map(|i| (i as f32 * 0.1).sin()).collect(),
            sample_rate: 16_000,
        }))?;
        assert_eq!(a.goal_modality(), Some(GoalModality::Audio));
        a.step(&frame)?;
        assert_eq!(a.episode_steps(), 1);
        Ok(())
    }

    #[test]
    fn sampling_is_reproducible_from_the_seed() -> Result<()> {
        let (_, frame) = rgb_frame(64, 64, 2);
        let run = |seed| -> Result<Vec<Action>> {
            let mut a = agent();
            a.set_selection(ActionSelection::Sample { seed });
            a.reset(&Goal::Label("tv".into()))?;
            (0..20).map(|_| Ok(a.step(&frame)?.action)).collect()
        };
        assert_eq!(run(5)?, run(5)?);
        // With a near-uniform untrained policy, two seeds disagree somewhere in 20 draws.
        assert_ne!(run(5)?, run(6)?);
        Ok(())
    }

    #[test]
    fn a_saved_and_loaded_model_acts_identically() -> Result<()> {
        let dir = std::env::temp_dir().join(format!("zsel_agent_roundtrip_{}", std::process::id()));
        let model = Model::init(Manifest::reference(64), 8, Kernels::Stock, &Device::Cpu)?;
        model.save(&dir)?;
        let mut a = Agent::from_model(model)?;
        let mut b = Agent::load(&dir, Kernels::Stock)?;
        let (_, frame) = rgb_frame(64, 64, 7);
        for goal in [Goal::Image(frame.clone()), Goal::Label("sofa".into())] {
            a.reset(&goal)?;
            b.reset(&goal)?;
            for _ in 0..3 {
                assert_eq!(a.step(&frame)?, b.step(&frame)?);
            }
        }
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn swapping_one_goal_encoder_keeps_the_rest() -> Result<()> {
        let mut a = agent();
        let other = Model::init(Manifest::reference(64), 99, Kernels::Stock, &Device::Cpu)?;
        a.reset(&Goal::Label("bed".into()))?;
        let before = a.goal_embedding().unwrap().to_vec2::<f32>()?;
        let mut encoders = other.goal_encoders;
        let replaced = a.set_goal_encoder(encoders.remove(&GoalModality::Label).unwrap().net);
        assert!(replaced.is_some());
        a.reset(&Goal::Label("bed".into()))?;
        assert_ne!(a.goal_embedding().unwrap().to_vec2::<f32>()?, before);
        Ok(())
    }

    #[test]
    fn bad_inputs_are_errors_and_keep_the_episode() -> Result<()> {
        let (_, frame) = rgb_frame(64, 64, 3);
        let mut a = agent();
        assert!(a.step(&frame).unwrap_err().to_string().contains("reset"));
        a.reset(&Goal::Label("kitchen".into()))?;
        let err = format!(
            "{:#}",
            a.reset(&Goal::Label("spaceship".into())).unwrap_err()
        );
        assert!(
            err.contains("spaceship") && err.contains("dining room"),
            "{err}"
        );
        let err = format!(
            "{:#}",
            a.reset(&Goal::Audio(AudioClip {
                samples: vec![f32::NAN; 1000],
                sample_rate: 16_000
            }))
            .unwrap_err()
        );
        assert!(err.contains("NaN"), "{err}");
        let err = format!(
            "{:#}",
            a.reset(&Goal::Audio(AudioClip {
                samples: vec![0.0; 1000],
                sample_rate: 0
            }))
            .unwrap_err()
        );
        assert!(err.contains("0 Hz"), "{err}");
        assert_eq!(
            a.goal_modality(),
            Some(GoalModality::Label),
            "failed resets keep the episode"
        );
        assert!(a
            .reset_with_embedding(
                GoalModality::Label,
                Tensor::zeros(64, DType::F32, &Device::Cpu)?
            )
            .is_err());
        a.step(&frame)?;
        Ok(())
    }

    #[test]
    fn the_agent_can_move_to_another_thread() {
        fn assert_send<T: Send + 'static>() {}
        assert_send::<Agent>();
    }

    #[test]
    fn sample_and_argmax_follow_the_distribution() {
        let p = [0.1, 0.6, 0.2, 0.1];
        assert_eq!(argmax(&p), 1);
        assert_eq!(sample(&p, 0.05), 0);
        assert_eq!(sample(&p, 0.65), 1);
        assert_eq!(sample(&p, 0.75), 2);
        assert_eq!(sample(&p, 0.999), 3);
    }
}
