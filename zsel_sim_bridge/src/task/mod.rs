//! Tasks (ImageNav, ObjectNav, RoomNav, ViewNav) as habitat-lab composes them: episodes and
//! their dataset files, the goal region each task counts success in, and the deterministic
//! episode generators per split.

pub mod dataset;
pub mod episode;
pub mod visibility;

pub use dataset::{Dataset, DatasetError, DATASET_FORMAT};
pub use episode::{Difficulty, Episode, EpisodeGoal, TaskKind};
pub use visibility::OcclusionMap;
