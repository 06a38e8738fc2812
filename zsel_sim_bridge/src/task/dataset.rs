//! Episode dataset files, one per task and split, like Habitat's `{split}.json.gz`: JSON (gzip if
//! the name ends in `.gz`) holding a header and the episode list. Loading checks every field and
//! names the file, episode and field of whatever is wrong.

use super::episode::{Episode, TaskKind};
use crate::scene::{scene_seeds, SceneSplit};
use flate2::read::GzDecoder;
use flate2::write::GzEncoder;
use serde::{Deserialize, Serialize};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Version of the dataset file format written by this code.
pub const DATASET_FORMAT: u32 = 1;

/// What went wrong reading or writing a dataset file.
#[derive(Debug, Error)]
pub enum DatasetError {
    /// The file could not be read or written.
    #[error("dataset file {file}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A field is missing, of the wrong type or out of range.
    #[error("dataset file {file}: field `{field}`: {message}")]
    Field {
        /// The file.
        file: PathBuf,
        /// Path of the field, e.g. `episodes[3].goal.category`.
        field: String,
        /// What is wrong with it.
        message: String,
    },
}

/// The episodes of one task in one split.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    /// File format version ([`DATASET_FORMAT`]).
    pub format: u32,
    /// The task every episode belongs to.
    pub task: TaskKind,
    /// The scene split every episode's house comes from.
    pub split: SceneSplit,
    /// The episodes.
    pub episodes: Vec<Episode>,
}

impl Dataset {
    /// A dataset of the current format.
    pub fn new(task: TaskKind, split: SceneSplit, episodes: Vec<Episode>) -> Dataset {
        Dataset {
            format: DATASET_FORMAT,
            task,
            split,
            episodes,
        }
    }

    /// The conventional file name, `<task>_<split>.json.gz`.
    pub fn file_name(task: TaskKind, split: SceneSplit) -> String {
        format!("{}_{}.json.gz", task.name(), split.name())
    }

    /// Writes the dataset as JSON, gzipped when the path ends in `.gz`.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), DatasetError> {
        let path = path.as_ref();
        let io = |source| DatasetError::Io {
            file: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let json = serde_json::to_vec(self).expect("dataset serializes");
        if is_gz(path) {
            let file = std::fs::File::create(path).map_err(io)?;
            let mut enc = GzEncoder::new(file, flate2::Compression::default());
            enc.write_all(&json).map_err(io)?;
            enc.finish().map_err(io)?;
        } else {
            std::fs::write(path, json).map_err(io)?;
        }
        Ok(())
    }

    /// Reads and checks a dataset file (gzip if the name ends in `.gz`).
    pub fn load(path: impl AsRef<Path>) -> Result<Dataset, DatasetError> {
        let path = path.as_ref();
        let io = |source| DatasetError::Io {
            file: path.to_path_buf(),
            source,
        };
        let bytes = std::fs::read(path).map_err(io)?;
        let text = if is_gz(path) {
            let mut s = String::new();
            GzDecoder::new(&bytes[..])
                .read_to_string(&mut s)
                .map_err(io)?;
            s
        } else {
            String::from_utf8(bytes)
                .map_err(|e| io(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))?
        };
        Dataset::parse(&text, path)
    }

    /// Parses and checks dataset JSON text; `file` names it in errors.
    pub fn parse(text: &str, file: &Path) -> Result<Dataset, DatasetError> {
        let field = |field: &str, message: String| DatasetError::Field {
            file: file.to_path_buf(),
            field: field.to_string(),
            message,
        };
        let root: serde_json::Value =
            serde_json::from_str(text).map_err(|e| field("(root)", format!("not JSON: {e}")))?;
        let obj = root
            .as_object()
            .ok_or_else(|| field("(root)", "expected an object".into()))?;
        let get = |name: &str| obj.get(name).ok_or_else(|| field(name, "missing".into()));
        let format: u32 = serde_json::from_value(get("format")?.clone())
            .map_err(|e| field("format", e.to_string()))?;
        if format != DATASET_FORMAT {
            return Err(field(
                "format",
                format!("version {format} is not the supported {DATASET_FORMAT}"),
            ));
        }
        let task: TaskKind = serde_json::from_value(get("task")?.clone())
            .map_err(|e| field("task", e.to_string()))?;
        let split: SceneSplit = serde_json::from_value(get("split")?.clone())
            .map_err(|e| field("split", e.to_string()))?;
        let list = get("episodes")?
            .as_array()
            .ok_or_else(|| field("episodes", "expected a list".into()))?;
        let mut episodes = Vec::with_capacity(list.len());
        let mut ids = std::collections::HashSet::new();
        for (i, value) in list.iter().enumerate() {
            let at = |sub: &str| {
                if sub.is_empty() {
                    format!("episodes[{i}]")
                } else {
                    format!("episodes[{i}].{sub}")
                }
            };
            let ep: Episode =
                serde_json::from_value(value.clone()).map_err(|e| field(&at(""), e.to_string()))?;
            check_episode(&ep, task, split).map_err(|(sub, msg)| field(&at(sub), msg))?;
            if !ids.insert(ep.episode_id.clone()) {
                return Err(field(
                    &at("episode_id"),
                    format!("duplicate id {:?}", ep.episode_id),
                ));
            }
            episodes.push(ep);
        }
        Ok(Dataset {
            format,
            task,
            split,
            episodes,
        })
    }
}

fn is_gz(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "gz")
}

/// Checks one episode's values against its dataset header; the error names the field.
fn check_episode(
    ep: &Episode,
    task: TaskKind,
    split: SceneSplit,
) -> Result<(), (&'static str, String)> {
    if ep.task != task {
        return Err(("task", format!("{} in a {} dataset", ep.task, task)));
    }
    if !scene_seeds(split).contains(&ep.scene_seed) {
        return Err((
            "scene_seed",
            format!(
                "{} is not a {split} house (seeds {:?})",
                ep.scene_seed,
                scene_seeds(split)
            ),
        ));
    }
    if !(ep.start.position.is_finite() && ep.start.heading.is_finite()) {
        return Err(("start", format!("not finite: {:?}", ep.start)));
    }
    if !ep.goal.fits(task) {
        return Err(("goal", format!("{:?} is not a {task} goal", ep.goal)));
    }
    if let super::EpisodeGoal::Pose { position } = ep.goal {
        if !position.is_finite() {
            return Err(("goal.position", format!("not finite: {position:?}")));
        }
    }
    if ep.max_steps == 0 {
        return Err(("max_steps", "must be at least 1".into()));
    }
    if !(ep.geodesic_distance.is_finite() && ep.geodesic_distance >= 0.0) {
        return Err((
            "geodesic_distance",
            format!(
                "{} (the episode has no path to its goal)",
                ep.geodesic_distance
            ),
        ));
    }
    if !(ep.euclidean_distance.is_finite() && ep.euclidean_distance >= 0.0) {
        return Err((
            "euclidean_distance",
            format!("{} is not a distance", ep.euclidean_distance),
        ));
    }
    if let Some(d) = ep.difficulty {
        let r = d.range();
        // Rounding in JSON may move a distance a hair past a bin edge.
        if ep.geodesic_distance < r.start - 1e-3 || ep.geodesic_distance > r.end + 1e-3 {
            return Err((
                "difficulty",
                format!(
                    "{} but geodesic_distance {} is outside {r:?}",
                    d.name(),
                    ep.geodesic_distance
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Pose;
    use crate::task::EpisodeGoal;
    use zsel_msgs::vocab::ObjectCategory;

    fn episode(i: usize) -> Episode {
        Episode {
            episode_id: format!("val/objectnav/{i}"),
            task: TaskKind::ObjectNav,
            scene_seed: 1_000_000 + i as u64,
            start: Pose::new(1.0, 2.0, 0.5),
            goal: EpisodeGoal::Object {
                category: ObjectCategory::PottedPlant,
            },
            max_steps: 500,
            geodesic_distance: 4.25,
            euclidean_distance: 3.5,
            difficulty: None,
        }
    }

    fn temp(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("zsel_dataset_{}_{name}", std::process::id()))
    }

    #[test]
    fn round_trips_json_and_gz() {
        let ds = Dataset::new(
            TaskKind::ObjectNav,
            SceneSplit::Val,
            (0..5).map(episode).collect(),
        );
        for name in ["a.json", "a.json.gz"] {
            let p = temp(name);
            ds.save(&p).unwrap();
            assert_eq!(Dataset::load(&p).unwrap(), ds);
            std::fs::remove_file(&p).unwrap();
        }
        assert_eq!(
            Dataset::file_name(TaskKind::ImageNav, SceneSplit::Test),
            "imagenav_test.json.gz"
        );
    }

    /// Writes a dataset whose first episode is edited by `edit`, and returns the load error.
    fn error_after(edit: impl Fn(&mut serde_json::Value)) -> String {
        let ds = Dataset::new(
            TaskKind::ObjectNav,
            SceneSplit::Val,
            (0..2).map(episode).collect(),
        );
        let mut v = serde_json::to_value(&ds).unwrap();
        edit(&mut v);
        let p = temp("bad.json");
        std::fs::write(&p, serde_json::to_string(&v).unwrap()).unwrap();
        let e = Dataset::load(&p).unwrap_err().to_string();
        std::fs::remove_file(&p).unwrap();
        assert!(e.contains("bad.json"), "{e}");
        e
    }

    #[test]
    fn bad_files_name_file_and_field() {
        let e = error_after(|v| v["episodes"][0]["goal"]["category"] = "spaceship".into());
        assert!(
            e.contains("episodes[0]") && e.contains("spaceship") && e.contains("potted_plant"),
            "{e}"
        );
        let e = error_after(|v| {
            v["episodes"][1].as_object_mut().unwrap().remove("start");
        });
        assert!(e.contains("episodes[1]") && e.contains("start"), "{e}");
        let e = error_after(|v| v["episodes"][0]["geodesic_distance"] = serde_json::Value::Null);
        assert!(e.contains("episodes[0]") && e.contains("null"), "{e}");
        let e = error_after(|v| v["episodes"][0]["geodesic_distance"] = (-1.0).into());
        assert!(
            e.contains("episodes[0].geodesic_distance") && e.contains("no path"),
            "{e}"
        );
        let e = error_after(|v| {
            v["episodes"][0]["goal"] = serde_json::json!({"kind": "pose", "position": [1.0, 2.0]})
        });
        assert!(
            e.contains("episodes[0].goal") && e.contains("not a objectnav goal"),
            "{e}"
        );
        let e = error_after(|v| v["episodes"][1]["scene_seed"] = 5.into());
        assert!(
            e.contains("episodes[1].scene_seed") && e.contains("not a val house"),
            "{e}"
        );
        let e = error_after(|v| v["episodes"][1]["episode_id"] = "val/objectnav/0".into());
        assert!(
            e.contains("episodes[1].episode_id") && e.contains("duplicate"),
            "{e}"
        );
        let e = error_after(|v| v["episodes"][0]["max_steps"] = 0.into());
        assert!(e.contains("episodes[0].max_steps"), "{e}");
        let e = error_after(|v| {
            v["episodes"][0]["difficulty"] = "hard".into();
        });
        assert!(
            e.contains("episodes[0].difficulty") && e.contains("outside"),
            "{e}"
        );
        let e = error_after(|v| v["format"] = 7.into());
        assert!(e.contains("`format`") && e.contains('7'), "{e}");
        let e = error_after(|v| v["task"] = "teleport".into());
        assert!(e.contains("`task`") && e.contains("teleport"), "{e}");
        let e = error_after(|v| {
            v.as_object_mut().unwrap().remove("episodes");
        });
        assert!(e.contains("`episodes`") && e.contains("missing"), "{e}");
    }

    #[test]
    fn unreadable_files_are_errors() {
        let p = temp("missing.json");
        assert!(Dataset::load(&p)
            .unwrap_err()
            .to_string()
            .contains("missing.json"));
        let p = temp("garbage.json.gz");
        std::fs::write(&p, b"not gzip").unwrap();
        assert!(Dataset::load(&p)
            .unwrap_err()
            .to_string()
            .contains("garbage.json.gz"));
        let p2 = temp("garbage.json");
        std::fs::write(&p2, b"{ not json").unwrap();
        let e = Dataset::load(&p2).unwrap_err().to_string();
        assert!(e.contains("garbage.json") && e.contains("not JSON"), "{e}");
        std::fs::remove_file(&p).unwrap();
        std::fs::remove_file(&p2).unwrap();
    }
}
