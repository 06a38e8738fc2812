//! The greedy oracle follower: from the geodesic distance field, choose among the twelve
//! headings reachable by turning the one whose forward step lowers the distance most, turn
//! toward it or step; STOP within the stop distance. Used for imitation learning, tests and the
//! SPL upper bound. A short look-ahead search gets it out of the rare spot where no single
//! step helps.

use super::geodesic::DistanceField;
use super::grid::OccupancyGrid;
use crate::motion::MotionConfig;
use crate::scene::{rotate, Pose};
use glam::Vec2;
use zsel_msgs::vocab::Action;

/// Greedy shortest-path follower over the discrete action set (exact, noise-free motion).
#[derive(Clone, Copy, Debug)]
pub struct OracleFollower {
    /// Step sizes (noise is ignored: the oracle plans as if motion were exact).
    pub motion: MotionConfig,
    /// STOP once the goal field's distance is at most this (metres).
    pub stop_distance: f32,
}

impl OracleFollower {
    /// A follower with the given step sizes and stop distance.
    pub fn new(motion: MotionConfig, stop_distance: f32) -> OracleFollower {
        OracleFollower {
            motion,
            stop_distance,
        }
    }

    fn forward_target(&self, grid: &OccupancyGrid, p: Vec2, heading: f32) -> Option<Vec2> {
        let q = p + rotate(Vec2::new(self.motion.forward_step_m, 0.0), heading);
        grid.is_segment_free(p, q).then_some(q)
    }

    /// The best next action from `pose` toward the goals of `field`.
    pub fn next_action(&self, grid: &OccupancyGrid, field: &DistanceField, pose: Pose) -> Action {
        let Some(here) = field.distance(pose.position) else {
            return Action::Stop;
        };
        if here <= self.stop_distance {
            return Action::Stop;
        }
        let turn = self.motion.turn_angle();
        let n = ((std::f32::consts::TAU / turn).round() as i32).max(1);
        // Candidate headings k turns away (k > 0 left); ties go to fewer turns, then left.
        let mut best: Option<(f32, i32)> = None;
        let mut ks = vec![0];
        for m in 1..=n / 2 {
            ks.push(m);
            if !(n % 2 == 0 && m == n / 2) {
                ks.push(-m);
            }
        }
        for k in ks {
            let h = pose.heading + k as f32 * turn;
            let Some(q) = self.forward_target(grid, pose.position, h) else {
                continue;
            };
            let Some(d) = field.distance(q) else { continue };
            let score = d + 1e-3 * k.abs() as f32;
            if best.is_none_or(|(b, _)| score < b) {
                best = Some((score, k));
            }
        }
        match best {
            Some((score, k)) if score < here - 1e-3 => turn_toward(k),
            _ => match self.search(grid, field, pose, here) {
                Some(k) => turn_toward(k),
                None => Action::Stop,
            },
        }
    }

    /// Breadth-first look-ahead over up to three forward steps at any headings; returns the
    /// heading offset (in turns) of the first step of the best sequence that lowers the distance.
    fn search(
        &self,
        grid: &OccupancyGrid,
        field: &DistanceField,
        pose: Pose,
        here: f32,
    ) -> Option<i32> {
        let turn = self.motion.turn_angle();
        let n = ((std::f32::consts::TAU / turn).round() as i32).max(1);
        let mut frontier: Vec<(Vec2, i32)> = vec![(pose.position, 0)];
        let mut best: Option<(f32, i32)> = None;
        for depth in 0..3 {
            let mut next = Vec::new();
            for &(p, first) in &frontier {
                for k in 0..n {
                    let h = pose.heading + k as f32 * turn;
                    let Some(q) = self.forward_target(grid, p, h) else {
                        continue;
                    };
                    let Some(d) = field.distance(q) else { continue };
                    let k_signed = if k > n / 2 { k - n } else { k };
                    let first = if depth == 0 { k_signed } else { first };
                    if d < here - 1e-3 && best.is_none_or(|(b, _)| d < b) {
                        best = Some((d, first));
                    }
                    next.push((q, first));
                }
            }
            if best.is_some() {
                break;
            }
            next.sort_by(|a, b| {
                field
                    .distance(a.0)
                    .unwrap_or(f32::INFINITY)
                    .total_cmp(&field.distance(b.0).unwrap_or(f32::INFINITY))
            });
            next.truncate(64);
            frontier = next;
        }
        best.map(|(_, k)| k)
    }
}

fn turn_toward(k: i32) -> Action {
    match k.cmp(&0) {
        std::cmp::Ordering::Equal => Action::MoveForward,
        std::cmp::Ordering::Greater => Action::TurnLeft,
        std::cmp::Ordering::Less => Action::TurnRight,
    }
}
