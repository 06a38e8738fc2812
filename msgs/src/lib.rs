//! zsel_msgs: ROS 2 wire types for zsel (serde structs whose CDR encoding is identical to the
//! ROS 2 messages of the same name) and the shared action / goal vocabulary.

pub mod vocab;

pub use vocab::{Action, GoalLabel, GoalModality, ObjectCategory, RoomType, UnknownName};
