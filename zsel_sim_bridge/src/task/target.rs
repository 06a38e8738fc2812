//! An episode goal resolved in its house: the geodesic distance field to it, and where STOP
//! counts as success — within 1 m of the goal position (ImageNav, ViewNav), within 1 m of an
//! instance with it in sight (ObjectNav), or inside a room of the type (RoomNav).

use super::episode::EpisodeGoal;
use super::world::World;
use crate::metrics::SUCCESS_DISTANCE;
use crate::nav::DistanceField;
use crate::scene::{Footprint, Rect};
use glam::Vec2;
use thiserror::Error;

/// Why a goal cannot be resolved in a house.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TargetError {
    /// The house has nothing the goal names.
    #[error("scene {seed} has no {what}")]
    Absent {
        /// Scene seed.
        seed: u64,
        /// What is missing (`potted plant`, `kitchen`).
        what: String,
    },
    /// The goal exists but no navigable cell counts as reaching it.
    #[error("scene {seed}: no navigable place reaches the goal {what}")]
    Unreachable {
        /// Scene seed.
        seed: u64,
        /// The goal.
        what: String,
    },
}

/// A goal as the environment measures it.
#[derive(Clone, Debug)]
pub struct GoalTarget {
    /// The episode's goal.
    pub goal: EpisodeGoal,
    /// Geodesic distance to the goal (position or region).
    pub field: DistanceField,
    /// Objects (indices into the scene's objects) that count as the goal (ObjectNav).
    pub instances: Vec<usize>,
    /// Navigable cell centres of the goal region (ObjectNav, RoomNav; empty for a position).
    pub region: Vec<Vec2>,
    shapes: Vec<InstanceShape>,
}

/// The floor outline of one goal instance, with a box around it for quick rejection.
#[derive(Clone, Debug)]
struct InstanceShape {
    index: usize,
    parts: Vec<Footprint>,
    reach: Rect,
}

impl InstanceShape {
    fn of(world: &World, index: usize) -> InstanceShape {
        let parts: Vec<Footprint> = world
            .scene
            .object_parts()
            .iter()
            .filter(|p| p.object == index)
            .map(|p| p.part.footprint)
            .collect();
        let mut reach = parts
            .first()
            .map(|f| f.bounds())
            .unwrap_or(Rect::new(Vec2::ZERO, Vec2::ZERO));
        for f in &parts {
            reach = reach.union(&f.bounds());
        }
        InstanceShape {
            index,
            parts,
            reach: reach.expanded(SUCCESS_DISTANCE),
        }
    }

    fn distance(&self, p: Vec2) -> f32 {
        self.parts
            .iter()
            .map(|f| f.distance_to(p))
            .fold(f32::INFINITY, f32::min)
    }
}

impl GoalTarget {
    /// Resolves `goal` in `world`; errors if the house lacks it or nothing reaches it.
    pub fn resolve(world: &World, goal: &EpisodeGoal) -> Result<GoalTarget, TargetError> {
        let seed = world.scene.seed();
        match *goal {
            EpisodeGoal::Pose { position } => {
                let field = world.grid.distance_field(&[position]);
                if !field.is_reachable(position) {
                    return Err(TargetError::Unreachable {
                        seed,
                        what: format!("position {position}"),
                    });
                }
                Ok(GoalTarget {
                    goal: *goal,
                    field,
                    instances: Vec::new(),
                    region: Vec::new(),
                    shapes: Vec::new(),
                })
            }
            EpisodeGoal::Object { category } => {
                let instances: Vec<usize> = world
                    .scene
                    .objects()
                    .iter()
                    .enumerate()
                    .filter(|(_, o)| o.kind.category() == Some(category))
                    .map(|(i, _)| i)
                    .collect();
                if instances.is_empty() {
                    return Err(TargetError::Absent {
                        seed,
                        what: category.name().to_string(),
                    });
                }
                let shapes: Vec<InstanceShape> = instances
                    .iter()
                    .map(|&i| InstanceShape::of(world, i))
                    .collect();
                let near = |p: Vec2| object_reached(world, &shapes, p);
                let mut target =
                    GoalTarget::from_region(world, *goal, instances, near, category.name())?;
                target.shapes = shapes;
                Ok(target)
            }
            EpisodeGoal::Room { room_type } => {
                if world.scene.rooms_of(room_type).next().is_none() {
                    return Err(TargetError::Absent {
                        seed,
                        what: room_type.name().to_string(),
                    });
                }
                let inside = |p: Vec2| room_reached(world, room_type, p);
                GoalTarget::from_region(world, *goal, Vec::new(), inside, room_type.name())
            }
        }
    }

    fn from_region(
        world: &World,
        goal: EpisodeGoal,
        instances: Vec<usize>,
        pred: impl Fn(Vec2) -> bool,
        what: &str,
    ) -> Result<GoalTarget, TargetError> {
        let region = world.grid.navigable_points_where(&pred);
        if region.is_empty() {
            return Err(TargetError::Unreachable {
                seed: world.scene.seed(),
                what: what.to_string(),
            });
        }
        let field = world.grid.distance_field(&region);
        Ok(GoalTarget {
            goal,
            field,
            instances,
            region,
            shapes: Vec::new(),
        })
    }

    /// Geodesic distance (m) from `p` to the goal, 0 inside a goal region; `None` if `p`
    /// cannot reach it.
    pub fn distance(&self, world: &World, p: Vec2) -> Option<f32> {
        if !self.region.is_empty() && self.reached(world, p) {
            return Some(0.0);
        }
        self.field.distance(p)
    }

    /// Straight-line distance (m) from `p` to the goal position or the nearest region cell.
    pub fn euclidean_distance(&self, p: Vec2) -> f32 {
        match self.goal {
            EpisodeGoal::Pose { position } => (position - p).length(),
            _ => self
                .region
                .iter()
                .map(|q| (*q - p).length())
                .fold(f32::INFINITY, f32::min),
        }
    }

    /// Whether STOP at `p` succeeds.
    pub fn reached(&self, world: &World, p: Vec2) -> bool {
        match self.goal {
            EpisodeGoal::Pose { .. } => {
                self.field.distance(p).is_some_and(|d| d < SUCCESS_DISTANCE)
            }
            EpisodeGoal::Object { .. } => object_reached(world, &self.shapes, p),
            EpisodeGoal::Room { room_type } => room_reached(world, room_type, p),
        }
    }
}

fn object_reached(world: &World, shapes: &[InstanceShape], p: Vec2) -> bool {
    shapes.iter().any(|s| {
        s.reach.contains(p)
            && s.distance(p) <= SUCCESS_DISTANCE
            && world.occlusion.object_visible(&world.scene, s.index, p)
    })
}

fn room_reached(world: &World, room_type: zsel_msgs::vocab::RoomType, p: Vec2) -> bool {
    world
        .scene
        .room_at(p)
        .is_some_and(|r| world.scene.rooms()[r as usize].room_type == room_type)
}
