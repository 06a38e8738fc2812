//! Writes episode dataset files, one per task and split (`<task>_<split>.json.gz`, as Habitat
//! ships them), generated deterministically: the same command always writes the same episodes.
//!
//! `cargo run --release -p zsel_sim_bridge --no-default-features --example generate_episodes --
//!  [--out DIR] [--episodes N] [--splits train,val,test] [--tasks imagenav,objectnav,roomnav,viewnav]`

use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::time::Instant;
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::scene::SceneSplit;
use zsel_sim_bridge::task::{generate_dataset, Dataset, GeneratorConfig, TaskKind, WorldCache};

fn main() -> Result<()> {
    let mut out = PathBuf::from("episodes");
    let mut episodes = 100usize;
    let mut splits = vec![SceneSplit::Val, SceneSplit::Test];
    let mut tasks = TaskKind::ALL.to_vec();
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--out" => out = PathBuf::from(value()?),
            "--episodes" => episodes = value()?.parse().context("--episodes must be a number")?,
            "--splits" => {
                splits = value()?
                    .split(',')
                    .map(SceneSplit::parse)
                    .collect::<Result<_, _>>()
                    .map_err(anyhow::Error::msg)?
            }
            "--tasks" => {
                tasks = value()?
                    .split(',')
                    .map(TaskKind::parse)
                    .collect::<Result<_, _>>()
                    .map_err(anyhow::Error::msg)?
            }
            other => {
                bail!("unknown argument {other:?}; known: --out, --episodes, --splits, --tasks")
            }
        }
    }
    let worlds = WorldCache::new(NavConfig::default(), 64);
    let config = GeneratorConfig::default();
    for split in &splits {
        for task in &tasks {
            let t = Instant::now();
            let ds = generate_dataset(*task, *split, 0..episodes, &config, &worlds)?;
            let path = out.join(Dataset::file_name(*task, *split));
            ds.save(&path)?;
            println!(
                "{}: {} episodes in {:.1} s",
                path.display(),
                ds.episodes.len(),
                t.elapsed().as_secs_f32()
            );
        }
    }
    Ok(())
}
