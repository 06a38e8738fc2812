//! Goal memory: where the goal-offset head has put the goal, kept in the episode's own frame
//! by dead reckoning the agent's moves, so that homing goes on walking there when the goal
//! leaves the view (a turn toward it, an occluder) and averages the head's coarse guesses
//! instead of following each one. Without motion noise a 30° turn is exact and a MOVE_FORWARD
//! moves 0.25 m unless it is blocked, which the unchanged view tells.

use zsel_msgs::Action;

/// One MOVE_FORWARD (m).
const FORWARD_M: f32 = 0.25;
/// One turn (rad).
const TURN_RAD: f32 = std::f32::consts::PI / 6.0;
/// How much of its weight a sighting keeps per step: newer guesses, made nearer the goal,
/// count for more.
const DECAY: f32 = 0.9;

/// A remembered goal, in the episode's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Sighting {
    /// Where (x, y) the goal is put, metres.
    at: [f32; 2],
    /// The sightings' total weight, decayed.
    weight: f32,
    /// Steps since the last sighting.
    age: u32,
}

/// One episode's dead-reckoned pose and remembered goal.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GoalMemory {
    /// Position (x, y) in metres and heading in radians, from the episode's start.
    pose: [f32; 3],
    goal: Option<Sighting>,
}

impl GoalMemory {
    /// Carries out `previous` on the dead-reckoned pose; `blocked`: it was a MOVE_FORWARD
    /// that did not move. Each call is one step older for the remembered goal.
    pub fn moved(&mut self, previous: Option<Action>, blocked: bool) {
        let [x, y, heading] = &mut self.pose;
        match previous {
            Some(Action::MoveForward) if !blocked => {
                *x += FORWARD_M * heading.cos();
                *y += FORWARD_M * heading.sin();
            }
            Some(Action::TurnLeft) => *heading += TURN_RAD,
            Some(Action::TurnRight) => *heading -= TURN_RAD,
            _ => {}
        }
        if let Some(g) = &mut self.goal {
            g.age += 1;
            g.weight *= DECAY;
        }
    }

    /// Adds a sighting: the goal `offset` = [metres ahead, metres to the left] of the current
    /// pose, weighed by `weight` (the reach head's probability).
    pub fn saw(&mut self, offset: [f32; 2], weight: f32) {
        let [x, y, heading] = self.pose;
        let (s, c) = heading.sin_cos();
        let [ahead, left] = offset;
        let at = [x + ahead * c - left * s, y + ahead * s + left * c];
        let weight = weight.max(f32::MIN_POSITIVE);
        self.goal = Some(match self.goal {
            None => Sighting { at, weight, age: 0 },
            Some(g) => {
                let total = g.weight + weight;
                let mix = |old: f32, new: f32| (old * g.weight + new * weight) / total;
                Sighting {
                    at: [mix(g.at[0], at[0]), mix(g.at[1], at[1])],
                    weight: total,
                    age: 0,
                }
            }
        });
    }

    /// Where the remembered goal lies from the current pose ([metres ahead, metres to the
    /// left]), if it was last seen at most `keep` steps ago.
    pub fn offset(&self, keep: u32) -> Option<[f32; 2]> {
        let g = self.goal.filter(|g| g.age <= keep)?;
        let [x, y, heading] = self.pose;
        let (dx, dy) = (g.at[0] - x, g.at[1] - y);
        let (s, c) = heading.sin_cos();
        Some([dx * c + dy * s, -dx * s + dy * c])
    }

    /// The dead-reckoned position (x, y, m) and heading (rad) from the episode's start.
    pub fn pose(&self) -> [f32; 3] {
        self.pose
    }

    /// The remembered goal's total weight (decayed) and the steps since it was last seen.
    pub fn sighting(&self) -> Option<(f32, u32)> {
        self.goal.map(|g| (g.weight, g.age))
    }

    /// Drops the remembered goal (homing has walked to it).
    pub fn forget(&mut self) {
        self.goal = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Action::{MoveForward as F, TurnLeft as L, TurnRight as R};

    fn near(a: [f32; 2], b: [f32; 2]) -> bool {
        (a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4
    }

    #[test]
    fn a_sighting_stays_put_while_the_agent_turns_and_walks() {
        let mut m = GoalMemory::default();
        assert_eq!(m.offset(10), None);
        m.saw([2.0, 0.0], 0.5);
        assert!(near(m.offset(10).unwrap(), [2.0, 0.0]));
        // A quarter turn left puts the goal on the right.
        for _ in 0..3 {
            m.moved(Some(L), false);
        }
        assert!(near(m.offset(10).unwrap(), [0.0, -2.0]));
        // Back, and four steps forward: half way there. A blocked step does not count.
        for a in [R, R, R, F, F, F, F] {
            m.moved(Some(a), false);
        }
        m.moved(Some(F), true);
        assert!(near(m.offset(11).unwrap(), [1.0, 0.0]));
        // Eleven steps old: too old for a memory of ten; forgotten: none at all.
        assert_eq!(m.offset(10), None);
        m.forget();
        assert_eq!(m.offset(100), None);
    }

    #[test]
    fn sightings_average_by_weight_and_newer_ones_count_more() {
        let mut m = GoalMemory::default();
        m.saw([2.0, 1.0], 0.5);
        m.saw([2.0, -1.0], 0.5);
        assert!(near(m.offset(0).unwrap(), [2.0, 0.0]));
        let mut aged = GoalMemory::default();
        aged.saw([2.0, 1.0], 0.5);
        aged.moved(None, false);
        aged.saw([2.0, -1.0], 0.5);
        let [_, left] = aged.offset(0).unwrap();
        assert!(left < 0.0, "{left}");
    }
}
