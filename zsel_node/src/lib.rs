//! zsel_node: the plug & play navigation agent (observation encoder f_O, one goal encoder per
//! modality, GRU policy), its model files, and the ROS 2 node around it.
//! Data flows one way: frame → encoders → policy → action.

pub mod agent;
pub mod frame;
pub mod goal;
pub mod model_files;
pub mod nn;
#[cfg(feature = "ros")]
pub mod ros;
/// rosbag2-compatible MCAP bags (the shared `zsel_record` crate).
pub use zsel_record::bag;
/// The rerun side channel (the shared `zsel_record` crate).
#[cfg(feature = "rerun")]
pub use zsel_record::viz;
