//! The agent's networks in candle, mirroring the official ZER PyTorch code: ResNet9 visual
//! encoders, the GRU policy and their building blocks. Every network is built from a
//! `VarBuilder`, so it can be trained (VarMap) or loaded (safetensors) with the same names.

pub mod categorical;
pub mod goal_locator;
pub mod goal_offset;
pub mod gru;
pub mod init;
pub mod layers;
pub mod ops;
pub mod policy;
pub mod reach_head;
pub mod resnet9;
pub mod running_mean_and_var;
pub mod visual_encoder;

pub use goal_locator::{GoalLocator, Location, LOCATOR_MAP_BLOCK, LOCATOR_OUTPUTS};
pub use goal_offset::GoalOffsetHead;
pub use gru::Gru;
pub use init::{frozen_var_builder, seeded_var_builder, SplitMix64};
pub use ops::Kernels;
pub use policy::{Policy, PolicyConfig, PolicyOutput, NUM_ACTIONS};
pub use reach_head::{map_correlation, MapGrid, ReachFeatures, ReachHead, DEFAULT_MAP_BLOCK};
pub use resnet9::{ResNet9, ResNet9Config};
pub use visual_encoder::VisualEncoder;
