//! The episodes a run goes through: generated deterministically per task and split, or read
//! from a dataset file.

use super::config::EpisodeSource;
use anyhow::{bail, Context, Result};
use std::sync::Arc;
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::task::{generate_dataset, Dataset, Episode, GeneratorConfig, WorldCache};

/// The episodes and the house cache they share with the environment.
pub fn load_episodes(source: &EpisodeSource, worlds: &Arc<WorldCache>) -> Result<Vec<Episode>> {
    let episodes = match source {
        EpisodeSource::Generate {
            task,
            split,
            first,
            count,
        } => {
            generate_dataset(
                *task,
                *split,
                *first..first + count,
                &GeneratorConfig::default(),
                worlds,
            )
            .with_context(|| {
                format!(
                    "generating {count} {task} episodes from the {} split",
                    split.name()
                )
            })?
            .episodes
        }
        EpisodeSource::File { path, count } => {
            let d = Dataset::load(path).with_context(|| format!("dataset {}", path.display()))?;
            d.episodes.into_iter().take(*count).collect()
        }
    };
    if episodes.is_empty() {
        bail!("no episodes to run ({source:?})");
    }
    Ok(episodes)
}

/// A house cache for a run.
pub fn world_cache() -> Arc<WorldCache> {
    Arc::new(WorldCache::new(NavConfig::default(), 4))
}
