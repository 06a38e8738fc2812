//! Offline data for the reach head of a goal that names a category or a room type (label,
//! sketch, audio). The image-goal head fires on views that match one photo; a distilled label
//! or sketch embedding is blurrier, so its head learns from its own embeddings. In training
//! houses, for every goal category and room type the house has, views where a STOP succeeds
//! (anywhere in the goal region: within 1 m of an instance with it in sight, inside a room of
//! the type; any heading) and views where it does not — one near the region, two anywhere.
//! Labels come from the task's own success test (`GoalTarget::reached`) at rendered poses:
//! no episode and no agent, the kind of data the goal encoders are distilled from.

use anyhow::{bail, Context, Result};
use candle_core::Tensor;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use zsel_msgs::{GoalLabel, GoalModality, ObjectCategory, RoomType};
use zsel_node::goal::GoalEncoder;
use zsel_sim_bridge::goal::{audio_goal, GoalData, GoalSplit, SketchBank};
use zsel_sim_bridge::scene::{Pose, SimRng};
use zsel_sim_bridge::task::{EpisodeGoal, GoalTarget, World};

use crate::eval::to_node_goal;
use crate::reach_pairs::{embed, view_input, ReachPairs, NEAR_NEGATIVE_RADIUS_M};
use crate::sim_views::{camera, nearby_pose, random_pose, Houses};

/// Positive views per goal (the region is large and seen from every heading).
const POSITIVES_PER_GOAL: usize = 2;

/// The goals of `modality` that `world` has: every category with an instance (label, sketch,
/// audio) and every room type (label), each with its success region.
fn house_goals(world: &World, modality: GoalModality) -> Vec<(GoalLabel, GoalTarget)> {
    let mut labels: Vec<GoalLabel> = ObjectCategory::ALL.map(GoalLabel::Object).to_vec();
    if modality == GoalModality::Label {
        labels.extend(RoomType::ALL.map(GoalLabel::Room));
    }
    labels
        .into_iter()
        .filter_map(|l| {
            let goal = match l {
                GoalLabel::Object(category) => EpisodeGoal::Object { category },
                GoalLabel::Room(room_type) => EpisodeGoal::Room { room_type },
            };
            GoalTarget::resolve(world, &goal).ok().map(|t| (l, t))
        })
        .collect()
}

/// A fresh goal of `modality` naming `label` (training drawings and clips only).
fn goal_data(
    modality: GoalModality,
    label: GoalLabel,
    sketches: Option<&SketchBank>,
    rng: &mut StdRng,
) -> Result<GoalData> {
    let category = match label {
        GoalLabel::Object(c) => Some(c),
        GoalLabel::Room(_) => None,
    };
    Ok(match (modality, category) {
        (GoalModality::Label, _) => GoalData::Label(label),
        (GoalModality::Sketch, Some(c)) => {
            let bank = sketches.context("sketch goals need the sketch bank")?;
            GoalData::Sketch(bank.goal(c, GoalSplit::Train, rng)?)
        }
        (GoalModality::Audio, Some(c)) => {
            let distance = rng.random_range(1.0f32..10.0);
            GoalData::Audio(audio_goal(c, GoalSplit::Train, distance, rng))
        }
        _ => bail!(
            "category reach pairs have no {modality} goal for {}",
            label.name()
        ),
    })
}

/// The views of one goal: (pose, a STOP there succeeds).
fn plan_views(world: &World, target: &GoalTarget, rng: &mut SimRng) -> Result<Vec<(Pose, bool)>> {
    let mut views = Vec::new();
    let heading = |rng: &mut SimRng| rng.uniform(-std::f32::consts::PI, std::f32::consts::PI);
    for _ in 0..POSITIVES_PER_GOAL {
        let cell = target.region
            [(rng.next_f32() * target.region.len() as f32) as usize % target.region.len()];
        let pose = Pose {
            position: cell,
            heading: heading(rng),
        };
        views.push((pose, target.reached(world, pose.position)));
    }
    let anchor = views[0].0;
    for _ in 0..6 {
        let q = nearby_pose(world, anchor, NEAR_NEGATIVE_RADIUS_M, 180.0, rng);
        if !target.reached(world, q.position) {
            views.push((q, false));
            break;
        }
    }
    for _ in 0..8 {
        if views.len() >= POSITIVES_PER_GOAL + 3 {
            break;
        }
        let q = random_pose(world, rng)?;
        views.push((q, target.reached(world, q.position)));
    }
    Ok(views)
}

/// Renders and embeds, in every house of `houses`, `rounds` goals of `modality` per goal the
/// house has (a fresh drawing or clip each round), each with its views.
#[allow(clippy::too_many_arguments)]
pub fn category_reach_pairs(
    houses: &Houses,
    view_encoder: &dyn GoalEncoder,
    goal_encoder: &dyn GoalEncoder,
    sketches: Option<&SketchBank>,
    embedding_size: usize,
    res: usize,
    rounds: usize,
    seed: u64,
) -> Result<ReachPairs> {
    let modality = goal_encoder.modality();
    if !matches!(
        modality,
        GoalModality::Label | GoalModality::Sketch | GoalModality::Audio
    ) {
        bail!("category reach pairs are for label, sketch and audio goals, not {modality}")
    }
    let cam = camera(res)?;
    let mut out = ReachPairs {
        embedding_size,
        goals: Vec::new(),
        views: Vec::new(),
        goal_of: Vec::new(),
        labels: Vec::new(),
    };
    for world in &houses.worlds {
        let salt = world.scene.seed().wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut rng = SimRng::new(seed ^ salt);
        let mut goal_rng = StdRng::seed_from_u64(seed ^ salt ^ 0x60a1);
        let targets = house_goals(world, modality);
        let mut goal_inputs = Vec::new();
        let mut plan = Vec::new();
        for _ in 0..rounds {
            for (label, target) in &targets {
                let data = goal_data(modality, *label, sketches, &mut goal_rng)?;
                let g = goal_inputs.len();
                goal_inputs.push(goal_encoder.prepare(&to_node_goal(&data)?)?);
                for (p, positive) in plan_views(world, target, &mut rng)? {
                    plan.push((g, p, positive));
                }
            }
        }
        let view_inputs: Vec<Tensor> = plan
            .par_iter()
            .map(|(_, p, _)| view_input(world, &cam, p, view_encoder))
            .collect::<Result<_>>()?;
        let base = (out.goals.len() / embedding_size) as u32;
        out.goals.extend(embed(goal_encoder, &goal_inputs)?);
        out.views.extend(embed(view_encoder, &view_inputs)?);
        for (g, _, positive) in &plan {
            out.goal_of.push(base + *g as u32);
            out.labels.push(*positive as u8 as f32);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positives_lie_in_the_goal_region_and_negatives_outside_it() {
        let houses = Houses::generate(&crate::sim_views::healthy_seeds(&[11, 12])).unwrap();
        let world = &houses.worlds[0];
        let goals = house_goals(world, GoalModality::Label);
        assert!(
            goals.iter().any(|(l, _)| matches!(l, GoalLabel::Room(_)))
                && goals.iter().any(|(l, _)| matches!(l, GoalLabel::Object(_))),
            "a label head learns object and room goals"
        );
        assert!(house_goals(world, GoalModality::Sketch)
            .iter()
            .all(|(l, _)| matches!(l, GoalLabel::Object(_))));
        let mut rng = SimRng::new(5);
        let (mut pos, mut neg) = (0, 0);
        for (_, target) in &goals {
            let views = plan_views(world, target, &mut rng).unwrap();
            assert!(views[..POSITIVES_PER_GOAL].iter().all(|v| v.1), "{views:?}");
            for (p, positive) in views {
                assert_eq!(positive, target.reached(world, p.position));
                if positive {
                    pos += 1
                } else {
                    neg += 1
                }
            }
        }
        assert!(pos > 0 && neg > pos / 2, "{pos} positives, {neg} negatives");
    }
}
