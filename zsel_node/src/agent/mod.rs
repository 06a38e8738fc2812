//! The plug & play agent (paper Eq. 4): a_t ~ π(f_O(o_t), f_G^M(g)). It composes the observation
//! encoder, one goal encoder per modality and the policy; the goal embedding is computed once
//! per `reset`, each `step` runs f_O and one GRU step. The same code serves the ROS node, bag
//! playback, evaluation and tests; `BatchAgent` steps many episodes at once.

mod batch;
mod escape;
mod goal_memory;
mod look_around;
mod selection;
mod visit_counts;
mod visit_features;

pub use batch::BatchAgent;
pub use escape::Escape;
pub use goal_memory::GoalMemory;
pub use look_around::{LookAround, LOOK_TURNS};
pub use selection::{
    approach_stop, head_action, homing_move, last_mile_moves, policy_stop_or, reach_in_a_row,
    select_action, HeadMoves, HeadState,
};
pub use visit_features::{step_and_append, view_unchanged, VisitFeatures, VISIT_FEATURES};

use crate::frame::Frame;
use crate::goal::{Goal, GoalEncoder};
use crate::model_files::Model;
use crate::nn::{Kernels, Policy, VisualEncoder, NUM_ACTIONS};
use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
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
    /// The reach head's probability that a STOP here succeeds (computed when some goal of the
    /// batch takes STOP from a head, for goals whose modality has one).
    pub reach: Option<f32>,
}

/// The runtime agent for one episode at a time (a `BatchAgent` of one).
pub struct Agent {
    inner: BatchAgent,
}

impl Agent {
    /// Composes an agent from its networks (greedy selection).
    pub fn new(
        observation: VisualEncoder,
        policy: Policy,
        goal_encoders: impl IntoIterator<Item = Box<dyn GoalEncoder>>,
    ) -> Result<Self> {
        Ok(Agent {
            inner: BatchAgent::new(observation, policy, goal_encoders, 1)?,
        })
    }

    /// An agent from every part of a loaded (or freshly initialised) model.
    pub fn from_model(model: Model) -> Result<Self> {
        Ok(Agent {
            inner: BatchAgent::from_model(model, 1)?,
        })
    }

    /// Loads a model directory (see `model_files`) into an agent.
    pub fn load(dir: &Path, kernels: Kernels) -> Result<Self> {
        let mut model = Model::load(dir, kernels, &Device::Cpu)
            .with_context(|| format!("loading agent from {}", dir.display()))?;
        model.freeze(kernels, &Device::Cpu)?;
        Agent::from_model(model)
    }

    /// Plugs in (or replaces) the encoder of its modality without touching the other parts;
    /// returns the one replaced. The current episode keeps its cached goal embedding.
    pub fn set_goal_encoder(
        &mut self,
        encoder: Box<dyn GoalEncoder>,
    ) -> Option<Box<dyn GoalEncoder>> {
        self.inner.set_goal_encoder(encoder)
    }

    /// The modalities this agent can take goals in, sorted by name.
    pub fn modalities(&self) -> Vec<GoalModality> {
        self.inner.modalities()
    }

    /// Switches between greedy and seeded sampling (takes effect on the next step).
    pub fn set_selection(&mut self, selection: ActionSelection) {
        self.inner.set_selection(selection)
    }

    /// The current selection.
    pub fn selection(&self) -> ActionSelection {
        self.inner.selection()
    }

    /// STOP only when its probability reaches `threshold` (None: plain greedy / sampling);
    /// `from_model` and `load` take it from the manifest's `decoding`.
    pub fn set_stop_threshold(&mut self, threshold: Option<f32>) {
        self.inner.set_stop_threshold(threshold)
    }

    /// Decodes with `decoding`'s per-modality STOP thresholds (an error if it takes STOP from
    /// a reach head the agent lacks).
    pub fn set_decoding(&mut self, decoding: crate::model_files::Decoding) -> Result<()> {
        self.inner.set_decoding(decoding)
    }

    /// The model resolution frames are resized to.
    pub fn resolution(&self) -> usize {
        self.inner.resolution()
    }

    /// Starts an episode towards `goal`: encodes it once with its modality's encoder and clears
    /// the recurrent state. On error the previous episode is left as it was.
    pub fn reset(&mut self, goal: &Goal) -> Result<()> {
        self.inner.reset(0, goal)
    }

    /// Starts an episode from a precomputed goal embedding [1, E] or [E] (e.g. cached).
    pub fn reset_with_embedding(
        &mut self,
        modality: GoalModality,
        embedding: Tensor,
    ) -> Result<()> {
        self.inner.reset_with_embedding(0, modality, embedding)
    }

    /// The modality of the current goal, if an episode is running.
    pub fn goal_modality(&self) -> Option<GoalModality> {
        self.inner.goal_modality(0)
    }

    /// The cached goal embedding [1, E] of the current episode.
    pub fn goal_embedding(&self) -> Option<&Tensor> {
        self.inner.goal_embedding(0)
    }

    /// Steps taken in the current episode.
    pub fn episode_steps(&self) -> u64 {
        self.inner.episode_steps(0)
    }

    /// One decision: frame → f_O → GRU step → action, probabilities and value. On error the
    /// episode state is unchanged.
    pub fn step(&mut self, frame: &Frame) -> Result<AgentStep> {
        Ok(self.inner.step(std::slice::from_ref(frame))?.remove(0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::PixelEncoding;
    use crate::goal::AudioClip;
    use crate::model_files::Manifest;
    use crate::nn::SplitMix64;
    use candle_core::DType;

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
}
