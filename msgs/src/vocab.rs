//! The shared vocabulary of zsel: discrete actions, goal modalities, object categories and
//! room types. Simulator, node and trainer all speak these, so they live beside the wire types.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A discrete navigation action; the numeric id is the policy's output index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Action {
    Stop = 0,
    MoveForward = 1,
    TurnLeft = 2,
    TurnRight = 3,
}

impl Action {
    /// All actions in policy-output order.
    pub const ALL: [Action; 4] = [
        Action::Stop,
        Action::MoveForward,
        Action::TurnLeft,
        Action::TurnRight,
    ];

    /// The policy-output index (also the `action` field of NavAction).
    pub fn id(self) -> u8 {
        self as u8
    }

    /// The action with this id, or `None` for an id outside 0..4.
    pub fn from_id(id: u8) -> Option<Action> {
        Action::ALL.get(id as usize).copied()
    }

    /// Upper-snake name as published in NavAction (`STOP`, `MOVE_FORWARD`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Action::Stop => "STOP",
            Action::MoveForward => "MOVE_FORWARD",
            Action::TurnLeft => "TURN_LEFT",
            Action::TurnRight => "TURN_RIGHT",
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// How a goal is given to the agent; each has its own goal topic and goal encoder.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GoalModality {
    Image,
    Label,
    Sketch,
    Audio,
    Edgemap,
}

impl GoalModality {
    /// All modalities.
    pub const ALL: [GoalModality; 5] = [
        GoalModality::Image,
        GoalModality::Label,
        GoalModality::Sketch,
        GoalModality::Audio,
        GoalModality::Edgemap,
    ];

    /// Lower-case name used in topics (`goal/<name>`), files and messages.
    pub fn name(self) -> &'static str {
        match self {
            GoalModality::Image => "image",
            GoalModality::Label => "label",
            GoalModality::Sketch => "sketch",
            GoalModality::Audio => "audio",
            GoalModality::Edgemap => "edgemap",
        }
    }

    /// Parses a modality name; the error lists the known ones.
    pub fn parse(name: &str) -> Result<GoalModality, UnknownName> {
        let key = name.trim().to_ascii_lowercase();
        GoalModality::ALL
            .into_iter()
            .find(|m| m.name() == key)
            .ok_or_else(|| {
                UnknownName::new(
                    "goal modality",
                    name,
                    GoalModality::ALL.iter().map(|m| m.name()),
                )
            })
    }
}

impl fmt::Display for GoalModality {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The six ObjectNav goal categories.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectCategory {
    Bed,
    Chair,
    Couch,
    PottedPlant,
    Toilet,
    Tv,
}

impl ObjectCategory {
    /// All goal categories, in label-vocabulary order.
    pub const ALL: [ObjectCategory; 6] = [
        ObjectCategory::Bed,
        ObjectCategory::Chair,
        ObjectCategory::Couch,
        ObjectCategory::PottedPlant,
        ObjectCategory::Toilet,
        ObjectCategory::Tv,
    ];

    /// Canonical name (`potted plant`, `tv`, ...), as a label goal says it.
    pub fn name(self) -> &'static str {
        match self {
            ObjectCategory::Bed => "bed",
            ObjectCategory::Chair => "chair",
            ObjectCategory::Couch => "couch",
            ObjectCategory::PottedPlant => "potted plant",
            ObjectCategory::Toilet => "toilet",
            ObjectCategory::Tv => "tv",
        }
    }

    /// Index in `ALL`.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Synonyms accepted besides the canonical name.
    pub fn synonyms(self) -> &'static [&'static str] {
        match self {
            ObjectCategory::Bed => &["beds", "bunk bed", "double bed"],
            ObjectCategory::Chair => &["chairs", "seat", "armchair", "stool"],
            ObjectCategory::Couch => &["sofa", "couches", "settee", "loveseat"],
            ObjectCategory::PottedPlant => &[
                "plant",
                "house plant",
                "houseplant",
                "potted_plant",
                "pot plant",
                "flower pot",
            ],
            ObjectCategory::Toilet => &["wc", "loo", "toilets", "commode"],
            ObjectCategory::Tv => &["television", "tv monitor", "tv_monitor", "telly", "tv set"],
        }
    }
}

impl fmt::Display for ObjectCategory {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The six RoomNav goal room types.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoomType {
    LivingRoom,
    Kitchen,
    Bedroom,
    Office,
    Bathroom,
    DiningRoom,
}

impl RoomType {
    /// All room types, in label-vocabulary order.
    pub const ALL: [RoomType; 6] = [
        RoomType::LivingRoom,
        RoomType::Kitchen,
        RoomType::Bedroom,
        RoomType::Office,
        RoomType::Bathroom,
        RoomType::DiningRoom,
    ];

    /// Canonical name (`living room`, `kitchen`, ...).
    pub fn name(self) -> &'static str {
        match self {
            RoomType::LivingRoom => "living room",
            RoomType::Kitchen => "kitchen",
            RoomType::Bedroom => "bedroom",
            RoomType::Office => "office",
            RoomType::Bathroom => "bathroom",
            RoomType::DiningRoom => "dining room",
        }
    }

    /// Index in `ALL`.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Synonyms accepted besides the canonical name.
    pub fn synonyms(self) -> &'static [&'static str] {
        match self {
            RoomType::LivingRoom => &[
                "living_room",
                "livingroom",
                "lounge",
                "family room",
                "sitting room",
                "den",
            ],
            RoomType::Kitchen => &["kitchens", "kitchenette"],
            RoomType::Bedroom => &["bed room", "bed_room", "sleeping room", "master bedroom"],
            RoomType::Office => &["study", "home office", "workroom"],
            RoomType::Bathroom => &[
                "restroom",
                "toilet room",
                "washroom",
                "bath room",
                "bath_room",
                "lavatory",
            ],
            RoomType::DiningRoom => &["dining_room", "diningroom", "dining area", "dining"],
        }
    }
}

impl fmt::Display for RoomType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What a label goal names: an object category (ObjectNav) or a room type (RoomNav).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalLabel {
    Object(ObjectCategory),
    Room(RoomType),
}

impl GoalLabel {
    /// Every label in vocabulary order: the 6 categories, then the 6 room types.
    pub fn all() -> Vec<GoalLabel> {
        ObjectCategory::ALL
            .into_iter()
            .map(GoalLabel::Object)
            .chain(RoomType::ALL.into_iter().map(GoalLabel::Room))
            .collect()
    }

    /// Index in `all()` (0..12), the label encoder's input id.
    pub fn index(self) -> usize {
        match self {
            GoalLabel::Object(c) => c.index(),
            GoalLabel::Room(r) => ObjectCategory::ALL.len() + r.index(),
        }
    }

    /// Canonical name.
    pub fn name(self) -> &'static str {
        match self {
            GoalLabel::Object(c) => c.name(),
            GoalLabel::Room(r) => r.name(),
        }
    }

    /// Parses a label, accepting canonical names and synonyms in any case, with `_`, `-` or
    /// spaces; an unknown label is an error listing the known ones.
    pub fn parse(text: &str) -> Result<GoalLabel, UnknownName> {
        let key = normalise(text);
        for label in GoalLabel::all() {
            let synonyms = match label {
                GoalLabel::Object(c) => c.synonyms(),
                GoalLabel::Room(r) => r.synonyms(),
            };
            if normalise(label.name()) == key || synonyms.iter().any(|s| normalise(s) == key) {
                return Ok(label);
            }
        }
        Err(UnknownName::new(
            "goal label",
            text,
            GoalLabel::all().iter().map(|l| l.name()),
        ))
    }
}

impl fmt::Display for GoalLabel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

fn normalise(text: &str) -> String {
    text.trim()
        .to_lowercase()
        .replace(['_', '-'], " ")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// A name that is not in a vocabulary; its message lists what is known.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownName {
    /// What kind of name it was (`goal label`, `goal modality`).
    pub what: &'static str,
    /// The name given.
    pub given: String,
    /// The known names.
    pub known: Vec<String>,
}

impl UnknownName {
    fn new<'a>(what: &'static str, given: &str, known: impl Iterator<Item = &'a str>) -> Self {
        UnknownName {
            what,
            given: given.to_string(),
            known: known.map(str::to_string).collect(),
        }
    }
}

impl fmt::Display for UnknownName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown {} {:?}; known: {}",
            self.what,
            self.given,
            self.known.join(", ")
        )
    }
}

impl std::error::Error for UnknownName {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_ids_round_trip() {
        for a in Action::ALL {
            assert_eq!(Action::from_id(a.id()), Some(a));
        }
        assert_eq!(Action::from_id(4), None);
        assert_eq!(Action::MoveForward.name(), "MOVE_FORWARD");
    }

    #[test]
    fn labels_parse_with_synonyms() {
        assert_eq!(
            GoalLabel::parse("Sofa").unwrap(),
            GoalLabel::Object(ObjectCategory::Couch)
        );
        assert_eq!(
            GoalLabel::parse("television").unwrap(),
            GoalLabel::Object(ObjectCategory::Tv)
        );
        assert_eq!(
            GoalLabel::parse("plant").unwrap(),
            GoalLabel::Object(ObjectCategory::PottedPlant)
        );
        assert_eq!(
            GoalLabel::parse("potted_plant").unwrap(),
            GoalLabel::Object(ObjectCategory::PottedPlant)
        );
        assert_eq!(
            GoalLabel::parse("restroom").unwrap(),
            GoalLabel::Room(RoomType::Bathroom)
        );
        assert_eq!(
            GoalLabel::parse(" Lounge ").unwrap(),
            GoalLabel::Room(RoomType::LivingRoom)
        );
        assert_eq!(
            GoalLabel::parse("living-room").unwrap(),
            GoalLabel::Room(RoomType::LivingRoom)
        );
    }

    #[test]
    fn unknown_label_lists_known_ones() {
        let err = GoalLabel::parse("spaceship").unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("spaceship")
                && msg.contains("potted plant")
                && msg.contains("dining room"),
            "{msg}"
        );
    }

    #[test]
    fn label_indices_are_dense() {
        let all = GoalLabel::all();
        assert_eq!(all.len(), 12);
        for (i, l) in all.iter().enumerate() {
            assert_eq!(l.index(), i);
        }
    }

    #[test]
    fn modality_parse() {
        assert_eq!(
            GoalModality::parse("EdgeMap").unwrap(),
            GoalModality::Edgemap
        );
        assert!(GoalModality::parse("smell")
            .unwrap_err()
            .to_string()
            .contains("audio"));
    }
}
