//! Escaping a place the policy keeps circling. The learned walk turns on most of its steps and
//! its failed episodes cover a few square metres of a house in 1000 steps; so once the agent
//! has stayed within `STAY_M` of one spot for `after` steps, it turns to the heading whose next
//! two metres it has visited least (by dead reckoning, cells a MOVE_FORWARD was blocked by
//! count heavily) and walks that way, then hands the moves back to the policy.

use zsel_msgs::Action;

use super::visit_counts::{VisitCounts, HEADINGS};

/// A stay ends when the agent gets this far (m) from where it began.
const STAY_M: f32 = 1.0;
/// MOVE_FORWARDs an escape walks at most.
const WALK_STEPS: u32 = 8;

/// An escape under way: turns still to make (positive: left) and MOVE_FORWARDs left.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Plan {
    turns: i32,
    walk: u32,
}

/// One episode's visit counts and escape state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Escape {
    visits: VisitCounts,
    /// Where the current stay began and how many steps it has lasted.
    stay: Option<([f32; 2], u32)>,
    plan: Option<Plan>,
}

impl Escape {
    /// Counts this step at dead-reckoned `pose` (x, y, heading) and returns the escape's move,
    /// if one is under way or the stay has lasted `after` steps; `blocked`: the last
    /// MOVE_FORWARD did not move. `None` leaves the move to the policy.
    pub fn step(&mut self, pose: [f32; 3], blocked: bool, after: u32) -> Option<Action> {
        let [x, y, heading] = pose;
        // A blocked escape walk is over.
        if blocked && self.plan.is_some_and(|p| p.turns == 0) {
            self.plan = None;
        }
        self.visits.visit(pose, blocked);
        self.stay = match self.stay {
            Some((at, n)) if (at[0] - x).hypot(at[1] - y) <= STAY_M => Some((at, n + 1)),
            _ => Some(([x, y], 0)),
        };
        if self.plan.is_none() && self.stay.is_some_and(|(_, n)| n >= after) {
            self.plan = Some(Plan {
                turns: self.least_visited_turns(x, y, heading),
                walk: WALK_STEPS,
            });
            self.stay = Some(([x, y], 0));
        }
        let plan = self.plan.as_mut()?;
        let action = if plan.turns > 0 {
            plan.turns -= 1;
            Action::TurnLeft
        } else if plan.turns < 0 {
            plan.turns += 1;
            Action::TurnRight
        } else {
            plan.walk -= 1;
            Action::MoveForward
        };
        if plan.turns == 0 && plan.walk == 0 {
            self.plan = None;
        }
        Some(action)
    }

    /// Ends an escape under way (something else takes the moves over).
    pub fn cancel(&mut self) {
        self.plan = None;
    }

    /// The signed number of 30° turns (positive: left) to the heading whose next metres hold
    /// the fewest visits; ties go to fewer turns.
    fn least_visited_turns(&self, x: f32, y: f32, heading: f32) -> i32 {
        let score = |turns: i32| self.visits.along_turned(x, y, heading, turns);
        // 0, 1, −1, 2, −2, …, 6: fewer turns first.
        let half = HEADINGS as i32 / 2;
        let order = (0..=half).flat_map(|k| {
            if k == 0 || k == half {
                vec![k]
            } else {
                vec![k, -k]
            }
        });
        order
            .min_by_key(|&t| (score(t), t.unsigned_abs()))
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Action::{MoveForward as F, TurnRight as R};

    #[test]
    fn a_short_stay_leaves_the_moves_to_the_policy() {
        let mut e = Escape::default();
        for _ in 0..5 {
            assert_eq!(e.step([0.0, 0.0, 0.0], false, 10), None);
        }
        assert!(e.plan.is_none());
    }

    #[test]
    fn a_long_stay_walks_off_toward_the_least_visited_side() {
        let mut e = Escape::default();
        // Come from +x, then on the spot facing +x: the cells ahead were visited.
        for k in 0..4 {
            e.step([2.0 - 0.5 * k as f32, 0.1, 0.0], false, 100);
        }
        let mut moves = Vec::new();
        for _ in 0..11 {
            if let Some(a) = e.step([0.1, 0.1, 0.0], false, 10) {
                moves.push(a);
            }
        }
        // Ahead (and 30° left of it, through the cell at x 0.5) is visited, 30° right is
        // not: one turn that way, then the walk.
        assert_eq!(moves, [R, F], "{moves:?}");
    }

    #[test]
    fn a_blocked_escape_walk_ends_it() {
        let mut e = Escape::default();
        let here = [0.0, 0.0, 0.0];
        // Nothing visited around: the escape walks straight on at once.
        assert_eq!(e.step(here, false, 2), None);
        assert_eq!(e.step(here, false, 2), None);
        assert_eq!(e.step(here, false, 2), Some(F));
        assert!(e.plan.is_some());
        // The walk runs into something: the policy has the moves again.
        assert_eq!(e.step(here, true, 2), None);
        assert!(e.plan.is_none());
    }

    #[test]
    fn a_blocked_move_steers_the_next_escape_off_that_heading() {
        let mut e = Escape::default();
        // Facing +x 0.1 m into a cell, bumping into something ahead (0.25 m on is still
        // this cell).
        let here = [0.1, 0.25, 0.0];
        assert_eq!(e.step(here, true, 100), None);
        // The cell the bump marked is the one the straight-on heading reads first, so the
        // escape turns away from it: 30° right reads that cell too, 30° left does not.
        assert_eq!(e.least_visited_turns(0.1, 0.25, 0.0), 1);
    }
}
