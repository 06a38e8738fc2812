//! The training recipe, read from a YAML file (params/train/*.yaml): one section per stage.
//! Unknown fields are errors, so a typo never silently falls back to a default.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use zsel_msgs::GoalModality;
use zsel_sim_bridge::metrics::SUCCESS_DISTANCE;

/// The whole recipe.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Master seed; every stage derives its own streams from it.
    pub seed: u64,
    /// Square input resolution of the image encoders (the manifest records it).
    pub resolution: usize,
    /// ResNet9 base width (32 is the reference).
    #[serde(default = "default_base_planes")]
    pub base_planes: usize,
    /// Policy input carries the goal-match features (unit obs ⊙ unit goal); see PolicyConfig.
    #[serde(default)]
    pub policy_goal_match: bool,
    /// Policy input carries the visit features (`zsel_node::agent::VisitFeatures`); a run whose
    /// policy lacks them gets them with zero weights, so it starts acting as before.
    #[serde(default)]
    pub policy_visit_features: bool,
    /// Training scenes (never the test split).
    pub train_scenes: SceneSet,
    /// Offline encoder pretraining on rendered views.
    pub pretrain: PretrainConfig,
    /// Imitation-learning warm start of the policy from the oracle follower.
    pub imitation: ImitationConfig,
    /// PPO fine-tuning of the policy over frozen embeddings.
    pub ppo: PpoConfig,
    /// Goal-encoder distillation (paper Eq. 3).
    pub distill: DistillConfig,
}

fn default_beta_decay() -> f32 {
    0.5
}

fn default_base_planes() -> usize {
    32
}

/// A set of scenes: a named split, optionally narrowed to a count, or an explicit seed range.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneSet {
    /// `train`, `val` or `test`.
    #[serde(default)]
    pub split: Option<String>,
    /// Use only the first `count` scenes of the split.
    #[serde(default)]
    pub count: Option<usize>,
    /// Explicit scene seeds `[first, last)` instead of a split.
    #[serde(default)]
    pub seeds: Option<[u64; 2]>,
}

/// Stage 1: encoder pretraining.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainConfig {
    /// Navigable places sampled per scene for the view dataset.
    pub places_per_scene: usize,
    /// Optimiser steps.
    pub steps: u64,
    /// Pairs per batch (each pair = 2 views).
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Temperature of the view-matching InfoNCE loss.
    pub temperature: f32,
    /// Positive pairs: the second view is within this distance (m) ...
    pub positive_radius_m: f32,
    /// ... and this heading difference (degrees) of the first.
    pub positive_heading_deg: f32,
    /// Weights of the semantic losses (visible categories, room type) next to view matching.
    pub semantic_weight: f32,
    /// Seconds between checkpoints.
    pub checkpoint_every_s: f64,
}

/// Stage 2: behaviour cloning with DAgger rounds.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImitationConfig {
    /// Parallel environments for data collection.
    pub num_envs: usize,
    /// Env steps collected per DAgger round.
    pub steps_per_round: u64,
    /// DAgger rounds; round 0 follows the oracle, later rounds the learner with oracle labels.
    pub rounds: usize,
    /// Probability of executing the oracle's action in round 1 (then × `beta_decay` per round).
    pub beta: f32,
    /// Factor on β per round after the first (0.5 halves it; 1 keeps the oracle in the loop).
    #[serde(default = "default_beta_decay")]
    pub beta_decay: f32,
    /// Training epochs over the aggregated data per round.
    pub epochs_per_round: usize,
    /// Sequence length of BPTT chunks.
    pub seq_len: usize,
    /// Sequences per batch.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Weight of the critic's regression to the returns (small: a large value loss through the
    /// shared GRU drowns the imitation signal).
    pub value_loss_coef: f32,
    /// Keep at most this many steps of aggregated data (oldest dropped first).
    pub max_buffer_steps: usize,
    /// Seconds between checkpoints.
    pub checkpoint_every_s: f64,
    /// Adam learning rate of f_O trained through the policy's sequences; 0 keeps f_O frozen.
    #[serde(default)]
    pub observation_encoder_lr: f64,
    /// Fraction of each minibatch's steps whose gradient reaches f_O (bounds time and memory).
    #[serde(default = "default_encoder_grad_fraction")]
    pub encoder_grad_fraction: f32,
    /// Relative Gaussian noise on the goal embeddings the policy is trained on (0: none), so it
    /// tolerates the distilled encoders' error (see `goal_noise`).
    #[serde(default)]
    pub goal_noise: f32,
}

fn default_encoder_grad_fraction() -> f32 {
    0.25
}

/// Stage 3: PPO (official ZER values in params/train/zsel-default.yaml).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpoConfig {
    /// Parallel environments (a multiple of `num_mini_batch`).
    pub num_envs: usize,
    /// Rollout length.
    pub num_steps: usize,
    /// Epochs per update.
    pub ppo_epoch: usize,
    /// Recurrent minibatches per epoch, split by environment.
    pub num_mini_batch: usize,
    /// Clip range.
    pub clip: f32,
    /// Value loss weight.
    pub value_loss_coef: f32,
    /// Entropy bonus weight.
    pub entropy_coef: f32,
    /// Adam learning rate.
    pub lr: f64,
    /// Adam epsilon.
    pub eps: f64,
    /// Gradient-norm clip.
    pub max_grad_norm: f32,
    /// Discount.
    pub gamma: f32,
    /// GAE lambda.
    pub lambda: f32,
    /// Total env steps of the stage.
    pub total_env_steps: u64,
    /// Episodes in the moving window for reward / success / SPL.
    pub reward_window: usize,
    /// Seconds between checkpoints.
    pub checkpoint_every_s: f64,
    /// Leave STOP to the reach head: the policy's STOP is masked out (in the rollouts and the
    /// update), and the environment ends an episode for the agent, as a STOP, once it stands
    /// within the success distance facing the goal view (where the image reach head fires).
    /// The policy then learns the walking only.
    #[serde(default)]
    pub stop_from_reach: bool,
    /// With `stop_from_reach`: the policy's own STOP is not masked, so besides the
    /// environment's STOP at the goal view the policy may STOP wherever it judges it has
    /// arrived (a success within the success distance, at any heading). At run time the
    /// reach head fires at the goal view only, and most first arrivals face away from it
    /// (runs/README.md, sessions 20–22): this teaches the policy's STOP the rest.
    #[serde(default)]
    pub policy_stop: bool,
    /// Where the policy's STOP is not masked: a STOP where no STOP succeeds costs this much
    /// reward and the episode goes on (at most `sim_envs::WRONG_STOPS_PER_EPISODE` times),
    /// instead of ending it (None: it ends it). A wrong STOP that ends the episode teaches
    /// the policy that STOP is to be avoided before it has learnt where it pays, and its STOP
    /// probability falls to ~0 within 1M steps (runs/README.md, session 23); charged and
    /// survived, STOP goes on being tried.
    #[serde(default)]
    pub wrong_stop_penalty: Option<f32>,
    /// Reward added the first time an episode stands in each 0.5 m floor cell (0: none, the
    /// official view reward alone). The view reward pays for getting nearer the goal and the
    /// slack penalty is all that turning on the spot costs, so a policy that cannot see the
    /// goal learns to turn in place; paying for new ground asks it to search instead.
    #[serde(default)]
    pub coverage_bonus: f32,
    /// Reward added at a successful episode's end, times its SPL (0: none). The view reward
    /// pays the same for a success reached straight or after a long detour of the same number
    /// of steps; SPL counts metres walked, not turns, so this asks the policy to look (turn)
    /// more and walk less.
    #[serde(default)]
    pub success_spl_bonus: f32,
    /// Reward taken off per metre walked (0: none). The slack penalty charges a turn as much
    /// as a step forward, and the coverage bonus pays for walking onto new ground, while SPL
    /// charges the metres only: this makes a look around cheaper than a walk around.
    #[serde(default)]
    pub path_cost: f32,
    /// With `stop_from_reach`: the environment STOPs only within this geodesic distance (m) of
    /// the goal position (None: the success distance). The image head fires where the view
    /// is nearly the goal view's; at the edge of the success region, even facing the goal
    /// view, it hardly does, so a policy taught to walk just inside the region walks on past
    /// the goal at evaluation (runs/README.md, session 20).
    #[serde(default)]
    pub view_stop_radius_m: Option<f32>,
    /// … and only facing the goal view within this angle (°; None: 30, the head's positives).
    #[serde(default)]
    pub view_stop_heading_deg: Option<f32>,
}

impl PpoConfig {
    /// Whether the rollouts and the update mask the policy's STOP out: where the environment
    /// STOPs for it, unless `policy_stop` keeps the policy's own as well.
    pub fn stop_masked(&self) -> bool {
        self.stop_from_reach && !self.policy_stop
    }
}

/// Stage 4: goal-encoder distillation.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistillConfig {
    /// Views sampled per training scene.
    pub views_per_scene: usize,
    /// Optimiser steps for the label MLP.
    pub label_steps: u64,
    /// Optimiser steps for each ResNet9 encoder (sketch, audio, edgemap).
    pub image_steps: u64,
    /// Modality name → its own step count, overriding `label_steps` / `image_steps` (a
    /// resumed distillation continues to the new count).
    #[serde(default)]
    pub steps_by_modality: std::collections::BTreeMap<String, u64>,
    /// Modality name → what its goals are pulled towards (default `views`: f_G^I of views
    /// they describe, Eq. 3; `label_prototypes`: f_G^L of their category, for sketch and audio).
    #[serde(default)]
    pub targets_by_modality: std::collections::BTreeMap<String, DistillTarget>,
    /// Batch size.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Adam learning rate of the ResNet9 students (sketch, audio, edgemap).
    pub image_lr: f64,
    /// Negatives are penalised only above this cosine (Eq. 3 uses 0; with non-negative
    /// embeddings, 0 lets a ResNet student collapse to all-zero outputs).
    pub negative_margin: f32,
    /// Negatives per positive.
    pub negatives_per_positive: usize,
    /// A category counts as visible when it covers at least this fraction of the view.
    pub min_visible_fraction: f32,
    /// Seconds between checkpoints.
    pub checkpoint_every_s: f64,
}

/// What a distilled goal is pulled towards.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistillTarget {
    /// f_G^I of a view the goal describes (paper Eq. 3).
    #[default]
    Views,
    /// f_G^L of the goal's category (`prototype_pairs`).
    LabelPrototypes,
}

impl DistillConfig {
    /// What `modality`'s goals are pulled towards.
    pub fn target_for(&self, modality: GoalModality) -> DistillTarget {
        self.targets_by_modality
            .get(modality.name())
            .copied()
            .unwrap_or_default()
    }

    /// Optimiser steps of `modality`'s student.
    pub fn steps_for(&self, modality: GoalModality) -> u64 {
        match self.steps_by_modality.get(modality.name()) {
            Some(&steps) => steps,
            None if modality == GoalModality::Label => self.label_steps,
            None => self.image_steps,
        }
    }
}

impl TrainConfig {
    /// Reads and checks a recipe file; errors name the file (and serde's line and field).
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading recipe {}", path.display()))?;
        let cfg: TrainConfig =
            serde_yaml::from_str(&text).with_context(|| format!("recipe {}", path.display()))?;
        cfg.validate()
            .with_context(|| format!("recipe {}", path.display()))?;
        Ok(cfg)
    }

    /// Checks values that serde cannot: ranges and divisibility.
    pub fn validate(&self) -> Result<()> {
        if self.resolution < 32 || !self.resolution.is_multiple_of(16) {
            bail!(
                "resolution: {} must be a multiple of 16 and at least 32",
                self.resolution
            );
        }
        self.train_scenes.validate("train_scenes")?;
        if self.train_scenes.split.as_deref() == Some("test") {
            bail!("train_scenes.split: training on the test split is not allowed");
        }
        let p = &self.ppo;
        if !(p.coverage_bonus.is_finite() && (0.0..=1.0).contains(&p.coverage_bonus)) {
            bail!(
                "ppo.coverage_bonus ({}) must lie in [0, 1] (reward per new 0.5 m cell)",
                p.coverage_bonus
            );
        }
        if !(p.success_spl_bonus.is_finite() && (0.0..=100.0).contains(&p.success_spl_bonus)) {
            bail!(
                "ppo.success_spl_bonus ({}) must lie in [0, 100] (reward times a success's SPL)",
                p.success_spl_bonus
            );
        }
        if !(p.path_cost.is_finite() && (0.0..=1.0).contains(&p.path_cost)) {
            bail!(
                "ppo.path_cost ({}) must lie in [0, 1] (reward taken off per metre walked)",
                p.path_cost
            );
        }
        if let Some(r) = p.view_stop_radius_m {
            if !(r.is_finite() && r > 0.0 && r <= SUCCESS_DISTANCE) {
                bail!(
                    "ppo.view_stop_radius_m ({r}) must lie in (0, {SUCCESS_DISTANCE}] m (inside the success region)"
                );
            }
        }
        if let Some(h) = p.view_stop_heading_deg {
            if !(h.is_finite() && h > 0.0 && h <= 180.0) {
                bail!("ppo.view_stop_heading_deg ({h}) must lie in (0, 180] degrees");
            }
        }
        if (p.view_stop_radius_m.is_some() || p.view_stop_heading_deg.is_some())
            && !p.stop_from_reach
        {
            bail!("ppo.view_stop_radius_m and ppo.view_stop_heading_deg need ppo.stop_from_reach: true");
        }
        if let Some(w) = p.wrong_stop_penalty {
            if !(w.is_finite() && (0.0..=100.0).contains(&w)) {
                bail!("ppo.wrong_stop_penalty ({w}) must lie in [0, 100] (reward per wrong STOP)");
            }
            if p.stop_masked() {
                bail!("ppo.wrong_stop_penalty needs the policy's STOP unmasked (ppo.stop_from_reach: false, or ppo.policy_stop: true)");
            }
        }
        if p.policy_stop && !p.stop_from_reach {
            bail!("ppo.policy_stop needs ppo.stop_from_reach: true (without it the policy's STOP is the only STOP already)");
        }
        if p.num_mini_batch == 0 || !p.num_envs.is_multiple_of(p.num_mini_batch) {
            bail!(
                "ppo.num_envs ({}) must be a multiple of ppo.num_mini_batch ({})",
                p.num_envs,
                p.num_mini_batch
            );
        }
        if p.num_steps == 0 || p.ppo_epoch == 0 {
            bail!("ppo.num_steps and ppo.ppo_epoch must be positive");
        }
        if !(0.0..=1.0).contains(&p.gamma) || !(0.0..=1.0).contains(&p.lambda) {
            bail!(
                "ppo.gamma ({}) and ppo.lambda ({}) must lie in [0, 1]",
                p.gamma,
                p.lambda
            );
        }
        let i = &self.imitation;
        if i.num_envs == 0 || i.seq_len == 0 || i.batch == 0 {
            bail!("imitation.num_envs, seq_len and batch must be positive");
        }
        if !(0.0..=1.0).contains(&i.beta) {
            bail!("imitation.beta ({}) must lie in [0, 1]", i.beta);
        }
        if !(0.0..=1.0).contains(&i.beta_decay) {
            bail!("imitation.beta_decay ({}) must lie in [0, 1]", i.beta_decay);
        }
        if !(0.0..=10.0).contains(&i.goal_noise) {
            bail!(
                "imitation.goal_noise ({}) must lie in [0, 10] (relative to the goal's norm)",
                i.goal_noise
            );
        }
        if self.pretrain.batch < 2 {
            bail!(
                "pretrain.batch ({}) must be at least 2 (InfoNCE needs negatives)",
                self.pretrain.batch
            );
        }
        for m in self.distill.steps_by_modality.keys() {
            let modality = GoalModality::parse(m)
                .with_context(|| format!("distill.steps_by_modality key {m:?}"))?;
            if modality == GoalModality::Image {
                bail!("distill.steps_by_modality: image is the distillation target, not a student");
            }
        }
        for (m, t) in &self.distill.targets_by_modality {
            let modality = GoalModality::parse(m)
                .with_context(|| format!("distill.targets_by_modality key {m:?}"))?;
            if *t == DistillTarget::LabelPrototypes
                && !matches!(modality, GoalModality::Sketch | GoalModality::Audio)
            {
                bail!("distill.targets_by_modality.{m}: label_prototypes is for sketch and audio goals");
            }
        }
        if self.distill.batch == 0 {
            bail!("distill.batch must be positive");
        }
        Ok(())
    }
}

impl SceneSet {
    /// Checks that exactly one of `split` / `seeds` is given.
    pub fn validate(&self, field: &str) -> Result<()> {
        match (&self.split, &self.seeds) {
            (Some(s), None) => {
                if !["train", "val", "test"].contains(&s.as_str()) {
                    bail!("{field}.split: unknown split {s:?}; known: train, val, test");
                }
            }
            (None, Some([a, b])) => {
                if a >= b {
                    bail!("{field}.seeds: empty range [{a}, {b})");
                }
            }
            _ => bail!("{field}: give exactly one of split or seeds"),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recipe() -> String {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../params/train/zsel-default.yaml"
        ))
        .unwrap()
    }

    #[test]
    fn shipped_recipe_parses_and_validates() {
        let cfg: TrainConfig = serde_yaml::from_str(&recipe()).unwrap();
        cfg.validate().unwrap();
        // The official ZER PPO values.
        assert_eq!(
            (cfg.ppo.num_steps, cfg.ppo.ppo_epoch, cfg.ppo.num_mini_batch),
            (128, 2, 2)
        );
        assert_eq!(
            (cfg.ppo.clip, cfg.ppo.entropy_coef, cfg.ppo.max_grad_norm),
            (0.2, 0.01, 0.2)
        );
    }

    #[test]
    fn every_recipe_under_params_train_loads_and_validates() {
        let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../params/train"));
        let mut n = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "yaml") {
                TrainConfig::load(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
                n += 1;
            }
        }
        assert!(n >= 2, "{n} recipes");
    }

    #[test]
    fn per_modality_distillation_overrides_apply_and_are_checked() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../params/train/zsel-distill-session8.yaml"
        );
        let cfg = TrainConfig::load(Path::new(path)).unwrap();
        let d = &cfg.distill;
        assert_eq!(d.steps_for(GoalModality::Edgemap), 6000);
        assert_eq!(d.steps_for(GoalModality::Sketch), 3000);
        assert_eq!(d.steps_for(GoalModality::Audio), d.image_steps);
        assert_eq!(d.steps_for(GoalModality::Label), d.label_steps);
        assert_eq!(
            d.target_for(GoalModality::Sketch),
            DistillTarget::LabelPrototypes
        );
        assert_eq!(d.target_for(GoalModality::Edgemap), DistillTarget::Views);
        let defaults: TrainConfig = serde_yaml::from_str(&recipe()).unwrap();
        assert!(defaults.distill.steps_by_modality.is_empty());
        let mut bad = cfg.clone();
        bad.distill.steps_by_modality.insert("smell".into(), 5);
        assert!(format!("{:#}", bad.validate().unwrap_err()).contains("smell"));
        let mut bad = cfg.clone();
        bad.distill
            .targets_by_modality
            .insert("edgemap".into(), DistillTarget::LabelPrototypes);
        assert!(format!("{:#}", bad.validate().unwrap_err()).contains("edgemap"));
    }

    #[test]
    fn typos_and_bad_values_are_errors() {
        let bad = recipe().replace("num_mini_batch:", "num_mini_batches:");
        let err = serde_yaml::from_str::<TrainConfig>(&bad)
            .unwrap_err()
            .to_string();
        assert!(err.contains("num_mini_batches"), "{err}");
        let mut cfg: TrainConfig = serde_yaml::from_str(&recipe()).unwrap();
        cfg.ppo.num_envs = 3;
        assert!(cfg.validate().unwrap_err().to_string().contains("num_envs"));
        for (field, set) in [
            (
                "coverage_bonus",
                (|c: &mut TrainConfig| c.ppo.coverage_bonus = -0.1) as fn(&mut _),
            ),
            ("success_spl_bonus", |c| c.ppo.success_spl_bonus = f32::NAN),
            ("path_cost", |c| c.ppo.path_cost = 2.0),
            ("view_stop_radius_m", |c| {
                c.ppo.stop_from_reach = true;
                c.ppo.view_stop_radius_m = Some(1.5)
            }),
            ("view_stop_heading_deg", |c| {
                c.ppo.stop_from_reach = true;
                c.ppo.view_stop_heading_deg = Some(0.0)
            }),
            // A zone without the environment's STOP does nothing: an error, not a no-op.
            ("view_stop_radius_m", |c| {
                c.ppo.stop_from_reach = false;
                c.ppo.view_stop_radius_m = Some(0.5)
            }),
            ("policy_stop", |c| {
                c.ppo.stop_from_reach = false;
                c.ppo.policy_stop = true
            }),
            ("wrong_stop_penalty", |c| {
                c.ppo.stop_from_reach = true;
                c.ppo.wrong_stop_penalty = Some(1.0)
            }),
            ("wrong_stop_penalty", |c| {
                c.ppo.wrong_stop_penalty = Some(-1.0)
            }),
        ] {
            let mut cfg: TrainConfig = serde_yaml::from_str(&recipe()).unwrap();
            set(&mut cfg);
            let err = cfg.validate().unwrap_err().to_string();
            assert!(err.contains(&format!("ppo.{field}")), "{err}");
        }
        let mut cfg: TrainConfig = serde_yaml::from_str(&recipe()).unwrap();
        cfg.train_scenes = SceneSet {
            split: Some("test".into()),
            count: None,
            seeds: None,
        };
        assert!(cfg
            .validate()
            .unwrap_err()
            .to_string()
            .contains("test split"));
        let err = TrainConfig::load(Path::new("/nonexistent/recipe.yaml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("/nonexistent/recipe.yaml"), "{err}");
    }
}
