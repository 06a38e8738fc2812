//! The ROS 2 navigation node (feature `ros`): parameters, message conversion, the
//! DDS-free behaviour ([`Navigator`]), the optional record/rerun taps and the DDS wiring.

pub mod config;
pub mod convert;
pub mod navigator;
pub mod node;
pub mod taps;

pub use config::{declarations, NavConfig};
pub use navigator::{GoalMsg, Navigator, Output};
pub use node::{run, topics, NodeSetup};
