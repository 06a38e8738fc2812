//! Goal generators, one per modality, returning raw goal data (images, labels, clips), not
//! tensors: the node's goal encoders and the trainer turn them into embeddings.

pub mod audio;
pub mod edgemap;
pub mod sketch;
pub mod view;

pub use audio::{audio_goal, AudioClip};
pub use edgemap::{edgemap, EdgeParams};
pub use sketch::{SketchBank, SketchStyle};
pub use view::{edgemap_goal, goal_view_heading, image_goal, GoalSampling};

use image::{GrayImage, RgbImage};
use serde::{Deserialize, Serialize};
use zsel_msgs::vocab::{GoalLabel, GoalModality};

/// Which goal sources (drawings, sound clips) a goal may come from; train and test never share one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GoalSplit {
    /// Sources used to train goal encoders.
    Train,
    /// Held-out sources for validation and test episodes.
    Test,
}

/// One goal as the agent is given it.
#[derive(Clone, Debug, PartialEq)]
pub enum GoalData {
    /// RGB view from the goal pose (ImageNav).
    Image(RgbImage),
    /// A category or room name (ObjectNav, RoomNav).
    Label(GoalLabel),
    /// A human sketch of the goal category, dark strokes on white.
    Sketch(GrayImage),
    /// A mono clip of the goal category's sound.
    Audio(AudioClip),
    /// Edges of the goal view, white on black (ViewNav).
    Edgemap(GrayImage),
}

impl GoalData {
    /// The modality this goal is given in.
    pub fn modality(&self) -> GoalModality {
        match self {
            GoalData::Image(_) => GoalModality::Image,
            GoalData::Label(_) => GoalModality::Label,
            GoalData::Sketch(_) => GoalModality::Sketch,
            GoalData::Audio(_) => GoalModality::Audio,
            GoalData::Edgemap(_) => GoalModality::Edgemap,
        }
    }
}

/// A label goal: the category or room name itself.
pub fn label_goal(label: GoalLabel) -> GoalData {
    GoalData::Label(label)
}

/// FNV-1a 64 with a SplitMix64 finish: a hash that is the same on every machine and Rust version,
/// used to derive seeds and splits from names and ids.
pub fn stable_hash(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h = (h ^ (h >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h = (h ^ (h >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    h ^ (h >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use zsel_msgs::vocab::{ObjectCategory, RoomType};

    #[test]
    fn stable_hash_is_fixed() {
        // Pinned values (computed independently): splits and seeds must not change between builds.
        assert_eq!(stable_hash(b"4897919444451328"), 0x517e_9b1d_15a8_69ca);
        assert_eq!(stable_hash(b""), 0xf52a_15e9_a9b5_e89b);
    }

    #[test]
    fn label_goal_round_trips_names() {
        for label in GoalLabel::all() {
            let g = label_goal(label);
            assert_eq!(g.modality(), GoalModality::Label);
            match g {
                GoalData::Label(l) => assert_eq!(GoalLabel::parse(l.name()).unwrap(), label),
                _ => unreachable!(),
            }
        }
        assert_eq!(
            label_goal(GoalLabel::Object(ObjectCategory::Tv)),
            GoalData::Label(GoalLabel::Object(ObjectCategory::Tv))
        );
        assert_eq!(GoalLabel::Room(RoomType::Kitchen).name(), "kitchen");
    }
}
