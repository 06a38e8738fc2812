//! Model directories: one safetensors file per network (f_O, π, one per goal modality) plus a YAML
//! manifest (architecture, modalities and their files, label vocabulary, spectrogram settings,
//! provenance). The trainer writes them, the node, bag playback and the demo load them.
//! Loading checks every tensor's name and shape; errors name the file and the tensor.

use crate::goal::{build_goal_encoder, GoalEncoder, GoalEncoderConfig, MelConfig, ReachView};
use crate::nn::init::SplitMix64;
use crate::nn::{
    frozen_var_builder, seeded_var_builder, GoalLocator, GoalOffsetHead, Kernels, MapGrid, Policy,
    PolicyConfig, ReachHead, ResNet9Config, VisualEncoder, DEFAULT_MAP_BLOCK, LOCATOR_MAP_BLOCK,
};
use anyhow::{bail, Context, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use zsel_msgs::{GoalLabel, GoalModality};

mod decoding;
use decoding::for_modality;
pub use decoding::{check_threshold, Decoding, StopSource, DEFAULT_REACH_THRESHOLD};

/// The manifest's file name inside a model directory.
pub const MANIFEST_FILE: &str = "manifest.yaml";
/// Where the node and the demo look for weights by default (relative to the repository root).
pub const DEFAULT_MODEL_DIR: &str = "models/zsel-default";
/// The architecture this code builds.
pub const ARCHITECTURE_NAME: &str = "zsel-resnet9-gru";
/// The manifest format this code reads and writes.
pub const FORMAT_VERSION: u32 = 1;
/// The earliest backbone block a map-comparing head may read: the first's 16×16 map at 64²
/// would give 65,536 correlations per pair.
const MIN_MAP_BLOCK: usize = 2;

/// Network sizes; everything needed to rebuild the tensors' shapes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Architecture {
    /// Must be `zsel-resnet9-gru`.
    pub name: String,
    /// Square input side of the visual encoders (128 reference, 64 for experiments).
    pub resolution: usize,
    /// ResNet9 base planes (32).
    pub base_planes: usize,
    /// ResNet9 GroupNorm groups (16).
    pub num_groups: usize,
    /// ResNet9 flattened output (512).
    pub visual_flat_size: usize,
    /// Observation and goal embedding size (128).
    pub embedding_size: usize,
    /// GRU hidden size (128).
    pub hidden_size: usize,
    /// GRU layers (2).
    pub recurrent_layers: usize,
    /// Previous-action embedding size (32).
    pub prev_action_size: usize,
    /// Whether the policy's input carries the goal-match features (see `PolicyConfig`).
    #[serde(default)]
    pub policy_goal_match: bool,
    /// Whether the policy's observation carries the visit features (`agent::VisitFeatures`).
    #[serde(default)]
    pub policy_visit_features: bool,
}

impl Architecture {
    /// The reference architecture at `resolution`.
    pub fn reference(resolution: usize) -> Self {
        Architecture {
            name: ARCHITECTURE_NAME.to_string(),
            resolution,
            base_planes: 32,
            num_groups: 16,
            visual_flat_size: 512,
            embedding_size: 128,
            hidden_size: 128,
            recurrent_layers: 2,
            prev_action_size: 32,
            policy_goal_match: false,
            policy_visit_features: false,
        }
    }

    /// The RGB ResNet9 config with the chosen kernels.
    pub fn resnet9(&self, kernels: Kernels) -> ResNet9Config {
        ResNet9Config {
            in_channels: 3,
            resolution: self.resolution,
            base_planes: self.base_planes,
            num_groups: self.num_groups,
            flat_size: self.visual_flat_size,
            input_scale: 1.0 / 255.0,
            kernels,
        }
    }

    /// The policy config.
    pub fn policy(&self) -> PolicyConfig {
        PolicyConfig {
            embedding_size: self.embedding_size,
            prev_action_size: self.prev_action_size,
            hidden_size: self.hidden_size,
            num_layers: self.recurrent_layers,
            goal_match: self.policy_goal_match,
            extra_inputs: if self.policy_visit_features {
                crate::agent::VISIT_FEATURES
            } else {
                0
            },
        }
    }
}

/// How tensors are stored on disk; always f32 in memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Storage {
    /// Full precision.
    #[default]
    F32,
    /// Half precision (input statistics stay f32).
    F16,
}

/// Where the weights came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Provenance {
    /// Training recipe (name or command line).
    pub recipe: String,
    /// Training steps (environment steps or optimiser steps, as the recipe says).
    pub steps: u64,
    /// Measured results (name → value).
    pub metrics: BTreeMap<String, f64>,
    /// Free text: machine, hours, caveats.
    pub notes: String,
}

/// The YAML manifest of a model directory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Must be 1.
    pub format_version: u32,
    /// Network sizes.
    pub architecture: Architecture,
    /// File of f_O.
    pub observation_encoder: String,
    /// File of π.
    pub policy: String,
    /// Modality name → file of its goal encoder.
    pub goal_encoders: BTreeMap<String, String>,
    /// File of the reach head (see `nn::reach_head`), if the model has one: it serves every
    /// modality not listed in `reach_head_by_modality`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reach_head: Option<String>,
    /// Modality name → file of a reach head trained on that modality's own goal embeddings
    /// (a distilled embedding is blurrier than the image goal's, so a head fitted to it does
    /// better than the image-goal head), overriding `reach_head`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub reach_head_by_modality: BTreeMap<String, String>,
    /// Modality name → how that modality's reach head sees the current view (`image`: f_G^I
    /// on the frame, the default; `edgemap`: the frame's edgemap through f_G^E). It must be
    /// how the head was trained.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub reach_view_by_modality: BTreeMap<String, ReachView>,
    /// Modalities whose reach head also compares the view's and the goal's maps (after the block
    /// `reach_map_block_by_modality` names, the third by default)
    /// (`nn::reach_head::map_correlation`); the view and the goal must go through one encoder
    /// (image goals, or edgemap goals with an edgemap view).
    #[serde(default, skip_serializing_if = "BTreeSet::is_empty")]
    pub reach_head_sees_maps: BTreeSet<String>,
    /// Modality name → after which backbone block (counted from 1) its map-comparing head
    /// reads the maps (`nn::reach_head::DEFAULT_MAP_BLOCK`, the third, where none is set):
    /// the second's 8×8 cells at 64² tell distances apart that the third's 4×4 blur.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub reach_map_block_by_modality: BTreeMap<String, usize>,
    /// Modality name → file of its goal-offset head (`nn::goal_offset`: where the goal lies
    /// from the view, in metres), which `decoding.last_mile_side_by_modality` walks by. It
    /// reads the features that modality's reach head compares, so it is shaped like it.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub goal_offset_head_by_modality: BTreeMap<String, String>,
    /// Modalities whose goal-offset head also has a gate (`gate.*`: the probability that the
    /// view faces the goal view's way near it, where its offsets mean something), which
    /// `decoding.offset_gate_from_by_modality` reads.
    #[serde(default, skip_serializing_if = "BTreeSet::is_empty")]
    pub goal_offset_gated: BTreeSet<String>,
    /// Modality name → file of its goal locator (`nn::goal_locator`: where the goal lies
    /// and whether the view faces its way, from both views' first-block f_G^I maps). Where a
    /// modality has one, the decoding's last mile, homing and goal memory walk by it instead
    /// of the goal-offset head, and `decoding.offset_gate_from_by_modality` gates by its
    /// facing probability. Image goals only: the view and the goal go through f_G^I.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub goal_locator_by_modality: BTreeMap<String, String>,
    /// Label vocabulary in input-id order (canonical names).
    pub label_vocabulary: Vec<String>,
    /// Spectrogram settings of the audio encoder.
    #[serde(default)]
    pub mel: MelConfig,
    /// On-disk precision.
    #[serde(default)]
    pub storage: Storage,
    /// How the policy's distribution is turned into actions.
    #[serde(default)]
    pub decoding: Decoding,
    /// Where the weights came from.
    #[serde(default)]
    pub provenance: Provenance,
}

impl Manifest {
    /// A manifest for the reference architecture at `resolution` with every modality, files
    /// named `observation.safetensors`, `policy.safetensors`, `goal_<modality>.safetensors`.
    pub fn reference(resolution: usize) -> Self {
        Manifest {
            format_version: FORMAT_VERSION,
            architecture: Architecture::reference(resolution),
            observation_encoder: "observation.safetensors".into(),
            policy: "policy.safetensors".into(),
            goal_encoders: GoalModality::ALL
                .iter()
                .map(|m| {
                    (
                        m.name().to_string(),
                        format!("goal_{}.safetensors", m.name()),
                    )
                })
                .collect(),
            reach_head: None,
            reach_head_by_modality: BTreeMap::new(),
            reach_view_by_modality: BTreeMap::new(),
            reach_head_sees_maps: BTreeSet::new(),
            reach_map_block_by_modality: BTreeMap::new(),
            goal_offset_head_by_modality: BTreeMap::new(),
            goal_offset_gated: BTreeSet::new(),
            goal_locator_by_modality: BTreeMap::new(),
            label_vocabulary: GoalLabel::all()
                .iter()
                .map(|l| l.name().to_string())
                .collect(),
            mel: MelConfig::default(),
            storage: Storage::F32,
            decoding: Decoding::default(),
            provenance: Provenance::default(),
        }
    }

    /// Reads and checks `dir/manifest.yaml`.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading model manifest {}", path.display()))?;
        let manifest: Manifest = serde_yaml::from_str(&text)
            .with_context(|| format!("parsing model manifest {}", path.display()))?;
        manifest
            .check()
            .with_context(|| format!("model manifest {}", path.display()))?;
        Ok(manifest)
    }

    /// Checks version, architecture name and sizes, modality names and the vocabulary.
    pub fn check(&self) -> Result<()> {
        if self.format_version != FORMAT_VERSION {
            bail!(
                "format_version {} is not supported (expected {FORMAT_VERSION})",
                self.format_version
            )
        }
        if self.architecture.name != ARCHITECTURE_NAME {
            bail!(
                "architecture.name {:?} is not {ARCHITECTURE_NAME:?}",
                self.architecture.name
            )
        }
        self.architecture.resnet9(Kernels::Stock).validate()?;
        for m in self.goal_encoders.keys() {
            GoalModality::parse(m).with_context(|| format!("goal_encoders key {m:?}"))?;
        }
        self.labels()?;
        self.decoding.check()?;
        for m in self.reach_head_by_modality.keys() {
            GoalModality::parse(m).with_context(|| format!("reach_head_by_modality key {m:?}"))?;
        }
        for m in GoalModality::ALL {
            if self.decoding.stop_source_for(m) == StopSource::ReachHead
                && self.reach_head_file(m).is_none()
            {
                bail!(
                    "decoding takes STOP for {m} goals from a reach head but the manifest names \
                     none for them (reach_head or reach_head_by_modality.{m})"
                )
            }
        }
        for (m, view) in &self.reach_view_by_modality {
            let modality = GoalModality::parse(m)
                .with_context(|| format!("reach_view_by_modality key {m:?}"))?;
            if self.reach_head_file(modality).is_none() {
                bail!("reach_view_by_modality.{m} is set but no reach head serves {m} goals")
            }
            let needs = view.encoder_modality();
            if self.goal_encoder_file(needs).is_none() {
                bail!("reach_view_by_modality.{m} needs the {needs} goal encoder, which the manifest lacks")
            }
        }
        for m in &self.reach_head_sees_maps {
            let modality = GoalModality::parse(m)
                .with_context(|| format!("reach_head_sees_maps entry {m:?}"))?;
            if self.reach_head_file(modality).is_none() {
                bail!("reach_head_sees_maps lists {m} but no reach head serves {m} goals")
            }
            if self.reach_view_for(modality).encoder_modality() != modality {
                bail!(
                    "reach_head_sees_maps lists {m}, but its head sees the view through the {} \
                     encoder: maps compare only where one encoder sees both goal and view",
                    self.reach_view_for(modality).encoder_modality()
                )
            }
            let own_heads = self.reach_head_modalities();
            if !own_heads.contains(&modality) {
                let sharing = self
                    .modalities()
                    .into_iter()
                    .find(|o| *o != modality && !own_heads.contains(o));
                if let Some(other) = sharing {
                    bail!(
                        "reach_head_sees_maps lists {m}, whose head is the shared reach_head, \
                         which {other} goals also use: give {other} a head of its own"
                    )
                }
            }
        }
        for (m, block) in &self.reach_map_block_by_modality {
            let modality = GoalModality::parse(m)
                .with_context(|| format!("reach_map_block_by_modality key {m:?}"))?;
            if !self.reach_head_sees_maps.contains(modality.name()) {
                bail!("reach_map_block_by_modality.{m} is set but reach_head_sees_maps does not list {m}")
            }
            if !(MIN_MAP_BLOCK..=4).contains(block) {
                bail!(
                    "reach_map_block_by_modality.{m} is {block}; a map-comparing head reads \
                     block {MIN_MAP_BLOCK}, 3 or 4 (ResNet9 has four, and the first's map is too \
                     fine to correlate cell by cell)"
                )
            }
        }
        for m in self.goal_offset_head_by_modality.keys() {
            let modality = GoalModality::parse(m)
                .with_context(|| format!("goal_offset_head_by_modality key {m:?}"))?;
            if self.reach_head_file(modality).is_none() {
                bail!(
                    "goal_offset_head_by_modality.{m} is set but no reach head serves {m} goals \
                     (the offset head reads the reach head's features)"
                )
            }
        }
        for m in &self.goal_offset_gated {
            let modality =
                GoalModality::parse(m).with_context(|| format!("goal_offset_gated entry {m:?}"))?;
            if self.goal_offset_head_file(modality).is_none() {
                bail!("goal_offset_gated lists {m} but no goal-offset head serves {m} goals")
            }
        }
        for m in self.goal_locator_by_modality.keys() {
            let modality = GoalModality::parse(m)
                .with_context(|| format!("goal_locator_by_modality key {m:?}"))?;
            if modality != GoalModality::Image {
                bail!(
                    "goal_locator_by_modality.{m}: a goal locator compares the view's and the \
                     goal's f_G^I maps, so it serves image goals only"
                )
            }
            if self.reach_head_file(modality).is_none() {
                bail!(
                    "goal_locator_by_modality.{m} is set but no reach head serves {m} goals \
                     (the decoding asks the locator where the reach head fires)"
                )
            }
        }
        for m in self.decoding.offset_gate_from_by_modality.keys() {
            if !self.goal_offset_gated.contains(m) && !self.goal_locator_by_modality.contains_key(m)
            {
                bail!(
                    "decoding.offset_gate_from_by_modality.{m} is set but {m} goals' goal-offset \
                     head has no gate (goal_offset_gated does not list {m}) and they have no \
                     goal locator"
                )
            }
        }
        for m in self.decoding.last_mile_side_by_modality.keys() {
            let modality = GoalModality::parse(m)
                .with_context(|| format!("decoding.last_mile_side_by_modality key {m:?}"))?;
            if self.goal_offset_head_file(modality).is_none()
                && self.goal_locator_file(modality).is_none()
            {
                bail!(
                    "decoding.last_mile_side_by_modality.{m} is set but the manifest names no \
                     goal-offset head for {m} goals (goal_offset_head_by_modality.{m}) and no \
                     goal locator"
                )
            }
        }
        let image_view = GoalModality::ALL.into_iter().any(|m| {
            self.reach_head_file(m).is_some() && self.reach_view_for(m) == ReachView::Image
        });
        if image_view && self.goal_encoder_file(GoalModality::Image).is_none() {
            bail!("a reach head needs an image goal encoder (it embeds the view with f_G^I)")
        }
        Ok(())
    }

    /// Writes the manifest alone into `dir` (atomically), e.g. after decoding was calibrated.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let text = serde_yaml::to_string(self)?;
        write_atomic(&dir.join(MANIFEST_FILE), text.as_bytes())
            .with_context(|| format!("writing {}", dir.join(MANIFEST_FILE).display()))
    }

    /// The label vocabulary parsed.
    pub fn labels(&self) -> Result<Vec<GoalLabel>> {
        self.label_vocabulary
            .iter()
            .map(|l| GoalLabel::parse(l).with_context(|| format!("label_vocabulary entry {l:?}")))
            .collect()
    }

    /// The goal encoders' config with the chosen kernels.
    pub fn goal_encoder_config(&self, kernels: Kernels) -> Result<GoalEncoderConfig> {
        Ok(GoalEncoderConfig {
            visual: self.architecture.resnet9(kernels),
            embedding_size: self.architecture.embedding_size,
            label_vocabulary: self.labels()?,
            mel: self.mel,
        })
    }

    /// The file of a modality's encoder, if the model has one.
    pub fn goal_encoder_file(&self, modality: GoalModality) -> Option<&str> {
        for_modality(&self.goal_encoders, modality).map(String::as_str)
    }

    /// The reach head file goals of `modality` use: their own, else the shared one.
    pub fn reach_head_file(&self, modality: GoalModality) -> Option<&str> {
        for_modality(&self.reach_head_by_modality, modality)
            .map(String::as_str)
            .or(self.reach_head.as_deref())
    }

    /// The goal-offset head file of `modality`'s goals, if it has one.
    pub fn goal_offset_head_file(&self, modality: GoalModality) -> Option<&str> {
        for_modality(&self.goal_offset_head_by_modality, modality).map(String::as_str)
    }

    /// The modalities with a goal-offset head.
    pub fn goal_offset_head_modalities(&self) -> Vec<GoalModality> {
        modalities_of(&self.goal_offset_head_by_modality)
    }

    /// The goal locator file of `modality`'s goals, if it has one.
    pub fn goal_locator_file(&self, modality: GoalModality) -> Option<&str> {
        for_modality(&self.goal_locator_by_modality, modality).map(String::as_str)
    }

    /// The modalities with a goal locator.
    pub fn goal_locator_modalities(&self) -> Vec<GoalModality> {
        modalities_of(&self.goal_locator_by_modality)
    }

    /// The [channels, side] of the maps a goal locator compares (`LOCATOR_MAP_BLOCK`'s).
    pub fn locator_map_shape(&self) -> [usize; 2] {
        let b = LOCATOR_MAP_BLOCK;
        [self.architecture.base_planes << (b - 1), self.map_side(b)]
    }

    /// The side of backbone block `block`'s map: resolution / 2^(block+1).
    fn map_side(&self, block: usize) -> usize {
        self.architecture.resolution >> (block + 1)
    }

    /// How the reach head of `modality`'s goals sees the view.
    pub fn reach_view_for(&self, modality: GoalModality) -> ReachView {
        for_modality(&self.reach_view_by_modality, modality).map_or(ReachView::Image, |v| *v)
    }

    /// The map the reach head of `modality` correlates (None: it sees no maps).
    pub fn reach_map_grid(&self, modality: GoalModality) -> Option<MapGrid> {
        let sees = |k: &String| GoalModality::parse(k).ok() == Some(modality);
        if !self.reach_head_sees_maps.iter().any(sees) {
            return None;
        }
        let block = for_modality(&self.reach_map_block_by_modality, modality)
            .map_or(DEFAULT_MAP_BLOCK, |b| *b);
        Some(MapGrid {
            block,
            cells: self.map_side(block).pow(2),
        })
    }

    /// The grid of backbone block `block`'s map at this architecture's resolution.
    pub fn map_grid(&self, block: usize) -> Result<MapGrid> {
        let side = self.map_side(block);
        if block == 0 || side == 0 {
            bail!(
                "block {block} has no map at resolution {}",
                self.architecture.resolution
            )
        }
        Ok(MapGrid {
            block,
            cells: side * side,
        })
    }

    /// The modalities with a reach head of their own.
    pub fn reach_head_modalities(&self) -> Vec<GoalModality> {
        modalities_of(&self.reach_head_by_modality)
    }

    /// The modalities the model has encoders for.
    pub fn modalities(&self) -> Vec<GoalModality> {
        self.goal_encoders
            .keys()
            .filter_map(|k| GoalModality::parse(k).ok())
            .collect()
    }
}

/// The modalities a by-modality table names (names `check` refuses are skipped).
fn modalities_of<V>(by_modality: &BTreeMap<String, V>) -> Vec<GoalModality> {
    by_modality
        .keys()
        .filter_map(|k| GoalModality::parse(k).ok())
        .collect()
}

/// A network with the variables it is made of: train with `vars.all_vars()`, save with
/// [`save_vars`]. The network's tensors share storage with the variables.
pub struct Part<T> {
    /// The network.
    pub net: T,
    /// Its variables, named as in the safetensors file.
    pub vars: VarMap,
}

/// Every part of a model, ready to run or to train.
pub struct Model {
    /// The manifest it was built from (the trainer fills in provenance before saving).
    pub manifest: Manifest,
    /// f_O.
    pub observation: Part<VisualEncoder>,
    /// π.
    pub policy: Part<Policy>,
    /// One encoder per modality in the manifest.
    pub goal_encoders: HashMap<GoalModality, Part<Box<dyn GoalEncoder>>>,
    /// The reach head, if the manifest names one.
    pub reach_head: Option<Part<ReachHead>>,
    /// The reach heads of `reach_head_by_modality`.
    pub reach_heads_by_modality: HashMap<GoalModality, Part<ReachHead>>,
    /// The goal-offset heads of `goal_offset_head_by_modality`.
    pub goal_offset_heads: HashMap<GoalModality, Part<GoalOffsetHead>>,
    /// The goal locators of `goal_locator_by_modality`.
    pub goal_locators: HashMap<GoalModality, Part<GoalLocator>>,
}

/// A seed for one part, so parts with equal tensor names still get different values.
pub fn part_seed(seed: u64, part: &str) -> u64 {
    let h = part.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    SplitMix64::new(seed ^ h).next_u64()
}

fn build_observation(
    m: &Manifest,
    kernels: Kernels,
    seed: u64,
    dev: &Device,
) -> Result<Part<VisualEncoder>> {
    let vars = VarMap::new();
    let vb = seeded_var_builder(&vars, part_seed(seed, "observation"), dev);
    let net = observation_net(m, kernels, vb)?;
    Ok(Part { net, vars })
}

fn observation_net(m: &Manifest, kernels: Kernels, vb: VarBuilder) -> Result<VisualEncoder> {
    Ok(VisualEncoder::new(
        m.architecture.resnet9(kernels),
        m.architecture.embedding_size,
        vb,
    )?)
}

fn build_policy(m: &Manifest, seed: u64, dev: &Device) -> Result<Part<Policy>> {
    let vars = VarMap::new();
    let vb = seeded_var_builder(&vars, part_seed(seed, "policy"), dev);
    let net = Policy::new(m.architecture.policy(), vb)?;
    Ok(Part { net, vars })
}

/// A freshly initialised reach head for `modality`'s goals (the shared head: `Image`), shaped
/// by `m` (embedding size, and map cells where it sees maps).
pub fn build_reach_head(
    m: &Manifest,
    modality: GoalModality,
    seed: u64,
    dev: &Device,
) -> Result<Part<ReachHead>> {
    let vars = VarMap::new();
    let vb = seeded_var_builder(&vars, part_seed(seed, "reach_head"), dev);
    let net = ReachHead::new(
        m.architecture.embedding_size,
        m.reach_map_grid(modality),
        vb,
    )?;
    Ok(Part { net, vars })
}

/// A freshly initialised goal-offset head for `modality`'s goals, shaped like its reach head.
pub fn build_goal_offset_head(
    m: &Manifest,
    modality: GoalModality,
    seed: u64,
    dev: &Device,
) -> Result<Part<GoalOffsetHead>> {
    let vars = VarMap::new();
    let vb = seeded_var_builder(&vars, part_seed(seed, "goal_offset_head"), dev);
    let net = goal_offset_net(m, modality, vb)?;
    Ok(Part { net, vars })
}

fn goal_offset_net(m: &Manifest, modality: GoalModality, vb: VarBuilder) -> Result<GoalOffsetHead> {
    Ok(GoalOffsetHead::new(
        m.architecture.embedding_size,
        m.reach_map_grid(modality),
        m.goal_offset_gated.contains(modality.name()),
        vb,
    )?)
}

/// A freshly initialised goal locator, shaped by `m`'s first-block maps.
pub fn build_goal_locator(m: &Manifest, seed: u64, dev: &Device) -> Result<Part<GoalLocator>> {
    let vars = VarMap::new();
    let vb = seeded_var_builder(&vars, part_seed(seed, "goal_locator"), dev);
    let [channels, side] = m.locator_map_shape();
    let net = GoalLocator::new(channels, side, vb)?;
    Ok(Part { net, vars })
}

fn build_goal(
    m: &Manifest,
    modality: GoalModality,
    kernels: Kernels,
    seed: u64,
    dev: &Device,
) -> Result<Part<Box<dyn GoalEncoder>>> {
    let vars = VarMap::new();
    let vb = seeded_var_builder(
        &vars,
        part_seed(seed, &format!("goal_{}", modality.name())),
        dev,
    );
    let net = build_goal_encoder(modality, &m.goal_encoder_config(kernels)?, vb)?;
    Ok(Part { net, vars })
}

impl Model {
    /// A freshly initialised model (reproducible from `seed`) for every part of `manifest`.
    pub fn init(manifest: Manifest, seed: u64, kernels: Kernels, device: &Device) -> Result<Self> {
        manifest.check()?;
        let observation = build_observation(&manifest, kernels, seed, device)?;
        let policy = build_policy(&manifest, seed, device)?;
        let mut goal_encoders = HashMap::new();
        for m in manifest.modalities() {
            goal_encoders.insert(m, build_goal(&manifest, m, kernels, seed, device)?);
        }
        let reach_head = match manifest.reach_head {
            Some(_) => Some(build_reach_head(
                &manifest,
                GoalModality::Image,
                seed,
                device,
            )?),
            None => None,
        };
        let mut reach_heads_by_modality = HashMap::new();
        for m in manifest.reach_head_modalities() {
            let salt = part_seed(seed, m.name());
            reach_heads_by_modality.insert(m, build_reach_head(&manifest, m, salt, device)?);
        }
        let mut goal_offset_heads = HashMap::new();
        for m in manifest.goal_offset_head_modalities() {
            let salt = part_seed(seed, m.name());
            goal_offset_heads.insert(m, build_goal_offset_head(&manifest, m, salt, device)?);
        }
        let mut goal_locators = HashMap::new();
        for m in manifest.goal_locator_modalities() {
            let salt = part_seed(seed, m.name());
            goal_locators.insert(m, build_goal_locator(&manifest, salt, device)?);
        }
        Ok(Model {
            manifest,
            observation,
            policy,
            goal_encoders,
            reach_head,
            reach_heads_by_modality,
            goal_offset_heads,
            goal_locators,
        })
    }

    /// Loads a model directory; every file and tensor is checked against the manifest.
    pub fn load(dir: &Path, kernels: Kernels, device: &Device) -> Result<Self> {
        let manifest = Manifest::read(dir)?;
        let observation = build_observation(&manifest, kernels, 0, device)?;
        load_vars(
            &observation.vars,
            &dir.join(&manifest.observation_encoder),
            device,
        )?;
        let policy = build_policy(&manifest, 0, device)?;
        load_vars(&policy.vars, &dir.join(&manifest.policy), device)?;
        let mut goal_encoders = HashMap::new();
        for m in manifest.modalities() {
            goal_encoders.insert(
                m,
                load_goal_encoder_from(&manifest, dir, m, kernels, device)?,
            );
        }
        let load_head = |m: GoalModality, file: &str| -> Result<Part<ReachHead>> {
            let part = build_reach_head(&manifest, m, 0, device)?;
            load_vars(&part.vars, &dir.join(file), device)?;
            Ok(part)
        };
        let reach_head = manifest
            .reach_head
            .as_deref()
            .map(|f| load_head(GoalModality::Image, f))
            .transpose()?;
        let mut reach_heads_by_modality = HashMap::new();
        for m in manifest.reach_head_modalities() {
            let file = manifest
                .reach_head_file(m)
                .expect("listed in reach_head_by_modality");
            reach_heads_by_modality.insert(m, load_head(m, file)?);
        }
        let mut goal_offset_heads = HashMap::new();
        for m in manifest.goal_offset_head_modalities() {
            let file = manifest
                .goal_offset_head_file(m)
                .expect("listed in goal_offset_head_by_modality");
            let part = build_goal_offset_head(&manifest, m, 0, device)?;
            load_vars(&part.vars, &dir.join(file), device)?;
            goal_offset_heads.insert(m, part);
        }
        let mut goal_locators = HashMap::new();
        for m in manifest.goal_locator_modalities() {
            let file = manifest
                .goal_locator_file(m)
                .expect("listed in goal_locator_by_modality");
            let part = build_goal_locator(&manifest, 0, device)?;
            load_vars(&part.vars, &dir.join(file), device)?;
            goal_locators.insert(m, part);
        }
        Ok(Model {
            manifest,
            observation,
            policy,
            goal_encoders,
            reach_head,
            reach_heads_by_modality,
            goal_offset_heads,
            goal_locators,
        })
    }

    /// The reach head goals of `modality` use: their own, else the shared one.
    pub fn reach_head_for(&self, modality: GoalModality) -> Option<&ReachHead> {
        self.reach_heads_by_modality
            .get(&modality)
            .or(self.reach_head.as_ref())
            .map(|p| &p.net)
    }

    /// Replaces the policy with a freshly initialised one built from the manifest's architecture
    /// (after the trainer changed the policy's shape).
    pub fn reinit_policy(&mut self, seed: u64, device: &Device) -> Result<()> {
        self.policy = build_policy(&self.manifest, seed, device)?;
        Ok(())
    }

    /// Gives the policy the visit features (`agent::VisitFeatures`) as extra inputs: the GRU's
    /// first input weights get zero columns for them, so the policy acts exactly as before
    /// until training teaches it to use them. An error if it already has them.
    pub fn widen_policy_for_visit_features(&mut self, device: &Device) -> Result<()> {
        if self.manifest.architecture.policy_visit_features {
            bail!("the policy already takes the visit features")
        }
        self.manifest.architecture.policy_visit_features = true;
        let widened = build_policy(&self.manifest, 0, device)?;
        let old = self.policy.vars.data().lock().expect("policy vars");
        for (name, var) in widened.vars.data().lock().expect("policy vars").iter() {
            let from = old
                .get(name)
                .with_context(|| format!("policy has no tensor {name}"))?
                .as_tensor();
            let value = if from.dims() == var.dims() {
                from.clone()
            } else {
                let (rows, cols) = from.dims2()?;
                let extra = var.dims2()?.1 - cols;
                let zeros = Tensor::zeros((rows, extra), from.dtype(), device)?;
                Tensor::cat(&[from, &zeros], 1)?
            };
            var.set(&value)?;
        }
        drop(old);
        self.policy = widened;
        Ok(())
    }

    /// Rebuilds every net over detached copies of its variables (`frozen_var_builder`), for
    /// inference: the kernels then cache packed weights instead of repacking them on every call.
    /// The `vars` stay as they were; the nets no longer follow them, so do not train afterwards.
    pub fn freeze(&mut self, kernels: Kernels, device: &Device) -> Result<()> {
        let m = &self.manifest;
        self.observation.net = observation_net(
            m,
            kernels,
            frozen_var_builder(&self.observation.vars, device)?,
        )?;
        self.policy.net = Policy::new(
            m.architecture.policy(),
            frozen_var_builder(&self.policy.vars, device)?,
        )?;
        let cfg = m.goal_encoder_config(kernels)?;
        for (modality, part) in self.goal_encoders.iter_mut() {
            part.net =
                build_goal_encoder(*modality, &cfg, frozen_var_builder(&part.vars, device)?)?;
        }
        let heads = self
            .reach_head
            .iter_mut()
            .map(|p| (GoalModality::Image, p))
            .chain(
                self.reach_heads_by_modality
                    .iter_mut()
                    .map(|(m, p)| (*m, p)),
            );
        for (modality, part) in heads {
            part.net = ReachHead::new(
                m.architecture.embedding_size,
                m.reach_map_grid(modality),
                frozen_var_builder(&part.vars, device)?,
            )?;
        }
        for (modality, part) in self.goal_offset_heads.iter_mut() {
            part.net = goal_offset_net(m, *modality, frozen_var_builder(&part.vars, device)?)?;
        }
        Ok(())
    }

    /// Writes every part and then the manifest into `dir` (created if needed); each file is
    /// written to a temporary name and renamed, so a killed save never leaves a torn file.
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating model directory {}", dir.display()))?;
        let mut manifest = self.manifest.clone();
        let storage = manifest.storage;
        save_vars(
            &self.observation.vars,
            &dir.join(&manifest.observation_encoder),
            storage,
        )?;
        save_vars(&self.policy.vars, &dir.join(&manifest.policy), storage)?;
        manifest.goal_encoders.retain(|k, _| {
            GoalModality::parse(k)
                .map(|m| self.goal_encoders.contains_key(&m))
                .unwrap_or(false)
        });
        for (m, part) in &self.goal_encoders {
            let file = match manifest.goal_encoder_file(*m) {
                Some(f) => f.to_string(),
                None => {
                    let f = format!("goal_{}.safetensors", m.name());
                    manifest
                        .goal_encoders
                        .insert(m.name().to_string(), f.clone());
                    f
                }
            };
            save_vars(&part.vars, &dir.join(file), storage)?;
        }
        match &self.reach_head {
            Some(part) => {
                let file = manifest
                    .reach_head
                    .get_or_insert_with(|| "reach_head.safetensors".into())
                    .clone();
                save_vars(&part.vars, &dir.join(file), storage)?;
            }
            None => manifest.reach_head = None,
        }
        manifest.reach_head_by_modality.clear();
        for (m, part) in &self.reach_heads_by_modality {
            let file = format!("reach_head_{}.safetensors", m.name());
            save_vars(&part.vars, &dir.join(&file), storage)?;
            manifest
                .reach_head_by_modality
                .insert(m.name().to_string(), file);
        }
        manifest.goal_offset_head_by_modality.clear();
        for (m, part) in &self.goal_offset_heads {
            let file = format!("goal_offset_{}.safetensors", m.name());
            save_vars(&part.vars, &dir.join(&file), storage)?;
            manifest
                .goal_offset_head_by_modality
                .insert(m.name().to_string(), file);
        }
        manifest.goal_locator_by_modality.clear();
        for (m, part) in &self.goal_locators {
            let file = format!("goal_locator_{}.safetensors", m.name());
            save_vars(&part.vars, &dir.join(&file), storage)?;
            manifest
                .goal_locator_by_modality
                .insert(m.name().to_string(), file);
        }
        manifest.write(dir)
    }
}

/// Loads one modality's encoder from a model directory, e.g. to swap it into a running agent.
pub fn load_goal_encoder(
    dir: &Path,
    modality: GoalModality,
    kernels: Kernels,
    device: &Device,
) -> Result<Part<Box<dyn GoalEncoder>>> {
    let manifest = Manifest::read(dir)?;
    load_goal_encoder_from(&manifest, dir, modality, kernels, device)
}

fn load_goal_encoder_from(
    manifest: &Manifest,
    dir: &Path,
    modality: GoalModality,
    kernels: Kernels,
    device: &Device,
) -> Result<Part<Box<dyn GoalEncoder>>> {
    let Some(file) = manifest.goal_encoder_file(modality) else {
        bail!(
            "model {} has no {modality} goal encoder (it has: {:?})",
            dir.display(),
            manifest.goal_encoders.keys()
        )
    };
    let part = build_goal(manifest, modality, kernels, 0, device)?;
    load_vars(&part.vars, &dir.join(file), device)?;
    Ok(part)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = tmp_path(path);
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Saves variables to a safetensors file (atomically), in f16 if asked; input statistics
/// (`normalize.*`, whose sample count overflows f16) always stay f32.
pub fn save_vars(vars: &VarMap, path: &Path, storage: Storage) -> Result<()> {
    let data = vars.data().lock().expect("VarMap lock poisoned");
    let mut tensors: HashMap<String, Tensor> = HashMap::with_capacity(data.len());
    for (name, var) in data.iter() {
        let t = var.as_tensor().detach();
        let keep_f32 = name.starts_with("normalize.") || name.contains(".normalize.");
        let t = match storage {
            Storage::F16 if !keep_f32 => t.to_dtype(DType::F16)?,
            _ => t.to_dtype(DType::F32)?,
        };
        tensors.insert(name.clone(), t);
    }
    drop(data);
    let tmp = tmp_path(path);
    candle_core::safetensors::save(&tensors, &tmp)
        .with_context(|| format!("writing weights {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

/// Loads a safetensors file into existing variables: every variable must be in the file with
/// its shape, the file must hold nothing else; f16/bf16/f64 are converted to f32.
pub fn load_vars(vars: &VarMap, path: &Path, device: &Device) -> Result<()> {
    if !path.is_file() {
        bail!("weights file {} does not exist", path.display())
    }
    let tensors = candle_core::safetensors::load(path, device).with_context(|| {
        format!(
            "weights file {} is not a readable safetensors file",
            path.display()
        )
    })?;
    let data = vars.data().lock().expect("VarMap lock poisoned");
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let Some(t) = tensors.get(name) else {
            bail!(
                "weights file {}: tensor {name} is missing (expected shape {:?})",
                path.display(),
                var.shape().dims()
            )
        };
        if t.shape() != var.shape() {
            bail!(
                "weights file {}: tensor {name} has shape {:?}, expected {:?}",
                path.display(),
                t.shape().dims(),
                var.shape().dims()
            )
        }
        let t = match t.dtype() {
            DType::F32 | DType::F16 | DType::BF16 | DType::F64 => t.to_dtype(DType::F32)?,
            other => bail!(
                "weights file {}: tensor {name} has dtype {other:?}, expected a float",
                path.display()
            ),
        };
        let values = t.flatten_all()?.to_vec1::<f32>()?;
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            bail!(
                "weights file {}: tensor {name} holds a non-finite value at index {i}",
                path.display()
            )
        }
        var.set(&t)
            .with_context(|| format!("weights file {}: setting tensor {name}", path.display()))?;
    }
    let mut extra: Vec<&String> = tensors.keys().filter(|k| !data.contains_key(*k)).collect();
    if !extra.is_empty() {
        extra.sort();
        bail!(
            "weights file {}: unexpected tensors {extra:?} (the file does not match the manifest's architecture)",
            path.display()
        )
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmpdir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("zsel_model_files_{tag}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn small_manifest() -> Manifest {
        let mut m = Manifest::reference(64);
        m.goal_encoders.retain(|k, _| k == "label" || k == "image");
        m.provenance.recipe = "unit test".into();
        m.provenance.metrics.insert("success".into(), 0.5);
        m
    }

    #[test]
    fn save_then_load_gives_identical_tensors_and_manifest() -> Result<()> {
        let dev = Device::Cpu;
        let dir = tmpdir("roundtrip");
        let model = Model::init(small_manifest(), 11, Kernels::Stock, &dev)?;
        model.save(&dir)?;
        let loaded = Model::load(&dir, Kernels::Stock, &dev)?;
        assert_eq!(loaded.manifest, model.manifest);
        for (a, b) in [
            (&model.observation.vars, &loaded.observation.vars),
            (&model.policy.vars, &loaded.policy.vars),
        ] {
            let (a, b) = (a.data().lock().unwrap(), b.data().lock().unwrap());
            assert_eq!(a.len(), b.len());
            for (name, v) in a.iter() {
                let x = v.as_tensor().flatten_all()?.to_vec1::<f32>()?;
                let y = b[name].as_tensor().flatten_all()?.to_vec1::<f32>()?;
                assert_eq!(x, y, "{name}");
            }
        }
        assert_eq!(loaded.goal_encoders.len(), 2);
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn a_policy_widened_for_visit_features_acts_as_before_and_round_trips() -> Result<()> {
        let dev = Device::Cpu;
        let dir = tmpdir("widen");
        let mut model = Model::init(small_manifest(), 11, Kernels::Stock, &dev)?;
        let obs = Tensor::rand(0f32, 1., (2, 128), &dev)?;
        let goal = Tensor::rand(0f32, 1., (2, 128), &dev)?;
        let logits = |p: &Policy, obs: &Tensor| -> Result<Vec<Vec<f32>>> {
            let out = p.forward_step(
                obs,
                &goal,
                &Tensor::new(&[0u32, 1], &dev)?,
                &Tensor::new(&[0f32, 1.], &dev)?,
                &p.zero_state(2, &dev)?,
            )?;
            Ok(out.logits.to_vec2()?)
        };
        let before = logits(&model.policy.net, &obs)?;
        model.widen_policy_for_visit_features(&dev)?;
        let features = Tensor::full(0.7f32, (2, crate::agent::VISIT_FEATURES), &dev)?;
        let widened_obs = Tensor::cat(&[&obs, &features], 1)?;
        assert_eq!(logits(&model.policy.net, &widened_obs)?, before);
        assert!(model.widen_policy_for_visit_features(&dev).is_err());
        model.save(&dir)?;
        let loaded = Model::load(&dir, Kernels::Stock, &dev)?;
        assert!(loaded.manifest.architecture.policy_visit_features);
        assert_eq!(logits(&loaded.policy.net, &widened_obs)?, before);
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn a_head_that_compares_maps_round_trips_with_its_shape() -> Result<()> {
        let dev = Device::Cpu;
        let dir = tmpdir("reach_maps");
        let mut manifest = small_manifest();
        manifest.reach_head = Some("reach_head.safetensors".into());
        manifest.reach_head_sees_maps.insert("image".into());
        manifest.goal_encoders.retain(|m, _| m == "image");
        let model = Model::init(manifest, 4, Kernels::Stock, &dev)?;
        assert!(model
            .reach_head_for(GoalModality::Image)
            .unwrap()
            .sees_maps());
        model.save(&dir)?;
        let loaded = Model::load(&dir, Kernels::Stock, &dev)?;
        assert!(loaded
            .reach_head_for(GoalModality::Image)
            .unwrap()
            .sees_maps());
        // The same file read as a head without maps does not fit.
        let mut plain = loaded.manifest.clone();
        plain.reach_head_sees_maps.clear();
        plain.write(&dir)?;
        let err = format!(
            "{:#}",
            Model::load(&dir, Kernels::Stock, &dev).err().unwrap()
        );
        assert!(err.contains("l1.weight"), "{err}");
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn a_goal_offset_head_round_trips_beside_its_reach_head_and_needs_one() -> Result<()> {
        let dev = Device::Cpu;
        let dir = tmpdir("goal_offset");
        let mut manifest = small_manifest();
        manifest.reach_head = Some("reach_head.safetensors".into());
        manifest.reach_head_sees_maps.insert("image".into());
        manifest.goal_encoders.retain(|m, _| m == "image");
        manifest
            .goal_offset_head_by_modality
            .insert("image".into(), "offsets.safetensors".into());
        let d = &mut manifest.decoding;
        d.set_stop_source_for(GoalModality::Image, StopSource::ReachHead);
        d.last_mile_side_by_modality.insert("image".into(), 0.5);
        let model = Model::init(manifest.clone(), 4, Kernels::Stock, &dev)?;
        model.save(&dir)?;
        // Saved under its canonical name, in the model's storage.
        assert!(dir.join("goal_offset_image.safetensors").is_file());
        let loaded = Model::load(&dir, Kernels::Stock, &dev)?;
        let grid = manifest.reach_map_grid(GoalModality::Image).unwrap();
        let side = manifest.architecture.resolution >> (grid.block + 1);
        let features = |seed: f64| -> Result<crate::nn::ReachFeatures> {
            Ok(crate::nn::ReachFeatures {
                embedding: (Tensor::rand(0f32, 1., (2, 128), &dev)? + seed)?,
                map: Some(Tensor::rand(0f32, 1., (2, 128, side, side), &dev)?),
            })
        };
        let (v, g) = (features(0.0)?, features(1.0)?);
        let offsets = |m: &Model| {
            m.goal_offset_heads[&GoalModality::Image]
                .net
                .offsets(&v, &g)
        };
        assert_eq!(offsets(&loaded)?, offsets(&model)?);
        assert!(!loaded.goal_offset_heads[&GoalModality::Image].net.gated());
        // A gated head round-trips its gate; a gate threshold needs one.
        let mut gated = manifest.clone();
        gated.goal_offset_gated.insert("image".into());
        gated
            .decoding
            .offset_gate_from_by_modality
            .insert("image".into(), 0.5);
        let gated_model = Model::init(gated.clone(), 4, Kernels::Stock, &dev)?;
        gated_model.save(&dir)?;
        let loaded_gated = Model::load(&dir, Kernels::Stock, &dev)?;
        let gated_offsets = |m: &Model| {
            m.goal_offset_heads[&GoalModality::Image]
                .net
                .gated_offsets(&v, &g, Some(0.5))
        };
        assert!(loaded_gated.goal_offset_heads[&GoalModality::Image]
            .net
            .gated());
        assert_eq!(gated_offsets(&loaded_gated)?, gated_offsets(&gated_model)?);
        let mut ungated = gated.clone();
        ungated.goal_offset_gated.clear();
        let e = format!("{:#}", ungated.check().unwrap_err());
        assert!(e.contains("offset_gate_from_by_modality.image"), "{e}");
        // Without its reach head, or the last mile without the offset head: named errors.
        let mut headless = manifest.clone();
        headless.reach_head = None;
        headless.reach_head_sees_maps.clear();
        headless.decoding = Decoding::default();
        let e = format!("{:#}", headless.check().unwrap_err());
        assert!(e.contains("goal_offset_head_by_modality.image"), "{e}");
        let mut no_offsets = manifest;
        no_offsets.goal_offset_head_by_modality.clear();
        let e = format!("{:#}", no_offsets.check().unwrap_err());
        assert!(e.contains("last_mile_side_by_modality.image"), "{e}");
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn a_modalitys_own_reach_head_round_trips_and_overrides_the_shared_one() -> Result<()> {
        let dev = Device::Cpu;
        let dir = tmpdir("reach_heads");
        let mut manifest = small_manifest();
        manifest.reach_head = Some("reach_head.safetensors".into());
        manifest
            .reach_head_by_modality
            .insert("label".into(), "reach_head_label.safetensors".into());
        manifest
            .decoding
            .set_stop_source_for(GoalModality::Label, StopSource::ReachHead);
        let model = Model::init(manifest, 4, Kernels::Stock, &dev)?;
        model.save(&dir)?;
        let loaded = Model::load(&dir, Kernels::Stock, &dev)?;
        assert_eq!(loaded.manifest, model.manifest);
        assert!(dir.join("reach_head_label.safetensors").is_file());
        let (v, g) = (
            crate::nn::ReachFeatures::embeddings(Tensor::rand(0f32, 1., (2, 128), &dev)?),
            crate::nn::ReachFeatures::embeddings(Tensor::rand(0f32, 1., (2, 128), &dev)?),
        );
        let p = |m: &Model, modality| -> Result<Vec<f32>> {
            let head = m
                .reach_head_for(modality)
                .expect("a head for every modality");
            Ok(head.probabilities(&v, &g)?.to_vec1()?)
        };
        assert_eq!(
            p(&loaded, GoalModality::Label)?,
            p(&model, GoalModality::Label)?
        );
        assert_ne!(
            p(&loaded, GoalModality::Label)?,
            p(&loaded, GoalModality::Image)?
        );
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn a_reach_head_decoding_needs_a_head_for_that_modality() {
        let mut m = small_manifest();
        m.reach_head_by_modality
            .insert("label".into(), "reach_head_label.safetensors".into());
        m.decoding
            .set_stop_source_for(GoalModality::Label, StopSource::ReachHead);
        m.check().unwrap();
        m.decoding
            .set_stop_source_for(GoalModality::Image, StopSource::ReachHead);
        let err = format!("{:#}", m.check().unwrap_err());
        assert!(err.contains("image goals"), "{err}");
        m.reach_head_by_modality
            .insert("smell".into(), "x.safetensors".into());
        assert!(m.check().is_err());
    }

    #[test]
    fn frozen_nets_compute_the_same_and_no_longer_follow_the_vars() -> Result<()> {
        let dev = Device::Cpu;
        let mut model = Model::init(small_manifest(), 3, Kernels::Zsel, &dev)?;
        let x = Tensor::rand(0f32, 255.0, (2, 3, 64, 64), &dev)?;
        let before = model
            .observation
            .net
            .forward(&x)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        model.freeze(Kernels::Zsel, &dev)?;
        for _ in 0..2 {
            // The second call may run on cached packed weights.
            let after = model
                .observation
                .net
                .forward(&x)?
                .flatten_all()?
                .to_vec1::<f32>()?;
            // Cached weights take another GEMM path (another summation order).
            let scale = before.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-6);
            let worst = before
                .iter()
                .zip(&after)
                .map(|(a, b)| (a - b).abs() / scale)
                .fold(0f32, f32::max);
            assert!(
                worst <= 1e-4,
                "frozen output differs by {worst} of the largest output"
            );
        }
        for var in model.observation.vars.all_vars() {
            var.set(&var.as_tensor().zeros_like()?)?;
        }
        let decoupled = model
            .observation
            .net
            .forward(&x)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        // With every weight zero the output would be all zeros.
        assert!(
            decoupled.iter().any(|v| *v != 0.0),
            "frozen net followed zeroed vars"
        );
        Ok(())
    }

    #[test]
    fn init_is_reproducible_and_parts_differ() -> Result<()> {
        let dev = Device::Cpu;
        let weight = |m: &Model, part: &str| -> Result<Vec<f32>> {
            let vars = match part {
                "observation" => &m.observation.vars,
                _ => &m.goal_encoders[&GoalModality::Image].vars,
            };
            let t = vars.data().lock().unwrap()["backbone.layer1.conv1.weight"]
                .as_tensor()
                .clone();
            Ok(t.flatten_all()?.to_vec1::<f32>()?)
        };
        let a = Model::init(small_manifest(), 5, Kernels::Stock, &dev)?;
        let b = Model::init(small_manifest(), 5, Kernels::Stock, &dev)?;
        let c = Model::init(small_manifest(), 6, Kernels::Stock, &dev)?;
        assert_eq!(weight(&a, "observation")?, weight(&b, "observation")?);
        assert_ne!(weight(&a, "observation")?, weight(&c, "observation")?);
        assert_ne!(
            weight(&a, "observation")?,
            weight(&a, "image")?,
            "f_O and f_G^I start apart"
        );
        Ok(())
    }

    #[test]
    fn f16_storage_loads_close_to_f32() -> Result<()> {
        let dev = Device::Cpu;
        let dir = tmpdir("f16");
        let mut manifest = small_manifest();
        manifest.storage = Storage::F16;
        let model = Model::init(manifest, 3, Kernels::Stock, &dev)?;
        model.save(&dir)?;
        let loaded = Model::load(&dir, Kernels::Stock, &dev)?;
        let a = model.policy.vars.data().lock().unwrap()["gru.weight_ih_l0"]
            .as_tensor()
            .clone();
        let b = loaded.policy.vars.data().lock().unwrap()["gru.weight_ih_l0"]
            .as_tensor()
            .clone();
        let err = (a - b)?.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?;
        assert!(err > 0.0 && err < 1e-3, "{err}");
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn broken_directories_are_errors_naming_file_and_tensor() -> Result<()> {
        let dev = Device::Cpu;
        let dir = tmpdir("broken");
        let err = Model::load(&dir, Kernels::Stock, &dev).err().unwrap();
        assert!(format!("{err:#}").contains("manifest.yaml"), "{err:#}");
        Model::init(small_manifest(), 1, Kernels::Stock, &dev)?.save(&dir)?;

        // A corrupt weights file.
        let policy = dir.join("policy.safetensors");
        let good = std::fs::read(&policy)?;
        std::fs::write(&policy, b"not safetensors")?;
        let err = format!(
            "{:#}",
            Model::load(&dir, Kernels::Stock, &dev).err().unwrap()
        );
        assert!(err.contains("policy.safetensors"), "{err}");

        // A tensor missing and a tensor of the wrong shape.
        std::fs::write(&policy, &good)?;
        let mut tensors = candle_core::safetensors::load(&policy, &dev)?;
        tensors.remove("actor.bias");
        candle_core::safetensors::save(&tensors, &policy)?;
        let err = format!(
            "{:#}",
            Model::load(&dir, Kernels::Stock, &dev).err().unwrap()
        );
        assert!(
            err.contains("policy.safetensors") && err.contains("actor.bias"),
            "{err}"
        );
        tensors.insert("actor.bias".into(), Tensor::zeros(7, DType::F32, &dev)?);
        candle_core::safetensors::save(&tensors, &policy)?;
        let err = format!(
            "{:#}",
            Model::load(&dir, Kernels::Stock, &dev).err().unwrap()
        );
        assert!(err.contains("actor.bias") && err.contains("[7]"), "{err}");
        tensors.insert("actor.bias".into(), Tensor::zeros(4, DType::F32, &dev)?);
        tensors.insert("surprise".into(), Tensor::zeros(4, DType::F32, &dev)?);
        candle_core::safetensors::save(&tensors, &policy)?;
        let err = format!(
            "{:#}",
            Model::load(&dir, Kernels::Stock, &dev).err().unwrap()
        );
        assert!(err.contains("surprise"), "{err}");
        std::fs::write(&policy, &good)?;

        // A missing goal encoder file, then a manifest with a different resolution.
        std::fs::remove_file(dir.join("goal_label.safetensors"))?;
        let err = format!(
            "{:#}",
            Model::load(&dir, Kernels::Stock, &dev).err().unwrap()
        );
        assert!(err.contains("goal_label.safetensors"), "{err}");
        let mut m = small_manifest();
        m.architecture.resolution = 128;
        m.goal_encoders.retain(|k, _| k == "image");
        std::fs::write(dir.join(MANIFEST_FILE), serde_yaml::to_string(&m)?)?;
        let err = format!(
            "{:#}",
            Model::load(&dir, Kernels::Stock, &dev).err().unwrap()
        );
        assert!(
            err.contains("observation.safetensors")
                && err.contains("backbone.compression.conv.weight"),
            "{err}"
        );
        // A bad vocabulary entry.
        m.label_vocabulary.push("spaceship".into());
        std::fs::write(dir.join(MANIFEST_FILE), serde_yaml::to_string(&m)?)?;
        let err = format!(
            "{:#}",
            Model::load(&dir, Kernels::Stock, &dev).err().unwrap()
        );
        assert!(err.contains("spaceship"), "{err}");
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }
}
