//! Deterministic episode generation per task and split: episode `k` of a split always lands in
//! the same house with the same start and goal, whichever machine or thread makes it.

use super::dataset::Dataset;
use super::episode::{Difficulty, Episode, EpisodeGoal, TaskKind};
use super::target::GoalTarget;
use super::world::{World, WorldCache};
use crate::goal::stable_hash;
use crate::scene::{mix64, scene_seeds, Pose, SceneSplit, SimRng};
use glam::Vec2;
use rayon::prelude::*;
use std::sync::Arc;
use thiserror::Error;
use zsel_msgs::vocab::{ObjectCategory, RoomType};

/// Closest start (geodesic metres) an ObjectNav or RoomNav episode may begin from its goal.
pub const MIN_REGION_START_DISTANCE: f32 = 1.5;
/// Farthest start (geodesic metres) of an ObjectNav or RoomNav episode.
pub const MAX_REGION_START_DISTANCE: f32 = 30.0;

/// How episodes are drawn.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GeneratorConfig {
    /// Consecutive episodes sharing one house (episode k lives in house k / this).
    pub episodes_per_scene: usize,
    /// ImageNav/ViewNav difficulty; `None` cycles easy, medium, hard.
    pub difficulty: Option<Difficulty>,
    /// Smallest geodesic/Euclidean distance ratio accepted (habitat's point-goal generator
    /// uses 1.1 to avoid straight-line episodes); `None` accepts all.
    pub min_geodesic_ratio: Option<f32>,
    /// Start/goal draws tried before giving up on an episode.
    pub max_tries: usize,
}

impl Default for GeneratorConfig {
    fn default() -> Self {
        GeneratorConfig {
            episodes_per_scene: 10,
            difficulty: None,
            min_geodesic_ratio: None,
            max_tries: 200,
        }
    }
}

/// Why an episode could not be generated.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GenerateError {
    /// No start/goal pair met the constraints within the allowed tries.
    #[error("{task} episode {index} in scene {seed}: no start and goal met the constraints ({why}) in {tries} tries")]
    NoEpisode {
        /// Task.
        task: TaskKind,
        /// Episode index.
        index: usize,
        /// Scene seed.
        seed: u64,
        /// What was asked for.
        why: String,
        /// Tries made.
        tries: usize,
    },
}

/// The id of episode `index` of a task and split.
pub fn episode_id(task: TaskKind, split: SceneSplit, index: usize) -> String {
    format!("{}/{}/{index:06}", split.name(), task.name())
}

/// The house episode `index` lives in.
pub fn episode_scene_seed(split: SceneSplit, index: usize, config: &GeneratorConfig) -> u64 {
    let seeds = scene_seeds(split);
    let houses = seeds.end - seeds.start;
    seeds.start + (index / config.episodes_per_scene.max(1)) as u64 % houses
}

/// Generates episodes `indices` of a task and split in parallel, in index order.
pub fn generate_dataset(
    task: TaskKind,
    split: SceneSplit,
    indices: std::ops::Range<usize>,
    config: &GeneratorConfig,
    worlds: &WorldCache,
) -> Result<Dataset, GenerateError> {
    let episodes = indices
        .into_par_iter()
        .map(|k| {
            let world = worlds.get(episode_scene_seed(split, k, config));
            generate_episode(&world, task, split, k, config)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Dataset::new(task, split, episodes))
}

/// Generates episode `index` of a task and split in `world` (the house
/// [`episode_scene_seed`] names).
pub fn generate_episode(
    world: &World,
    task: TaskKind,
    split: SceneSplit,
    index: usize,
    config: &GeneratorConfig,
) -> Result<Episode, GenerateError> {
    generate_episode_with_target(world, task, split, index, config).map(|(ep, _)| ep)
}

/// [`generate_episode`], also handing back the goal resolved in the house, so an environment
/// starting the episode at once need not compute its distance field again.
pub fn generate_episode_with_target(
    world: &World,
    task: TaskKind,
    split: SceneSplit,
    index: usize,
    config: &GeneratorConfig,
) -> Result<(Episode, Arc<GoalTarget>), GenerateError> {
    let mut rng = SimRng::new(mix64(stable_hash(
        episode_id(task, split, index).as_bytes(),
    )));
    let seed = world.scene.seed();
    let fail = |why: String| GenerateError::NoEpisode {
        task,
        index,
        seed,
        why,
        tries: config.max_tries,
    };
    let make = |start: Vec2,
                rng: &mut SimRng,
                goal: EpisodeGoal,
                d0: f32,
                de: f32,
                difficulty: Option<Difficulty>| {
        let heading = rng.uniform(-std::f32::consts::PI, std::f32::consts::PI);
        Episode {
            episode_id: episode_id(task, split, index),
            task,
            scene_seed: seed,
            start: Pose {
                position: start,
                heading,
            },
            goal,
            max_steps: task.max_steps(),
            geodesic_distance: d0,
            euclidean_distance: de,
            difficulty,
        }
    };
    let ratio_ok = |d0: f32, de: f32| {
        config
            .min_geodesic_ratio
            .is_none_or(|r| de <= 0.0 || d0 / de >= r)
    };
    match task {
        TaskKind::ImageNav | TaskKind::ViewNav => {
            let bin = config.difficulty.unwrap_or(Difficulty::ALL[index % 3]);
            let range = bin.range();
            for _ in 0..config.max_tries {
                // Goal first: its distance field is what the episode measures with, so one
                // search both picks the start and gives d0.
                let Some(position) = world.grid.sample_navigable(&mut rng) else {
                    break;
                };
                let goal = EpisodeGoal::Pose { position };
                let Ok(target) = world.target(&goal) else {
                    continue;
                };
                let starts = world.grid.navigable_points_where(|p| {
                    target
                        .field
                        .distance(p)
                        .is_some_and(|d| range.contains(&d) && ratio_ok(d, (p - position).length()))
                });
                if starts.is_empty() {
                    continue;
                }
                let start = starts[rng.below(starts.len())];
                let Some(d0) = target.field.distance(start) else {
                    continue;
                };
                let de = (position - start).length();
                return Ok((make(start, &mut rng, goal, d0, de, Some(bin)), target));
            }
            Err(fail(format!("{} geodesic distance {range:?}", bin.name())))
        }
        TaskKind::ObjectNav | TaskKind::RoomNav => {
            let goals: Vec<EpisodeGoal> = if task == TaskKind::ObjectNav {
                rotate_from(&ObjectCategory::ALL, index)
                    .into_iter()
                    .map(|category| EpisodeGoal::Object { category })
                    .collect()
            } else {
                rotate_from(&RoomType::ALL, index)
                    .into_iter()
                    .map(|room_type| EpisodeGoal::Room { room_type })
                    .collect()
            };
            // The index picks the preferred goal; goals absent from the house fall through to
            // the next, so every category and room type is used across episodes.
            for goal in goals {
                let Ok(target) = world.target(&goal) else {
                    continue;
                };
                for _ in 0..config.max_tries {
                    let Some(start) = world.grid.sample_navigable(&mut rng) else {
                        break;
                    };
                    if target.reached(world, start) {
                        continue;
                    }
                    let Some(d0) = target.distance(world, start) else {
                        continue;
                    };
                    let de = target.euclidean_distance(start);
                    if !(MIN_REGION_START_DISTANCE..=MAX_REGION_START_DISTANCE).contains(&d0)
                        || !ratio_ok(d0, de)
                    {
                        continue;
                    }
                    return Ok((make(start, &mut rng, goal, d0, de, None), target));
                }
            }
            Err(fail(format!("a start {MIN_REGION_START_DISTANCE}–{MAX_REGION_START_DISTANCE} m from any goal present")))
        }
    }
}

/// `items` rotated to start at `index % len`.
fn rotate_from<T: Copy>(items: &[T], index: usize) -> Vec<T> {
    let k = index % items.len();
    items[k..].iter().chain(&items[..k]).copied().collect()
}
