//! Where an episode has been, by dead reckoning: visits counted in 0.5 m floor cells, and the
//! cells MOVE_FORWARDs were blocked by counted heavily. The escape rule walks toward what it
//! has visited least; the policy's visit features read the same counts around it.

use std::collections::HashMap;

/// Side (m) of the floor cells visits are counted in.
const CELL_M: f32 = 0.5;
/// Distances (m) along a heading whose cells score it.
const RAY_M: [f32; 4] = [0.5, 1.0, 1.5, 2.0];
/// What a cell a MOVE_FORWARD was blocked by counts, in visits.
const BLOCKED_VISITS: u32 = 50;
/// 30° turns in a full turn.
pub const HEADINGS: usize = 12;

/// One episode's visit counts per floor cell.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VisitCounts {
    visits: HashMap<(i32, i32), u32>,
}

fn cell(x: f32, y: f32) -> (i32, i32) {
    ((x / CELL_M).floor() as i32, (y / CELL_M).floor() as i32)
}

/// The cell `d` metres from (x, y) along `heading`.
fn cell_along(x: f32, y: f32, heading: f32, d: f32) -> (i32, i32) {
    cell(x + d * heading.cos(), y + d * heading.sin())
}

impl VisitCounts {
    /// Counts a step at dead-reckoned `pose` (x, y, heading); `blocked`: the last MOVE_FORWARD
    /// did not move, so the cell it ran into counts as visited many times.
    pub fn visit(&mut self, pose: [f32; 3], blocked: bool) {
        let [x, y, heading] = pose;
        if blocked {
            // The first cell a heading's score reads (0.25 m ahead often is the agent's own).
            let ahead = cell_along(x, y, heading, RAY_M[0]);
            *self.visits.entry(ahead).or_default() += BLOCKED_VISITS;
        }
        *self.visits.entry(cell(x, y)).or_default() += 1;
    }

    /// Visits of the cell at (x, y).
    pub fn here(&self, x: f32, y: f32) -> u32 {
        self.visits.get(&cell(x, y)).copied().unwrap_or(0)
    }

    /// Visits summed over the next two metres from (x, y) along `heading`.
    pub fn along(&self, x: f32, y: f32, heading: f32) -> u32 {
        RAY_M
            .iter()
            .map(|&d| {
                let c = cell_along(x, y, heading, d);
                self.visits.get(&c).copied().unwrap_or(0)
            })
            .sum()
    }

    /// `along` for the heading `turns` 30° turns left of `heading` (negative: right).
    pub fn along_turned(&self, x: f32, y: f32, heading: f32, turns: i32) -> u32 {
        let h = heading + turns as f32 * std::f32::consts::TAU / HEADINGS as f32;
        self.along(x, y, h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_blocked_move_marks_the_cell_ahead_heavily() {
        let mut v = VisitCounts::default();
        v.visit([0.1, 0.25, 0.0], true);
        assert_eq!(v.here(0.1, 0.25), 1);
        assert_eq!(v.here(0.6, 0.25), BLOCKED_VISITS);
        // Straight on reads the marked cell; a quarter turn left does not.
        assert_eq!(v.along_turned(0.1, 0.25, 0.0, 0), BLOCKED_VISITS);
        assert_eq!(v.along_turned(0.1, 0.25, 0.0, 3), 0);
    }
}
