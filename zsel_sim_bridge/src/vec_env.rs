//! Vectorized environments, the trainer's hot loop: N environments stepped across threads
//! (rayon), observations written into one contiguous N×H×W×3 RGB buffer (plus optional depth and
//! semantics), each environment with its own seed, reset automatically when its episode ends.

use crate::env::{Env, EnvConfig};
use crate::goal::{stable_hash, GoalData};
use crate::metrics::EpisodeMetrics;
use crate::render::{FrameMut, SemanticPixel};
use crate::scene::{mix64, SceneSplit, SimRng};
use crate::task::{
    episode_scene_seed, generate_episode_with_target, Dataset, Episode, GeneratorConfig, TaskKind,
    WorldCache,
};
use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use std::sync::Arc;
use zsel_msgs::vocab::Action;

/// Where each environment's next episode comes from.
#[derive(Clone, Debug)]
pub enum EpisodeSource {
    /// A dataset's episodes; each environment walks its own seeded shuffle of them, round
    /// after round.
    Dataset(Arc<Dataset>),
    /// Episodes generated on the fly: environment `i` of `n` takes indices `i, i+n, i+2n, …`.
    Generated {
        /// The task.
        task: TaskKind,
        /// Scene split the houses come from.
        split: SceneSplit,
        /// How episodes are drawn.
        config: GeneratorConfig,
    },
}

/// How many environments, their common settings and which buffers they fill.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VecEnvConfig {
    /// Number of environments.
    pub num_envs: usize,
    /// Base seed; environment `i` runs with a seed derived from it and `i`.
    pub seed: u64,
    /// Settings of every environment.
    pub env: EnvConfig,
    /// Also render depth into [`VecEnv::depth`].
    pub depth: bool,
    /// Also render semantics into [`VecEnv::semantic`].
    pub semantic: bool,
}

struct Slot {
    env: Env,
    source_rng: SimRng,
    /// Dataset order of the current round and the position in it, or the next generated index.
    order: Vec<usize>,
    cursor: usize,
    goal: GoalData,
    goal_changed: bool,
    finished: Option<EpisodeMetrics>,
    reward: f32,
    done: bool,
    truncated: bool,
    collided: bool,
}

/// N environments stepped together.
pub struct VecEnv {
    config: VecEnvConfig,
    source: EpisodeSource,
    slots: Vec<Slot>,
    rgb: Vec<u8>,
    depth: Vec<f32>,
    semantic: Vec<SemanticPixel>,
    worlds: Arc<WorldCache>,
}

/// Attempts at drawing a generatable episode before auto-reset gives up.
const GENERATE_ATTEMPTS: usize = 16;

impl VecEnv {
    /// Builds and resets `config.num_envs` environments drawing episodes from `source`.
    pub fn new(
        config: VecEnvConfig,
        source: EpisodeSource,
        worlds: Arc<WorldCache>,
    ) -> Result<VecEnv> {
        if config.num_envs == 0 {
            bail!("vec env: num_envs must be at least 1");
        }
        if let EpisodeSource::Dataset(ds) = &source {
            if ds.episodes.is_empty() {
                bail!(
                    "vec env: the {} {} dataset has no episodes",
                    ds.task,
                    ds.split
                );
            }
        }
        let n = config.num_envs;
        let px = config.env.camera.width * config.env.camera.height;
        let mut slots = Vec::with_capacity(n);
        for i in 0..n {
            let seed = mix64(config.seed ^ mix64(i as u64 + 1));
            let env = Env::new(config.env, worlds.clone(), seed)?;
            slots.push(Slot {
                env,
                source_rng: SimRng::new(seed ^ stable_hash(b"episode order")),
                order: Vec::new(),
                cursor: i,
                goal: GoalData::Label(zsel_msgs::vocab::GoalLabel::Object(
                    zsel_msgs::vocab::ObjectCategory::Bed,
                )),
                goal_changed: false,
                finished: None,
                reward: 0.0,
                done: false,
                truncated: false,
                collided: false,
            });
        }
        let mut v = VecEnv {
            config,
            source,
            slots,
            rgb: vec![0; n * px * 3],
            depth: if config.depth {
                vec![0.0; n * px]
            } else {
                Vec::new()
            },
            semantic: if config.semantic {
                vec![SemanticPixel::default(); n * px]
            } else {
                Vec::new()
            },
            worlds,
        };
        v.reset_all()?;
        Ok(v)
    }

    /// Starts a new episode in every environment.
    pub fn reset_all(&mut self) -> Result<()> {
        let n = self.config.num_envs;
        // Cheap clones (an Arc'd dataset or a small config) so the workers can borrow them.
        let (source, worlds) = (self.source.clone(), self.worlds.clone());
        self.parallel(|_, slot, out| {
            next_episode(slot, &source, &worlds, n, out)?;
            slot.finished = None;
            Ok(())
        })
    }

    /// Steps environment `i` with `actions[i]`, all in parallel. An environment whose episode
    /// ended is reset at once: its observation is then the new episode's first frame, its
    /// [`VecEnv::results`] entry holds the finished episode and [`VecEnv::goal_changed`] is set.
    pub fn step(&mut self, actions: &[Action]) -> Result<()> {
        if actions.len() != self.config.num_envs {
            bail!(
                "vec env: {} actions for {} environments",
                actions.len(),
                self.config.num_envs
            );
        }
        let n = self.config.num_envs;
        let (source, worlds) = (self.source.clone(), self.worlds.clone());
        self.parallel(|i, slot, mut out| {
            slot.goal_changed = false;
            slot.finished = None;
            let info = slot.env.step(actions[i], reborrow(&mut out))?;
            slot.reward = info.reward;
            slot.done = info.done;
            slot.truncated = info.truncated;
            slot.collided = info.collided;
            if info.done {
                slot.finished = slot.env.result();
                next_episode(slot, &source, &worlds, n, out)?;
            }
            Ok(())
        })
    }

    /// Runs `f` on every environment with its slice of the shared buffers, across threads.
    fn parallel(
        &mut self,
        f: impl Fn(usize, &mut Slot, FrameMut<'_>) -> Result<()> + Sync,
    ) -> Result<()> {
        let px = self.config.env.camera.width * self.config.env.camera.height;
        let (want_depth, want_semantic) = (self.config.depth, self.config.semantic);
        let mut depth = self.depth.chunks_mut(px.max(1));
        let mut semantic = self.semantic.chunks_mut(px.max(1));
        let work: Vec<(usize, &mut Slot, FrameMut<'_>)> = self
            .slots
            .iter_mut()
            .zip(self.rgb.chunks_mut((px * 3).max(1)))
            .enumerate()
            .map(|(i, (slot, rgb))| {
                let out = FrameMut {
                    rgb,
                    depth: if want_depth { depth.next() } else { None },
                    semantic: if want_semantic { semantic.next() } else { None },
                };
                (i, slot, out)
            })
            .collect();
        work.into_par_iter()
            .map(|(i, slot, out)| f(i, slot, out).with_context(|| format!("vec env {i}")))
            .collect()
    }

    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.config.num_envs
    }

    /// The settings.
    pub fn config(&self) -> &VecEnvConfig {
        &self.config
    }

    /// Observation shape (height, width, channels) of one environment.
    pub fn frame_shape(&self) -> (usize, usize, usize) {
        (
            self.config.env.camera.height,
            self.config.env.camera.width,
            3,
        )
    }

    /// All observations, N×H×W×3 bytes, environment-major.
    pub fn rgb(&self) -> &[u8] {
        &self.rgb
    }

    /// All depths, N×H×W metres (empty unless `depth` was asked for).
    pub fn depth(&self) -> &[f32] {
        &self.depth
    }

    /// All semantic pixels, N×H×W (empty unless `semantic` was asked for).
    pub fn semantic(&self) -> &[SemanticPixel] {
        &self.semantic
    }

    /// Each environment's reward for the last step.
    pub fn rewards(&self) -> Vec<f32> {
        self.slots.iter().map(|s| s.reward).collect()
    }

    /// Which environments' episodes ended on the last step (and were reset).
    pub fn dones(&self) -> Vec<bool> {
        self.slots.iter().map(|s| s.done).collect()
    }

    /// Which environments' episodes ended on the last step by the step limit, not STOP.
    pub fn truncated(&self) -> Vec<bool> {
        self.slots.iter().map(|s| s.truncated).collect()
    }

    /// Which environments' last move was blocked.
    pub fn collided(&self) -> Vec<bool> {
        self.slots.iter().map(|s| s.collided).collect()
    }

    /// Metrics of the episodes that ended on the last step.
    pub fn results(&self) -> Vec<Option<EpisodeMetrics>> {
        self.slots.iter().map(|s| s.finished).collect()
    }

    /// The current goal of environment `i`.
    pub fn goal(&self, i: usize) -> &GoalData {
        &self.slots[i].goal
    }

    /// Which environments got a new goal on the last step.
    pub fn goal_changed(&self) -> Vec<bool> {
        self.slots.iter().map(|s| s.goal_changed).collect()
    }

    /// The current episode of environment `i`.
    pub fn episode(&self, i: usize) -> Option<&Episode> {
        self.slots[i].env.episode()
    }

    /// The environment `i` itself (pose, world, target, oracle).
    pub fn env(&self, i: usize) -> &Env {
        &self.slots[i].env
    }

    /// The shortest-path expert's action for every environment.
    pub fn oracle_actions(&self) -> Vec<Action> {
        self.slots
            .iter()
            .map(|s| s.env.oracle_action().unwrap_or(Action::Stop))
            .collect()
    }
}

fn reborrow<'a>(out: &'a mut FrameMut<'_>) -> FrameMut<'a> {
    FrameMut {
        rgb: out.rgb,
        depth: out.depth.as_deref_mut(),
        semantic: out.semantic.as_deref_mut(),
    }
}

/// Resets a slot's environment with its next episode.
fn next_episode(
    slot: &mut Slot,
    source: &EpisodeSource,
    worlds: &WorldCache,
    n: usize,
    mut out: FrameMut<'_>,
) -> Result<()> {
    match source {
        EpisodeSource::Dataset(ds) => {
            if slot.cursor >= slot.order.len() {
                slot.order = (0..ds.episodes.len()).collect();
                slot.source_rng.shuffle(&mut slot.order);
                slot.cursor = 0;
            }
            let ep = &ds.episodes[slot.order[slot.cursor]];
            slot.cursor += 1;
            slot.goal = slot.env.reset(ep, out)?;
        }
        EpisodeSource::Generated {
            task,
            split,
            config,
        } => {
            let mut last_err = None;
            for _ in 0..GENERATE_ATTEMPTS {
                let index = slot.cursor;
                slot.cursor += n;
                let world = worlds.get(episode_scene_seed(*split, index, config));
                match generate_episode_with_target(&world, *task, *split, index, config) {
                    Ok((ep, target)) => {
                        slot.goal = slot.env.reset_with_target(
                            &ep,
                            world.clone(),
                            target,
                            reborrow(&mut out),
                        )?;
                        last_err = None;
                        break;
                    }
                    // A house where no episode fits the constraints: move on to the next index.
                    Err(e) => last_err = Some(e),
                }
            }
            if let Some(e) = last_err {
                bail!("no episode could be generated in {GENERATE_ATTEMPTS} attempts: {e}");
            }
        }
    }
    slot.goal_changed = true;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::NavConfig;
    use crate::render::{Camera, CameraConfig};

    fn config(n: usize) -> VecEnvConfig {
        VecEnvConfig {
            num_envs: n,
            seed: 3,
            env: EnvConfig {
                camera: CameraConfig::with_size(32, 24),
                ..EnvConfig::training()
            },
            depth: true,
            semantic: false,
        }
    }

    fn source() -> EpisodeSource {
        EpisodeSource::Generated {
            task: TaskKind::ImageNav,
            split: SceneSplit::Train,
            config: GeneratorConfig {
                episodes_per_scene: 4,
                ..GeneratorConfig::default()
            },
        }
    }

    #[test]
    fn buffers_match_single_env_renders_and_auto_reset_happens() {
        let worlds = Arc::new(WorldCache::new(NavConfig::default(), 16));
        let mut v = VecEnv::new(config(3), source(), worlds.clone()).unwrap();
        assert_eq!(v.rgb().len(), 3 * 32 * 24 * 3);
        assert_eq!(v.depth().len(), 3 * 32 * 24);
        assert!(v.semantic().is_empty());
        let camera = Camera::new(CameraConfig::with_size(32, 24)).unwrap();
        let mut ended = 0;
        for t in 0..400 {
            let actions = v.oracle_actions();
            v.step(&actions).unwrap();
            for i in 0..3 {
                // Each slice of the contiguous buffer is exactly environment i's view.
                if t % 50 == 0 {
                    let env = v.env(i);
                    let frame = env
                        .world()
                        .unwrap()
                        .renderer
                        .render_frame(&camera, &env.pose().unwrap());
                    assert_eq!(
                        &v.rgb()[i * 32 * 24 * 3..(i + 1) * 32 * 24 * 3],
                        &frame.rgb[..]
                    );
                    assert_eq!(&v.depth()[i * 32 * 24..(i + 1) * 32 * 24], &frame.depth[..]);
                }
                if v.dones()[i] {
                    ended += 1;
                    let r = v.results()[i].unwrap();
                    assert!(r.success, "oracle episode failed: {r:?}");
                    assert!(v.goal_changed()[i]);
                    assert!(v.env(i).is_running(), "auto-reset started the next episode");
                    assert!(
                        matches!(v.goal(i), GoalData::Image(img) if img.dimensions() == (32, 24))
                    );
                }
            }
        }
        assert!(ended >= 6, "{ended} episodes ended");
        // Environments draw different episodes (per-env indices and seeds).
        let ids: std::collections::HashSet<_> = (0..3)
            .map(|i| v.episode(i).unwrap().episode_id.clone())
            .collect();
        assert_eq!(ids.len(), 3);
    }

    #[test]
    fn same_seed_same_rollout_and_bad_input_errors() {
        let worlds = Arc::new(WorldCache::new(NavConfig::default(), 16));
        let run = || {
            let mut v = VecEnv::new(config(2), source(), worlds.clone()).unwrap();
            let mut trace = Vec::new();
            for t in 0..60 {
                let actions: Vec<Action> = (0..2).map(|i| Action::ALL[1 + (t + i) % 3]).collect();
                v.step(&actions).unwrap();
                trace.push((v.rgb().to_vec(), v.rewards()));
            }
            trace
        };
        assert_eq!(run(), run());
        let mut v = VecEnv::new(config(2), source(), worlds.clone()).unwrap();
        assert!(v
            .step(&[Action::Stop])
            .unwrap_err()
            .to_string()
            .contains("1 actions for 2"));
        assert!(VecEnv::new(config(0), source(), worlds.clone()).is_err());
        let empty = Dataset::new(TaskKind::ImageNav, SceneSplit::Val, Vec::new());
        assert!(VecEnv::new(config(1), EpisodeSource::Dataset(Arc::new(empty)), worlds).is_err());
    }

    #[test]
    fn dataset_source_cycles_through_every_episode() {
        let worlds = Arc::new(WorldCache::new(NavConfig::default(), 16));
        let cfg = GeneratorConfig {
            episodes_per_scene: 3,
            ..GeneratorConfig::default()
        };
        let ds =
            crate::task::generate_dataset(TaskKind::RoomNav, SceneSplit::Val, 0..3, &cfg, &worlds)
                .unwrap();
        let ds = Arc::new(ds);
        let mut v = VecEnv::new(config(1), EpisodeSource::Dataset(ds.clone()), worlds).unwrap();
        let mut seen = std::collections::HashSet::new();
        seen.insert(v.episode(0).unwrap().episode_id.clone());
        for _ in 0..6 {
            v.step(&[Action::Stop]).unwrap();
            assert!(
                v.dones()[0] && !v.truncated()[0],
                "STOP ends the episode without truncation"
            );
            seen.insert(v.episode(0).unwrap().episode_id.clone());
        }
        assert_eq!(seen.len(), 3);
        assert!(matches!(v.goal(0), GoalData::Label(_)));
    }
}
