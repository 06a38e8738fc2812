//! Pairs for the image reach head from the places the agent actually goes. The rendered pairs
//! (`reach_pairs`) sample negatives uniformly; the head's wrong STOPs come from views along the
//! policy's own paths that look like the goal photo without being within a metre of it. So in
//! training houses the frozen agent walks ImageNav episodes (the source task) with STOP
//! masked, and every `stride`-th step's view, embedded by f_G^I, becomes a pair with the
//! episode's goal photo: positive where a STOP would succeed, negative elsewhere.

use std::sync::Arc;

use anyhow::{Context, Result};
use serde::Serialize;
use zsel_msgs::GoalModality;
use zsel_node::agent::HeadMoves;
use zsel_node::goal::{GoalEncoder, ReachView};
use zsel_node::model_files::Model;
use zsel_sim_bridge::goal::GoalSplit;
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::task::{TaskKind, WorldCache};

use crate::embed::ViewEncoder;
use crate::eval::{cell_episodes, eval_env_config, EvalAgent, EvalCell, SceneSet};
use crate::masked_walk::{walk_masked, WalkViews};
use crate::reach_pairs::ReachPairs;

/// How many paths to walk and which of their steps to keep.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct PathMining {
    /// ImageNav episodes (difficulties mixed), spread over the houses.
    pub episodes: usize,
    /// Each path is cut after this many steps.
    pub max_steps: u32,
    /// Every `stride`-th step becomes a pair (neighbouring steps are near-duplicates).
    pub stride: usize,
    /// Episodes walked at once.
    pub batch: usize,
}

/// Walks `mining.episodes` ImageNav paths in `houses` (never test houses: the caller's
/// `train_houses` refuses them) with `model`'s frozen agent and returns the kept steps as pairs.
pub fn path_reach_pairs(
    model: &Model,
    houses: &[u64],
    mining: &PathMining,
    seed: u64,
) -> Result<ReachPairs> {
    let image: &dyn GoalEncoder = model
        .goal_encoders
        .get(&GoalModality::Image)
        .context("path pairs need the image-goal encoder f_G^I")?
        .net
        .as_ref();
    let agent = EvalAgent {
        observation: &model.observation.net,
        policy: &model.policy.net,
        goal_encoder: image,
        sample: true,
        stop_threshold: None,
        reach: None,
        reach_steps: 1,
        moves: HeadMoves::NONE,
        move_temperature: 1.0,
        goal_offset: None,
        goal_locator: None,
    };
    let cell = EvalCell {
        task: TaskKind::ImageNav,
        modality: GoalModality::Image,
        difficulty: None,
    };
    let scenes = SceneSet {
        seeds: houses.to_vec(),
        description: format!("{} training houses", houses.len()),
    };
    let worlds = Arc::new(WorldCache::new(NavConfig::default(), 64));
    let mut episodes = cell_episodes(&cell, &scenes, seed, mining.episodes, &worlds)?;
    for ep in &mut episodes {
        ep.max_steps = ep.max_steps.min(mining.max_steps);
    }
    let e = model.manifest.architecture.embedding_size;
    let config = zsel_sim_bridge::env::EnvConfig {
        goal_split: GoalSplit::Train,
        ..eval_env_config(&cell, model.manifest.architecture.resolution)
    };
    let stride = mining.stride.max(1);
    let mut out = ReachPairs::new(e);
    for (b, chunk) in episodes.chunks(mining.batch.max(1)).enumerate() {
        let base = (out.goals.len() / e) as u32;
        let mut goals_pushed = false;
        let env_seed = seed.wrapping_mul(1_000_003) + (b * mining.batch) as u64;
        walk_masked(
            &agent,
            WalkViews::Embedded(ViewEncoder {
                view: ReachView::Image,
                encoder: image,
            }),
            chunk,
            config,
            worlds.clone(),
            env_seed,
            env_seed ^ 0x9a7,
            &mut |w| {
                if !goals_pushed {
                    out.goals
                        .extend(w.goals.embedding.flatten_all()?.to_vec1::<f32>()?);
                    goals_pushed = true;
                }
                if w.step % stride != 0 {
                    return Ok(());
                }
                let views: Vec<Vec<f32>> =
                    w.views.context("views are embedded")?.embedding.to_vec2()?;
                for (i, v) in views.iter().enumerate().filter(|(i, _)| w.live[*i]) {
                    out.views.extend_from_slice(v);
                    out.goal_of.push(base + i as u32);
                    out.labels.push(w.success[i] as u8 as f32);
                }
                Ok(())
            },
        )?;
        crate::pipeline::log(&format!(
            "path pairs: {} episodes walked, {} pairs ({} positive)",
            b * mining.batch.max(1) + chunk.len(),
            out.len(),
            out.labels.iter().filter(|y| **y > 0.5).count()
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use zsel_node::model_files::Manifest;
    use zsel_node::nn::Kernels;

    #[test]
    fn kept_steps_pair_with_their_episode_goal_and_label_success_by_position() {
        let dev = candle_core::Device::Cpu;
        let mut model = Model::init(Manifest::reference(32), 3, Kernels::Stock, &dev).unwrap();
        model.freeze(Kernels::Stock, &dev).unwrap();
        let houses = crate::sim_views::healthy_seeds(&[11, 12, 13]);
        let mining = PathMining {
            episodes: 4,
            max_steps: 9,
            stride: 3,
            batch: 3,
        };
        let pairs = path_reach_pairs(&model, &houses, &mining, 7).unwrap();
        let e = model.manifest.architecture.embedding_size;
        // Steps 0, 3 and 6 of each of the 4 paths (9 steps each, STOP never taken).
        assert_eq!(pairs.len(), 4 * 3);
        assert_eq!(pairs.goals.len(), 4 * e);
        assert_eq!(pairs.views.len(), pairs.len() * e);
        let mut per_goal = [0; 4];
        for &g in &pairs.goal_of {
            per_goal[g as usize] += 1;
        }
        assert_eq!(per_goal, [3; 4]);
        assert!(pairs.labels.iter().all(|y| *y == 0.0 || *y == 1.0));
    }
}
