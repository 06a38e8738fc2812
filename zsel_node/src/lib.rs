//! zsel_node: the plug & play navigation agent (observation encoder f_O, one goal encoder per
//! modality, GRU policy), its model files, and the ROS 2 node around it.
//! Data flows one way: frame → encoders → policy → action.

pub mod agent;
pub mod bag;
pub mod frame;
pub mod goal;
pub mod model_files;
pub mod nn;
#[cfg(feature = "ros")]
pub mod ros;
#[cfg(feature = "rerun")]
pub mod viz;
