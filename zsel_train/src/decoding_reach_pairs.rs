//! Pairs for the image reach head from the shipped decoding's own walks. The rendered pairs
//! (`reach_pairs`) place negatives by plan; on the real walks the head STOPs wrongly at views
//! homing leads it to (1–3 m from the goal, facing its way) and stays unsure where it stands
//! inside the goal region facing the goal view's way (runs/README.md, session 21). So in
//! training houses the model's full decoding (head, homing, goal memory, last mile) walks
//! ImageNav episodes, and every `stride`-th step's view becomes a pair with the episode's goal
//! view, labelled as the rendered pairs are: positive within the plan's positive radius and
//! heading of the goal pose, negative at least its negatives' distance away (geodesic), the
//! band between left out.

use std::collections::BTreeMap;
use std::sync::Arc;

use anyhow::{Context, Result};
use serde::Serialize;
use zsel_node::goal::GoalEncoder;
use zsel_node::model_files::Model;
use zsel_node::nn::MapGrid;
use zsel_sim_bridge::render::Camera;
use zsel_sim_bridge::scene::{wrap_angle, Pose};
use zsel_sim_bridge::task::World;

use crate::embed::ViewEncoder;
use crate::eval::{default_cells, SceneSet};
use crate::goal_sight::GoalSight;
use crate::pipeline::{log, EvalSetup};
use crate::reach_pairs::{pose_goal_inputs, ReachPairs, ViewPlan};

/// How many walks and which of their steps to keep.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct DecodingMining {
    /// ImageNav episodes, a third per difficulty.
    pub episodes: usize,
    /// Every `stride`-th step of a walk becomes a pair (neighbouring steps are near-duplicates).
    pub stride: u32,
}

/// A labelled step of one walk.
struct KeptView {
    pose: Pose,
    positive: bool,
}

/// One walk: its house, its goal pose and the steps kept.
struct Walk {
    world: Arc<World>,
    goal: Pose,
    kept: Vec<KeptView>,
}

/// The label the rendered pairs would give a view at geodesic `distance` (m) from the goal
/// position, `heading_off` (rad) off the goal view's heading: Some(true) positive,
/// Some(false) negative, None in the band left out.
pub fn walk_label(plan: &ViewPlan, distance: f32, heading_off: f32) -> Option<bool> {
    if distance <= plan.positive_radius_m && heading_off <= plan.positive_heading_deg.to_radians() {
        Some(true)
    } else if distance >= plan.negative_min_distance_m {
        Some(false)
    } else {
        None
    }
}

/// Walks `mining.episodes` ImageNav episodes (the three difficulties alike) in `houses` with
/// the decoding of `walker` (a frozen model as it stands, its current head included) and
/// returns the kept steps as pairs for a head of map grid `grid`, the views embedded by
/// `view` and the goal views by `encoder`.
#[allow(clippy::too_many_arguments)]
pub fn decoding_reach_pairs(
    walker: Model,
    houses: &[u64],
    mining: &DecodingMining,
    plan: &ViewPlan,
    grid: Option<MapGrid>,
    view: ViewEncoder<'_>,
    encoder: &dyn GoalEncoder,
    cam: &Camera,
    seed: u64,
) -> Result<ReachPairs> {
    let setup = EvalSetup {
        model: walker,
        scenes: SceneSet {
            seeds: houses.to_vec(),
            description: format!("{} training houses", houses.len()),
        },
        stop_source: None,
    };
    let cells = default_cells(&["imagenav".to_string()])?;
    let per_cell = mining.episodes.div_ceil(cells.len()).max(1);
    let stride = mining.stride.max(1);
    let mut walks = Vec::new();
    for (c, cell) in cells.iter().enumerate() {
        let mut cell_walks: Vec<Option<Walk>> = (0..per_cell).map(|_| None).collect();
        let mut steps = vec![0u32; per_cell];
        setup.walk_cell(cell, per_cell, seed ^ c as u64, &mut |k, env, _, _| {
            let at = GoalSight::of(env)?;
            let goal_heading = env
                .goal_heading()
                .context("an ImageNav goal has a heading")?;
            let walk = cell_walks[k].get_or_insert_with(|| Walk {
                world: at.world.clone(),
                goal: Pose {
                    position: at.goal,
                    heading: goal_heading,
                },
                kept: Vec::new(),
            });
            if steps[k] % stride == 0 {
                let off = wrap_angle(at.pose.heading - goal_heading).abs();
                if let Some(positive) = walk_label(plan, at.distance, off) {
                    walk.kept.push(KeptView {
                        pose: at.pose,
                        positive,
                    });
                }
            }
            steps[k] += 1;
            Ok(())
        })?;
        walks.extend(cell_walks.into_iter().flatten());
        log(&format!(
            "decoding walks: {} of {} walked",
            walks.len(),
            per_cell * cells.len()
        ));
    }
    let e = setup.model.manifest.architecture.embedding_size;
    let mut out = ReachPairs::with_maps(e, grid);
    // One push per house: its goal views, then every kept view of its walks.
    let mut by_house: BTreeMap<u64, Vec<&Walk>> = BTreeMap::new();
    for w in &walks {
        by_house.entry(w.world.scene.seed()).or_default().push(w);
    }
    for house in by_house.values() {
        let goals: Vec<Pose> = house.iter().map(|w| w.goal).collect();
        let goal_inputs = pose_goal_inputs(&house[0].world, cam, &goals, encoder)?;
        let plan: Vec<(usize, Pose, bool)> = house
            .iter()
            .enumerate()
            .flat_map(|(g, w)| w.kept.iter().map(move |v| (g, v.pose, v.positive)))
            .collect();
        if !plan.is_empty() {
            out.push_house(&house[0].world, cam, view, encoder, &goal_inputs, &plan)?;
        }
    }
    log(&format!(
        "decoding walk pairs: {} from {} walks ({} positive)",
        out.len(),
        walks.len(),
        out.labels.iter().filter(|y| **y > 0.5).count()
    ));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::embed::ViewEncoder;
    use zsel_node::goal::ReachView;
    use zsel_node::model_files::Manifest;
    use zsel_node::nn::Kernels;

    #[test]
    fn kept_steps_of_the_walks_pair_with_their_episode_goal() {
        let dev = candle_core::Device::Cpu;
        let load = || {
            let mut m = Model::init(Manifest::reference(32), 3, Kernels::Stock, &dev).unwrap();
            m.freeze(Kernels::Stock, &dev).unwrap();
            m
        };
        let (walker, model) = (load(), load());
        let image = model.goal_encoders[&zsel_msgs::GoalModality::Image]
            .net
            .as_ref();
        let houses = crate::sim_views::healthy_seeds(&[11, 12, 13]);
        let mining = DecodingMining {
            episodes: 3,
            stride: 2,
        };
        let cam = crate::sim_views::camera(model.manifest.architecture.resolution).unwrap();
        let view = ViewEncoder {
            view: ReachView::Image,
            encoder: image,
        };
        let plan = ViewPlan::default();
        let pairs =
            decoding_reach_pairs(walker, &houses, &mining, &plan, None, view, image, &cam, 5)
                .unwrap();
        let e = model.manifest.architecture.embedding_size;
        assert!(!pairs.is_empty());
        assert_eq!(pairs.views.len(), pairs.len() * e);
        let goals = (pairs.goals.len() / e) as u32;
        assert!((1..=3).contains(&goals), "{goals} goal views");
        assert!(pairs.goal_of.iter().all(|&g| g < goals));
        assert!(pairs.labels.iter().all(|y| *y == 0.0 || *y == 1.0));
    }

    #[test]
    fn walk_views_are_labelled_as_the_rendered_pairs_and_the_band_between_is_left_out() {
        let plan = ViewPlan::default();
        let deg = |d: f32| d.to_radians();
        assert_eq!(walk_label(&plan, 0.3, deg(10.0)), Some(true));
        assert_eq!(walk_label(&plan, 0.9, deg(30.0)), Some(true));
        // Inside the positive radius but facing away: no view tells, left out.
        assert_eq!(walk_label(&plan, 0.3, deg(90.0)), None);
        assert_eq!(walk_label(&plan, 1.0, deg(0.0)), None);
        assert_eq!(walk_label(&plan, 1.2, deg(0.0)), Some(false));
        assert_eq!(walk_label(&plan, 4.0, deg(170.0)), Some(false));
        assert_eq!(walk_label(&plan, f32::INFINITY, 0.0), Some(false));
    }
}
