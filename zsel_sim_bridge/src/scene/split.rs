//! Disjoint train / val / test scene sets, as disjoint seed ranges: a house never appears in
//! two splits, as with Gibson's and MP3D's scene splits.

use serde::{Deserialize, Serialize};
use std::ops::Range;

/// Which scene set a house belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneSplit {
    Train,
    Val,
    Test,
}

impl SceneSplit {
    /// All splits.
    pub const ALL: [SceneSplit; 3] = [SceneSplit::Train, SceneSplit::Val, SceneSplit::Test];

    /// Lower-case name (`train`, `val`, `test`), as in dataset paths.
    pub fn name(self) -> &'static str {
        match self {
            SceneSplit::Train => "train",
            SceneSplit::Val => "val",
            SceneSplit::Test => "test",
        }
    }

    /// Parses a split name; the error lists the known ones.
    pub fn parse(name: &str) -> Result<SceneSplit, String> {
        SceneSplit::ALL
            .into_iter()
            .find(|s| s.name() == name.trim().to_ascii_lowercase())
            .ok_or_else(|| format!("unknown scene split {name:?}; known: train, val, test"))
    }

    /// The split whose seed range holds `seed`, if any.
    pub fn of_seed(seed: u64) -> Option<SceneSplit> {
        SceneSplit::ALL
            .into_iter()
            .find(|&s| scene_seeds(s).contains(&seed))
    }
}

impl std::fmt::Display for SceneSplit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The seeds of a split's houses: 100,000 training houses, 100 validation and 100 test houses
/// (ranges far apart so more can be added without overlap).
pub fn scene_seeds(split: SceneSplit) -> Range<u64> {
    match split {
        SceneSplit::Train => 0..100_000,
        SceneSplit::Val => 1_000_000..1_000_100,
        SceneSplit::Test => 2_000_000..2_000_100,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_are_disjoint_and_classify_their_seeds() {
        for a in SceneSplit::ALL {
            for b in SceneSplit::ALL {
                if a != b {
                    let (ra, rb) = (scene_seeds(a), scene_seeds(b));
                    assert!(
                        ra.end <= rb.start || rb.end <= ra.start,
                        "{a} and {b} overlap"
                    );
                }
            }
            let r = scene_seeds(a);
            assert_eq!(SceneSplit::of_seed(r.start), Some(a));
            assert_eq!(SceneSplit::of_seed(r.end - 1), Some(a));
            assert_eq!(SceneSplit::parse(a.name()), Ok(a));
        }
        assert_eq!(SceneSplit::of_seed(500_000), None);
        assert!(SceneSplit::parse("dev").unwrap_err().contains("train"));
    }
}
