//! Tasks (ImageNav, ObjectNav, RoomNav, ViewNav) as habitat-lab composes them: episodes and
//! their dataset files, the goal region each task counts success in, and the deterministic
//! episode generators per split.

pub mod dataset;
pub mod episode;
pub mod generate;
pub mod target;
pub mod visibility;
pub mod world;

pub use dataset::{Dataset, DatasetError, DATASET_FORMAT};
pub use episode::{Difficulty, Episode, EpisodeGoal, TaskKind};
pub use generate::{
    episode_id, episode_scene_seed, generate_dataset, generate_episode,
    generate_episode_with_target, GenerateError, GeneratorConfig,
};
pub use target::{GoalTarget, TargetError};
pub use visibility::OcclusionMap;
pub use world::{World, WorldCache};

#[cfg(test)]
mod tests;
