//! zsel_sim_bridge: a fast, deterministic, procedurally generated indoor simulator standing in
//! for Habitat — houses, rendering, navigation, tasks, goals, metrics and vectorized
//! environments — usable without ROS. The `zsel_sim_bridge` binary wraps it as a ROS 2 node.

pub mod data_dir;
pub mod env;
pub mod export;
pub mod goal;
pub mod metrics;
pub mod motion;
pub mod nav;
pub mod render;
pub mod scene;
pub mod task;
pub mod vec_env;
