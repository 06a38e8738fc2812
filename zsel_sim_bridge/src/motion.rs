//! The agent's discrete actions: MOVE_FORWARD 0.25 m, TURN_LEFT / TURN_RIGHT 30°, STOP. A
//! move that would collide leaves the agent where it was (Habitat with ALLOW_SLIDING false)
//! and is reported as a collision. Optional Gaussian actuation noise, LoCoBot-like, seeded.

use crate::nav::OccupancyGrid;
use crate::scene::{rotate, wrap_angle, Pose, SimRng};
use glam::Vec2;
use zsel_msgs::vocab::Action;

/// Gaussian actuation noise, standard deviations per action (applied independently).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ActuationNoise {
    /// Along-heading error of a forward move, metres.
    pub forward_std_m: f32,
    /// Sideways error of a forward move, metres.
    pub lateral_std_m: f32,
    /// Heading error of a forward move, degrees.
    pub forward_turn_std_deg: f32,
    /// Rotation error of a turn, degrees.
    pub turn_std_deg: f32,
    /// Translation error of a turn (each axis), metres.
    pub turn_translation_std_m: f32,
}

impl ActuationNoise {
    /// Magnitudes in the spirit of Habitat's PyRobot LoCoBot noise model (a few cm and a
    /// couple of degrees per action; our Gaussian stand-in for its mixture model).
    pub fn locobot() -> ActuationNoise {
        ActuationNoise {
            forward_std_m: 0.025,
            lateral_std_m: 0.015,
            forward_turn_std_deg: 1.5,
            turn_std_deg: 2.5,
            turn_translation_std_m: 0.005,
        }
    }

    /// Every deviation multiplied by `k` (Habitat's noise multiplier).
    pub fn scaled(self, k: f32) -> ActuationNoise {
        ActuationNoise {
            forward_std_m: self.forward_std_m * k,
            lateral_std_m: self.lateral_std_m * k,
            forward_turn_std_deg: self.forward_turn_std_deg * k,
            turn_std_deg: self.turn_std_deg * k,
            turn_translation_std_m: self.turn_translation_std_m * k,
        }
    }
}

/// Step sizes and noise of the discrete actions.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MotionConfig {
    /// MOVE_FORWARD distance, metres.
    pub forward_step_m: f32,
    /// TURN_LEFT / TURN_RIGHT angle, degrees.
    pub turn_angle_deg: f32,
    /// Actuation noise; `None` for exact motion.
    pub noise: Option<ActuationNoise>,
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig {
            forward_step_m: 0.25,
            turn_angle_deg: 30.0,
            noise: None,
        }
    }
}

impl MotionConfig {
    /// Turn angle in radians.
    pub fn turn_angle(&self) -> f32 {
        self.turn_angle_deg.to_radians()
    }
}

/// What one action did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    /// Pose after the action.
    pub pose: Pose,
    /// The translation was blocked, so the agent stayed where it was.
    pub collided: bool,
    /// Distance actually travelled, metres.
    pub moved: f32,
}

/// Applies one action. Without noise `rng` is not touched, so exact runs are reproducible
/// regardless of the generator's state.
pub fn step(
    grid: &OccupancyGrid,
    pose: Pose,
    action: Action,
    config: &MotionConfig,
    rng: &mut SimRng,
) -> StepOutcome {
    let (translation, rotation) = match action {
        Action::Stop => {
            return StepOutcome {
                pose,
                collided: false,
                moved: 0.0,
            }
        }
        Action::MoveForward => {
            let mut along = config.forward_step_m;
            let mut side = 0.0;
            let mut turn = 0.0;
            if let Some(n) = &config.noise {
                along += rng.normal() * n.forward_std_m;
                side += rng.normal() * n.lateral_std_m;
                turn += (rng.normal() * n.forward_turn_std_deg).to_radians();
            }
            (rotate(Vec2::new(along, side), pose.heading), turn)
        }
        Action::TurnLeft | Action::TurnRight => {
            let sign = if action == Action::TurnLeft {
                1.0
            } else {
                -1.0
            };
            let mut turn = sign * config.turn_angle();
            let mut shift = Vec2::ZERO;
            if let Some(n) = &config.noise {
                turn += (rng.normal() * n.turn_std_deg).to_radians();
                shift = Vec2::new(rng.normal(), rng.normal()) * n.turn_translation_std_m;
            }
            (shift, turn)
        }
    };
    let heading = wrap_angle(pose.heading + rotation);
    if translation == Vec2::ZERO {
        return StepOutcome {
            pose: Pose {
                position: pose.position,
                heading,
            },
            collided: false,
            moved: 0.0,
        };
    }
    let target = pose.position + translation;
    if grid.is_segment_free(pose.position, target) {
        StepOutcome {
            pose: Pose {
                position: target,
                heading,
            },
            collided: false,
            moved: translation.length(),
        }
    } else {
        StepOutcome {
            pose: Pose {
                position: pose.position,
                heading,
            },
            collided: true,
            moved: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::NavConfig;
    use crate::scene::{Footprint, Rect};

    fn box_room() -> OccupancyGrid {
        // A 4 m x 4 m room (walls 0.1 m thick on its border) with a pillar at (2, 2).
        let area = Rect::new(Vec2::ZERO, Vec2::splat(4.0));
        let pillar = Footprint::aligned(Rect::new(Vec2::new(1.8, 1.8), Vec2::new(2.2, 2.2)));
        let walls = [
            Rect::new(Vec2::ZERO, Vec2::new(4.0, 0.05)),
            Rect::new(Vec2::new(0.0, 3.95), Vec2::splat(4.0)),
            Rect::new(Vec2::ZERO, Vec2::new(0.05, 4.0)),
            Rect::new(Vec2::new(3.95, 0.0), Vec2::splat(4.0)),
        ];
        let mut obstacles: Vec<Footprint> = walls.iter().map(|&w| Footprint::aligned(w)).collect();
        obstacles.push(pillar);
        OccupancyGrid::from_obstacles(area, &[area], &obstacles, &NavConfig::default())
    }

    #[test]
    fn forward_and_turns_are_exact_without_noise() {
        let g = box_room();
        let mut rng = SimRng::new(0);
        let c = MotionConfig::default();
        let s = step(
            &g,
            Pose::new(0.5, 0.5, 0.0),
            Action::MoveForward,
            &c,
            &mut rng,
        );
        assert!(!s.collided && (s.pose.position - Vec2::new(0.75, 0.5)).length() < 1e-6);
        let s = step(&g, s.pose, Action::TurnLeft, &c, &mut rng);
        assert!((s.pose.heading - 30f32.to_radians()).abs() < 1e-6 && s.moved == 0.0);
        let s = step(&g, s.pose, Action::TurnRight, &c, &mut rng);
        assert!(s.pose.heading.abs() < 1e-6);
        assert_eq!(
            rng,
            SimRng::new(0),
            "exact motion must not consume randomness"
        );
    }

    #[test]
    fn collisions_stop_the_agent_without_sliding() {
        let g = box_room();
        let mut rng = SimRng::new(0);
        let c = MotionConfig::default();
        // Facing the pillar from 0.25 m in front of its inflated edge (1.7 - 0.1 = 1.6).
        let start = Pose::new(1.45, 2.0, 0.0);
        let s = step(&g, start, Action::MoveForward, &c, &mut rng);
        assert!(s.collided && s.pose == start && s.moved == 0.0, "{s:?}");
        // At a slant toward the wall: no sliding along it either.
        let start = Pose::new(0.3, 2.0, 2.6);
        let s = step(&g, start, Action::MoveForward, &c, &mut rng);
        assert!(s.collided && s.pose.position == start.position);
        // STOP never moves.
        let s = step(&g, start, Action::Stop, &c, &mut rng);
        assert!(!s.collided && s.pose == start);
    }

    #[test]
    fn noise_is_seeded_and_roughly_the_configured_size() {
        let g = box_room();
        let c = MotionConfig {
            noise: Some(ActuationNoise::locobot()),
            ..MotionConfig::default()
        };
        let run = |seed| {
            let mut rng = SimRng::new(seed);
            (0..200)
                .map(|_| {
                    step(
                        &g,
                        Pose::new(0.5, 0.5, 0.0),
                        Action::MoveForward,
                        &c,
                        &mut rng,
                    )
                    .pose
                    .position
                    .x - 0.75
                })
                .collect::<Vec<f32>>()
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
        let e = run(3);
        let std = (e.iter().map(|x| x * x).sum::<f32>() / e.len() as f32).sqrt();
        assert!(std > 0.018 && std < 0.033, "forward std {std}");
    }
}
