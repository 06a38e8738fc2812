//! Where an ImageNav episode's goal position lies from the agent, for the diagnostic examples
//! that follow walks: the pose, the geodesic distance, and whether the goal position is in
//! sight (a clear line at eye height inside the field of view).

use std::sync::Arc;

use anyhow::{bail, Context, Result};
use glam::Vec2;
use zsel_sim_bridge::env::Env;
use zsel_sim_bridge::scene::{wrap_angle, Pose};
use zsel_sim_bridge::task::{EpisodeGoal, GoalTarget, World};

/// One step of an ImageNav walk, read from its environment.
pub struct GoalSight<'a> {
    /// The agent's pose.
    pub pose: Pose,
    /// The episode's world.
    pub world: &'a Arc<World>,
    /// The episode's target.
    pub target: &'a GoalTarget,
    /// The goal position.
    pub goal: Vec2,
    /// Geodesic distance (m) from the agent to the goal (infinite where unreachable).
    pub distance: f32,
}

impl<'a> GoalSight<'a> {
    /// Reads `env`, whose episode must be an ImageNav (pose) one.
    pub fn of(env: &'a Env) -> Result<Self> {
        let (pose, world, target) = (
            env.pose().context("pose")?,
            env.world().context("world")?,
            env.target().context("target")?,
        );
        let EpisodeGoal::Pose { position: goal } = target.goal else {
            bail!("an ImageNav goal is a pose");
        };
        let distance = target
            .field
            .distance(pose.position)
            .unwrap_or(f32::INFINITY);
        Ok(GoalSight {
            pose,
            world,
            target,
            goal,
            distance,
        })
    }

    /// Whether the goal position is in sight within `within_m` metres, for a camera seeing
    /// `half_fov` radians to each side.
    pub fn in_sight(&self, half_fov: f32, within_m: f32) -> bool {
        let here = self.pose.position;
        let to_goal = self.goal - here;
        let bearing = wrap_angle(to_goal.y.atan2(to_goal.x) - self.pose.heading);
        bearing.abs() <= half_fov
            && to_goal.length() <= within_m
            && self.world.occlusion.clear(here, self.goal, None)
    }
}
