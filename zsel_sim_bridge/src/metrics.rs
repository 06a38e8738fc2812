//! Navigation metrics (Success, SPL, SoftSPL, distance to goal, view angle) and the two training
//! rewards — distance-to-goal and the paper's view reward — computed as the official code does
//! (habitat-lab's `nav.py` measures and the paper's `xenv/measures.py`, `common/environments.py`).

use serde::{Deserialize, Serialize};
use std::f32::consts::PI;

/// Geodesic distance (m) under which STOP counts as success (`TASK.SUCCESS_DISTANCE`).
pub const SUCCESS_DISTANCE: f32 = 1.0;
/// Angle (degrees) under which the agent's heading matches the goal view (`VIEW_MATCH.ANGLE_THRESHOLD`).
pub const VIEW_ANGLE_THRESHOLD_DEG: f32 = 25.0;
/// Share of the success bonus paid only for a matching view (`VIEW_MATCH.VIEW_WEIGHT`).
pub const VIEW_WEIGHT: f32 = 0.5;
/// Reward added every step (`RL.SLACK_REWARD`).
pub const SLACK_REWARD: f32 = -0.01;
/// Scale of the success measure added on success (`RL.SUCCESS_REWARD`).
pub const SUCCESS_REWARD: f32 = 10.0;

/// Smallest absolute angle (radians, in [0, π]) between two headings given in radians; for yaw-only
/// rotations this equals habitat's `angle_between_quaternions`.
pub fn heading_difference(a: f32, b: f32) -> f32 {
    let d = (a - b).rem_euclid(2.0 * PI);
    if d > PI {
        2.0 * PI - d
    } else {
        d
    }
}

/// Success weighted by Path Length: `S · d0 / max(d0, L)` (Anderson et al. 2018).
pub fn spl(success: bool, start_distance: f32, path_length: f32) -> f32 {
    if !success {
        return 0.0;
    }
    let denom = start_distance.max(path_length);
    if denom <= 0.0 {
        1.0
    } else {
        start_distance / denom
    }
}

/// SoftSPL as habitat computes it: `max(0, 1 − d/d0) · d0 / max(d0, L)`, whether or not STOP was called.
pub fn soft_spl(start_distance: f32, distance_to_goal: f32, path_length: f32) -> f32 {
    if start_distance <= 0.0 {
        return if distance_to_goal <= 0.0 { 1.0 } else { 0.0 };
    }
    let soft_success = (1.0 - distance_to_goal / start_distance).max(0.0);
    soft_success * start_distance / start_distance.max(path_length)
}

/// The paper's `DistanceToView` measure M: geodesic distance plus the view angle (radians) once
/// within [`SUCCESS_DISTANCE`], else plus π. A task without goal views (ObjectNav, RoomNav) passes
/// `None` and always adds π, as the official code does.
pub fn distance_to_view(distance_to_goal: f32, view_angle: Option<f32>) -> f32 {
    let angle = match view_angle {
        Some(theta) if distance_to_goal <= SUCCESS_DISTANCE => theta.abs(),
        _ => PI,
    };
    distance_to_goal + angle
}

/// The paper's `ViewMatch` measure: `success · (0.5 + 0.5·[θ ≤ 25°])`; without goal views a
/// successful episode scores 1.
pub fn view_match(success: bool, distance_to_goal: f32, view_angle: Option<f32>) -> f32 {
    if !success || distance_to_goal > SUCCESS_DISTANCE {
        return 0.0;
    }
    match view_angle {
        Some(theta) => {
            let matched = theta.abs() <= VIEW_ANGLE_THRESHOLD_DEG.to_radians();
            (1.0 - VIEW_WEIGHT) + if matched { VIEW_WEIGHT } else { 0.0 }
        }
        None => 1.0,
    }
}

/// The `ViewAngle` metric in degrees: the angle to the goal view at a successful stop, else 180.
pub fn view_angle_metric_deg(success: bool, view_angle: Option<f32>) -> f32 {
    match (success, view_angle) {
        (true, Some(theta)) => theta.abs().to_degrees(),
        _ => 180.0,
    }
}

/// What one step leaves behind, the input of every measure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepState {
    /// Geodesic distance (m) from the agent to the goal (0 inside a goal region).
    pub distance_to_goal: f32,
    /// Angle (radians) between the agent's heading and the nearest goal view; `None` for goals
    /// without views.
    pub view_angle: Option<f32>,
    /// Whether the episode succeeded (STOP called where the task counts success).
    pub success: bool,
}

/// Which training reward an environment pays.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RewardKind {
    /// `−0.01 + (d_{t−1} − d_t) + 10·success` (the official default measure, `distance_to_goal`).
    DistanceToGoal,
    /// The paper's view reward: `−0.01 + (M_{t−1} − M_t) + 10·view_match`.
    #[default]
    View,
}

impl RewardKind {
    /// The potential this reward differences between steps.
    pub fn measure(self, state: &StepState) -> f32 {
        match self {
            RewardKind::DistanceToGoal => state.distance_to_goal,
            RewardKind::View => distance_to_view(state.distance_to_goal, state.view_angle),
        }
    }

    /// The success measure scaled by [`SUCCESS_REWARD`].
    pub fn success_measure(self, state: &StepState) -> f32 {
        match self {
            RewardKind::DistanceToGoal => {
                if state.success {
                    1.0
                } else {
                    0.0
                }
            }
            RewardKind::View => view_match(state.success, state.distance_to_goal, state.view_angle),
        }
    }
}

/// Pays a [`RewardKind`] step by step, remembering the previous measure as `NavRLEnvX` does.
#[derive(Clone, Debug)]
pub struct RewardTracker {
    kind: RewardKind,
    previous_measure: f32,
}

impl RewardTracker {
    /// Starts an episode from its initial state (`NavRLEnvX.reset`).
    pub fn new(kind: RewardKind, initial: &StepState) -> Self {
        RewardTracker {
            kind,
            previous_measure: kind.measure(initial),
        }
    }

    /// The reward for the step that led to `state` (`NavRLEnvX.get_reward`).
    pub fn step(&mut self, state: &StepState) -> f32 {
        let current = self.kind.measure(state);
        let mut reward = SLACK_REWARD + (self.previous_measure - current);
        self.previous_measure = current;
        let success = self.kind.success_measure(state);
        if success != 0.0 {
            reward += success * SUCCESS_REWARD;
        }
        reward
    }

    /// Which reward this tracker pays.
    pub fn kind(&self) -> RewardKind {
        self.kind
    }
}

/// The end-of-episode numbers an evaluation reports.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// 1 if the agent called STOP where the task counts success.
    pub success: bool,
    /// Success weighted by path length.
    pub spl: f32,
    /// SoftSPL.
    pub soft_spl: f32,
    /// Geodesic distance (m) to the goal at the end.
    pub distance_to_goal: f32,
    /// Angle (degrees) to the goal view at a successful stop, else 180.
    pub view_angle_deg: f32,
    /// The view-match measure at the end.
    pub view_match: f32,
    /// Steps taken, STOP included.
    pub steps: u32,
    /// Length (m) the agent travelled.
    pub path_length: f32,
    /// Geodesic distance (m) from the start to the goal.
    pub start_distance: f32,
}

impl EpisodeMetrics {
    /// Computes every metric from an episode's final state and its path.
    pub fn from_final(
        state: &StepState,
        start_distance: f32,
        path_length: f32,
        steps: u32,
    ) -> Self {
        EpisodeMetrics {
            success: state.success,
            spl: spl(state.success, start_distance, path_length),
            soft_spl: soft_spl(start_distance, state.distance_to_goal, path_length),
            distance_to_goal: state.distance_to_goal,
            view_angle_deg: view_angle_metric_deg(state.success, state.view_angle),
            view_match: view_match(state.success, state.distance_to_goal, state.view_angle),
            steps,
            path_length,
            start_distance,
        }
    }
}

/// Means of [`EpisodeMetrics`] over many episodes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MetricSummary {
    /// Number of episodes averaged.
    pub episodes: usize,
    /// Mean success rate.
    pub success: f32,
    /// Mean SPL.
    pub spl: f32,
    /// Mean SoftSPL.
    pub soft_spl: f32,
    /// Mean final distance to goal (m).
    pub distance_to_goal: f32,
    /// Mean final view angle (degrees).
    pub view_angle_deg: f32,
    /// Mean steps taken.
    pub steps: f32,
}

impl MetricSummary {
    /// Averages a set of episode results; an empty set gives all zeros.
    pub fn of(results: &[EpisodeMetrics]) -> Self {
        let n = results.len();
        if n == 0 {
            return MetricSummary::default();
        }
        let mean =
            |f: &dyn Fn(&EpisodeMetrics) -> f32| results.iter().map(f).sum::<f32>() / n as f32;
        MetricSummary {
            episodes: n,
            success: mean(&|m| if m.success { 1.0 } else { 0.0 }),
            spl: mean(&|m| m.spl),
            soft_spl: mean(&|m| m.soft_spl),
            distance_to_goal: mean(&|m| m.distance_to_goal),
            view_angle_deg: mean(&|m| m.view_angle_deg),
            steps: mean(&|m| m.steps as f32),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() < 1e-5
    }

    #[test]
    fn heading_difference_wraps() {
        assert!(close(heading_difference(0.1, -0.1), 0.2));
        assert!(close(heading_difference(PI - 0.1, -PI + 0.1), 0.2));
        assert!(close(heading_difference(0.0, PI), PI));
        assert!(close(heading_difference(7.0 * PI / 2.0, 0.0), PI / 2.0));
    }

    #[test]
    fn spl_cases() {
        assert_eq!(spl(false, 4.0, 4.0), 0.0);
        assert!(close(spl(true, 4.0, 4.0), 1.0));
        assert!(close(spl(true, 4.0, 8.0), 0.5));
        // A path shorter than d0 (stopped inside the 1 m radius) still scores 1, not more.
        assert!(close(spl(true, 4.0, 3.2), 1.0));
    }

    #[test]
    fn soft_spl_cases() {
        // Halfway there on a straight line.
        assert!(close(soft_spl(4.0, 2.0, 2.0), 0.5));
        // Arrived, but by a path twice too long.
        assert!(close(soft_spl(4.0, 0.0, 8.0), 0.5));
        // Further away than at the start: zero, not negative.
        assert_eq!(soft_spl(4.0, 6.0, 3.0), 0.0);
    }

    #[test]
    fn distance_to_view_adds_angle_only_near_goal() {
        assert!(close(distance_to_view(3.0, Some(0.2)), 3.0 + PI));
        assert!(close(distance_to_view(0.8, Some(0.2)), 1.0));
        assert!(close(distance_to_view(1.0, Some(0.5)), 1.5)); // `<=` as in the official code
        assert!(close(distance_to_view(0.5, None), 0.5 + PI));
    }

    #[test]
    fn view_match_cases() {
        let deg = |d: f32| d.to_radians();
        assert_eq!(view_match(false, 0.5, Some(0.0)), 0.0);
        assert!(close(view_match(true, 0.5, Some(deg(10.0))), 1.0));
        assert!(close(view_match(true, 0.5, Some(deg(25.0))), 1.0));
        assert!(close(view_match(true, 0.5, Some(deg(40.0))), 0.5));
        assert!(close(view_match(true, 0.5, None), 1.0));
        assert_eq!(view_angle_metric_deg(false, Some(0.1)), 180.0);
        assert!(close(view_angle_metric_deg(true, Some(deg(30.0))), 30.0));
    }

    #[test]
    fn view_reward_by_hand() {
        let s0 = StepState {
            distance_to_goal: 1.5,
            view_angle: Some(1.0),
            success: false,
        };
        let mut r = RewardTracker::new(RewardKind::View, &s0);
        // Forward 0.25 m, still outside 1 m: M goes 1.5+π → 1.25+π.
        let s1 = StepState {
            distance_to_goal: 1.25,
            view_angle: Some(1.0),
            success: false,
        };
        assert!(close(r.step(&s1), -0.01 + 0.25));
        // Crossing into 1 m: M drops from 1.25+π to 1.0+1.0 (the angle replaces π).
        let s2 = StepState {
            distance_to_goal: 1.0,
            view_angle: Some(1.0),
            success: false,
        };
        assert!(close(r.step(&s2), -0.01 + (1.25 + PI - 2.0)));
        // Turn 30° toward the view: M drops by 30° in radians.
        let theta = 1.0 - 30f32.to_radians();
        let s3 = StepState {
            distance_to_goal: 1.0,
            view_angle: Some(theta),
            success: false,
        };
        assert!(close(r.step(&s3), -0.01 + 30f32.to_radians()));
        // STOP with the view 27° off: success, but no view bonus (half of 10).
        let s4 = StepState {
            distance_to_goal: 1.0,
            view_angle: Some(theta),
            success: true,
        };
        assert!(close(r.step(&s4), -0.01 + 5.0));
    }

    #[test]
    fn view_reward_full_bonus_when_view_matches() {
        let s0 = StepState {
            distance_to_goal: 0.5,
            view_angle: Some(0.3),
            success: false,
        };
        let mut r = RewardTracker::new(RewardKind::View, &s0);
        let s1 = StepState {
            distance_to_goal: 0.5,
            view_angle: Some(0.3),
            success: true,
        };
        assert!(close(r.step(&s1), -0.01 + 10.0));
    }

    #[test]
    fn dtg_reward_by_hand() {
        let s0 = StepState {
            distance_to_goal: 3.0,
            view_angle: None,
            success: false,
        };
        let mut r = RewardTracker::new(RewardKind::DistanceToGoal, &s0);
        let s1 = StepState {
            distance_to_goal: 3.25,
            view_angle: None,
            success: false,
        };
        assert!(close(r.step(&s1), -0.01 - 0.25));
        let s2 = StepState {
            distance_to_goal: 0.75,
            view_angle: None,
            success: true,
        };
        assert!(close(r.step(&s2), -0.01 + 2.5 + 10.0));
    }

    #[test]
    fn episode_metrics_and_summary() {
        let end = StepState {
            distance_to_goal: 0.6,
            view_angle: Some(0.1),
            success: true,
        };
        let m = EpisodeMetrics::from_final(&end, 4.0, 5.0, 23);
        assert!(close(m.spl, 0.8));
        assert!(close(m.soft_spl, (1.0 - 0.6 / 4.0) * 0.8));
        assert!(close(m.view_angle_deg, 0.1f32.to_degrees()));
        let fail = EpisodeMetrics::from_final(
            &StepState {
                distance_to_goal: 3.0,
                view_angle: Some(0.1),
                success: false,
            },
            4.0,
            2.0,
            500,
        );
        let s = MetricSummary::of(&[m, fail]);
        assert_eq!(s.episodes, 2);
        assert!(close(s.success, 0.5));
        assert!(close(s.spl, 0.4));
        assert!(close(s.view_angle_deg, (m.view_angle_deg + 180.0) / 2.0));
    }
}
