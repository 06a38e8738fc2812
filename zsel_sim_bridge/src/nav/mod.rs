//! Navigation: the occupancy grid of where the agent's centre may be (obstacles inflated by
//! its radius), geodesic distance fields and shortest paths on it, seeded sampling of
//! navigable points, and the greedy oracle follower that picks the best next discrete action.

mod geodesic;
mod grid;
mod oracle;

pub use geodesic::DistanceField;
pub use grid::{NavConfig, OccupancyGrid};
pub use oracle::OracleFollower;

#[cfg(test)]
mod tests;
