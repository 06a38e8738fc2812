//! The policy's visit features: how often the episode has stood in the floor cells around the
//! agent, by dead reckoning. A GRU over views cannot tell a room it has searched from one it
//! has not, and the learned walk searches by turning on the spot; with these counts as inputs
//! PPO (with its coverage bonus) can learn to walk toward new ground. The features are the
//! same at training and at run time: both dead-reckon the executed actions and take a
//! MOVE_FORWARD whose view did not change as blocked.

use zsel_msgs::Action;

use super::goal_memory::GoalMemory;
use super::visit_counts::{VisitCounts, HEADINGS};

/// Features per step: visits over the next 2 m at each of the 12 headings (ahead first, then
/// 30°, 60°, … to the left), visits of the agent's own cell, and whether the last move was
/// blocked.
pub const VISIT_FEATURES: usize = HEADINGS + 2;

/// Relative change of the observation embedding under which a MOVE_FORWARD counts as blocked.
const UNCHANGED: f32 = 0.01;

/// Where in its 0.5 m cell the episode starts (m, along both axes).
const START_IN_CELL_M: f32 = 0.25;

/// Visit counts on the scale of the policy's other inputs (0 → 0, 1 → 0.23, 50 → 1.3).
fn squash(visits: u32) -> f32 {
    (visits as f32).ln_1p() / 3.0
}

/// Whether the view `b` is (nearly) the view `a`.
pub fn view_unchanged(a: &[f32], b: &[f32]) -> bool {
    let diff: f32 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    let norm: f32 = a.iter().map(|x| x * x).sum();
    diff.sqrt() <= UNCHANGED * norm.sqrt() + 1e-6
}

/// One episode's dead-reckoned pose, visit counts and last view.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VisitFeatures {
    pose: GoalMemory,
    visits: VisitCounts,
    last_obs: Option<Vec<f32>>,
}

impl VisitFeatures {
    /// Counts this step and returns its features. `previous`: the action executed before this
    /// step's observation embedding `obs` (None: the episode's first step, which starts over).
    pub fn step(&mut self, previous: Option<Action>, obs: &[f32]) -> [f32; VISIT_FEATURES] {
        if previous.is_none() {
            *self = VisitFeatures::default();
        }
        let blocked = previous == Some(Action::MoveForward)
            && self
                .last_obs
                .as_deref()
                .is_some_and(|l| view_unchanged(l, obs));
        self.pose.moved(previous, blocked);
        // The start in the middle of its cell: walks along the start's axes stay off cell edges.
        let [x, y, heading] = self.pose.pose();
        let pose = [x + START_IN_CELL_M, y + START_IN_CELL_M, heading];
        self.visits.visit(pose, blocked);
        self.last_obs = Some(obs.to_vec());
        let [x, y, heading] = pose;
        let mut f = [0f32; VISIT_FEATURES];
        for (k, v) in f.iter_mut().take(HEADINGS).enumerate() {
            *v = squash(self.visits.along_turned(x, y, heading, k as i32));
        }
        f[HEADINGS] = squash(self.visits.here(x, y));
        f[HEADINGS + 1] = blocked as u32 as f32;
        f
    }
}

/// Rows of `obs` (`e` values each, one per episode) with this step's visit features appended:
/// steps each `visits[i]` with `previous[i]`, episode i's executed action (None: it starts).
pub fn step_and_append(
    visits: &mut [VisitFeatures],
    obs: &[f32],
    e: usize,
    previous: &[Option<Action>],
) -> Vec<f32> {
    let features: Vec<_> = visits
        .iter_mut()
        .zip(obs.chunks(e))
        .zip(previous)
        .map(|((v, row), p)| v.step(*p, row))
        .collect();
    append_features(obs, e, &features)
}

/// Rows of `obs` (`e` values each) with each row's `extra` features appended.
fn append_features(obs: &[f32], e: usize, extra: &[[f32; VISIT_FEATURES]]) -> Vec<f32> {
    let mut out = Vec::with_capacity(extra.len() * (e + VISIT_FEATURES));
    for (row, f) in obs.chunks(e).zip(extra) {
        out.extend_from_slice(row);
        out.extend_from_slice(f);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use Action::{MoveForward as F, TurnLeft as L};

    #[test]
    fn walking_back_reads_the_cells_walked() {
        let mut v = VisitFeatures::default();
        let views = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [2.0, 1.0], [2.0, 3.0]];
        let f0 = v.step(None, &views[0]);
        // Nothing visited around yet but the agent's own cell.
        assert!(f0[..HEADINGS].iter().all(|&x| x == 0.0), "{f0:?}");
        assert_eq!(f0[HEADINGS], squash(1));
        // Four steps forward (each with a new view): 1 m walked along +x.
        for w in &views[1..] {
            v.step(Some(F), w);
        }
        // Half a turn: the cells walked are ahead now.
        let mut f = [0f32; VISIT_FEATURES];
        for _ in 0..6 {
            f = v.step(Some(L), &views[4]);
        }
        assert!(f[0] > 0.0, "{f:?}");
        assert_eq!(f[6], 0.0, "behind (the old ahead) is new ground: {f:?}");
        assert_eq!(f[HEADINGS + 1], 0.0);
    }

    #[test]
    fn a_forward_move_that_leaves_the_view_as_it_was_is_blocked() {
        let mut v = VisitFeatures::default();
        v.step(None, &[1.0, 2.0]);
        let f = v.step(Some(F), &[1.0, 2.0]);
        assert_eq!(f[HEADINGS + 1], 1.0);
        assert!(f[0] > 1.0, "the blocked cell ahead counts heavily: {f:?}");
        // A turn that leaves the view as it was is just a turn.
        let f = v.step(Some(L), &[1.0, 2.0]);
        assert_eq!(f[HEADINGS + 1], 0.0);
        // A new episode forgets it all.
        let f = v.step(None, &[5.0, 2.0]);
        assert_eq!(f[0], 0.0);
    }

    #[test]
    fn features_append_to_each_row() {
        let extra = [[1.0; VISIT_FEATURES], [2.0; VISIT_FEATURES]];
        let out = append_features(&[0.5, 0.6, 0.7, 0.8], 2, &extra);
        assert_eq!(out.len(), 2 * (2 + VISIT_FEATURES));
        assert_eq!(&out[..3], &[0.5, 0.6, 1.0]);
        assert_eq!(out[2 + VISIT_FEATURES], 0.7);
        assert_eq!(*out.last().unwrap(), 2.0);
    }
}
