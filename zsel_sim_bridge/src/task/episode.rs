//! Tasks and their episodes: which task, in which house, from which start pose, to which goal,
//! within how many steps — what a dataset file lists, one record per episode.

use crate::scene::Pose;
use glam::Vec2;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::ops::Range;
use zsel_msgs::vocab::{GoalModality, ObjectCategory, RoomType};

/// The four navigation tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TaskKind {
    /// Reach the pose an RGB goal image was taken from.
    ImageNav,
    /// Reach an instance of an object category.
    ObjectNav,
    /// Reach a room of a room type.
    RoomNav,
    /// ImageNav with the goal given as an edgemap of the goal view.
    ViewNav,
}

impl TaskKind {
    /// All tasks.
    pub const ALL: [TaskKind; 4] = [
        TaskKind::ImageNav,
        TaskKind::ObjectNav,
        TaskKind::RoomNav,
        TaskKind::ViewNav,
    ];

    /// Lower-case name (`imagenav`, ...), as in dataset files and paths.
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::ImageNav => "imagenav",
            TaskKind::ObjectNav => "objectnav",
            TaskKind::RoomNav => "roomnav",
            TaskKind::ViewNav => "viewnav",
        }
    }

    /// Parses a task name; the error lists the known ones.
    pub fn parse(name: &str) -> Result<TaskKind, String> {
        let key = name
            .trim()
            .to_ascii_lowercase()
            .replace(['_', '-', ' '], "");
        TaskKind::ALL
            .into_iter()
            .find(|t| t.name() == key)
            .ok_or_else(|| {
                format!("unknown task {name:?}; known: imagenav, objectnav, roomnav, viewnav")
            })
    }

    /// The episode step limit (1000 for ImageNav and ViewNav, 500 for ObjectNav and RoomNav).
    pub fn max_steps(self) -> u32 {
        match self {
            TaskKind::ImageNav | TaskKind::ViewNav => 1000,
            TaskKind::ObjectNav | TaskKind::RoomNav => 500,
        }
    }

    /// The modality the task gives its goal in by default.
    pub fn default_modality(self) -> GoalModality {
        match self {
            TaskKind::ImageNav => GoalModality::Image,
            TaskKind::ObjectNav | TaskKind::RoomNav => GoalModality::Label,
            TaskKind::ViewNav => GoalModality::Edgemap,
        }
    }

    /// The modalities a goal of this task can be given in.
    pub fn modalities(self) -> &'static [GoalModality] {
        match self {
            TaskKind::ImageNav | TaskKind::ViewNav => &[GoalModality::Image, GoalModality::Edgemap],
            TaskKind::ObjectNav => &[
                GoalModality::Label,
                GoalModality::Sketch,
                GoalModality::Audio,
            ],
            TaskKind::RoomNav => &[GoalModality::Label],
        }
    }

    /// Whether the goal is a pose with a view (ImageNav, ViewNav), which the view reward uses.
    pub fn has_goal_view(self) -> bool {
        matches!(self, TaskKind::ImageNav | TaskKind::ViewNav)
    }
}

impl fmt::Display for TaskKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// ImageNav / ViewNav difficulty, by geodesic start-to-goal distance.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Difficulty {
    /// 1.5–3 m.
    Easy,
    /// 3–5 m.
    Medium,
    /// 5–10 m.
    Hard,
}

impl Difficulty {
    /// All bins.
    pub const ALL: [Difficulty; 3] = [Difficulty::Easy, Difficulty::Medium, Difficulty::Hard];

    /// The geodesic distance range (m) of the bin.
    pub fn range(self) -> Range<f32> {
        match self {
            Difficulty::Easy => 1.5..3.0,
            Difficulty::Medium => 3.0..5.0,
            Difficulty::Hard => 5.0..10.0,
        }
    }

    /// The bin a geodesic distance falls in.
    pub fn of(distance: f32) -> Option<Difficulty> {
        Difficulty::ALL
            .into_iter()
            .find(|d| d.range().contains(&distance))
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Difficulty::Easy => "easy",
            Difficulty::Medium => "medium",
            Difficulty::Hard => "hard",
        }
    }
}

/// What an episode asks the agent to reach.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum EpisodeGoal {
    /// A goal position (ImageNav, ViewNav); the goal view's heading is drawn per reset.
    Pose {
        /// Goal position on the floor plane, metres.
        position: Vec2,
    },
    /// Any instance of a category (ObjectNav).
    Object {
        /// The category.
        category: ObjectCategory,
    },
    /// Any room of a type (RoomNav).
    Room {
        /// The room type.
        room_type: RoomType,
    },
}

impl EpisodeGoal {
    /// Whether this goal kind belongs to `task`.
    pub fn fits(&self, task: TaskKind) -> bool {
        matches!(
            (self, task),
            (
                EpisodeGoal::Pose { .. },
                TaskKind::ImageNav | TaskKind::ViewNav
            ) | (EpisodeGoal::Object { .. }, TaskKind::ObjectNav)
                | (EpisodeGoal::Room { .. }, TaskKind::RoomNav)
        )
    }
}

/// One episode, as a dataset file records it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Unique id, `<split>/<task>/<index>`; it also fixes the evaluation goal view.
    pub episode_id: String,
    /// Which task.
    pub task: TaskKind,
    /// Seed of the house ([`crate::scene::Scene::generate`]).
    pub scene_seed: u64,
    /// Start pose.
    pub start: Pose,
    /// The goal.
    pub goal: EpisodeGoal,
    /// Step limit.
    pub max_steps: u32,
    /// Geodesic distance (m) from the start to the goal (region), the `d0` of SPL.
    pub geodesic_distance: f32,
    /// Straight-line distance (m) from the start to the goal (region).
    pub euclidean_distance: f32,
    /// Difficulty bin, for ImageNav and ViewNav episodes generated by bin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub difficulty: Option<Difficulty>,
}
