//! Offline data for the reach head of a goal that names a category or a room type (label,
//! sketch, audio). The image-goal head fires on views that match one photo; a distilled label
//! or sketch embedding is blurrier, so its head learns from its own embeddings. In training
//! houses, for every goal category and room type the house has, views where a STOP succeeds
//! (in the goal region: inside a room of the type at any heading; within 1 m of an instance,
//! with it in sight and in the view) and views where it does not — near the region (one per
//! object, three per room) and two anywhere. Success comes from the task's own test
//! (`GoalTarget::reached`) at rendered poses: no episode and no agent, the kind of data the goal
//! encoders are distilled from.

use anyhow::{bail, Context, Result};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use zsel_msgs::{GoalLabel, GoalModality, ObjectCategory, RoomType};
use zsel_node::goal::GoalEncoder;
use zsel_sim_bridge::goal::{audio_goal, GoalData, GoalSplit, SketchBank};
use zsel_sim_bridge::render::Camera;
use zsel_sim_bridge::scene::{Pose, SimRng};
use zsel_sim_bridge::task::{EpisodeGoal, GoalTarget, World};

use crate::embed::ViewEncoder;
use crate::eval::to_node_goal;
use crate::reach_pairs::{ReachPairs, NEAR_NEGATIVE_RADIUS_M};
use crate::sim_views::{camera, nearby_pose, random_pose, render_labelled, Houses};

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

/// Near negatives per room goal (one per object goal): a room's border is a doorway that
/// looks much like its inside, and the agent crosses many of them. (Three per object goal too
/// was tried: no better on validation houses.)
pub const ROOM_NEAR_NEGATIVES: usize = 3;

/// An object goal's positive must show this much of its category: a STOP within 1 m of an
/// instance succeeds at any heading, but only a view that shows it can tell.
pub const MIN_POSITIVE_FRACTION: f32 = 0.02;

/// A positive view of `label`'s goal region: a region cell at a random heading (rooms), or at
/// the first of four headings a quarter turn apart that shows the category (objects; `None`
/// if none does).
fn positive_view(
    world: &World,
    cam: &Camera,
    label: GoalLabel,
    target: &GoalTarget,
    rng: &mut SimRng,
) -> Result<Option<Pose>> {
    let cell =
        target.region[(rng.next_f32() * target.region.len() as f32) as usize % target.region.len()];
    let start = rng.uniform(-std::f32::consts::PI, std::f32::consts::PI);
    let GoalLabel::Object(category) = label else {
        return Ok(Some(Pose {
            position: cell,
            heading: start,
        }));
    };
    for k in 0..4 {
        let pose = Pose {
            position: cell,
            heading: start + k as f32 * std::f32::consts::FRAC_PI_2,
        };
        if render_labelled(world, cam, pose)?.shows(category, MIN_POSITIVE_FRACTION) {
            return Ok(Some(pose));
        }
    }
    Ok(None)
}

/// The views of one goal: (pose, a STOP there succeeds).
fn plan_views(
    world: &World,
    cam: &Camera,
    label: GoalLabel,
    target: &GoalTarget,
    rng: &mut SimRng,
) -> Result<Vec<(Pose, bool)>> {
    let mut views = Vec::new();
    for _ in 0..2 * POSITIVES_PER_GOAL {
        if views.len() == POSITIVES_PER_GOAL {
            break;
        }
        if let Some(pose) = positive_view(world, cam, label, target, rng)? {
            views.push((pose, true));
        }
    }
    let near_wanted = match label {
        GoalLabel::Room(_) => ROOM_NEAR_NEGATIVES,
        GoalLabel::Object(_) => 1,
    };
    let mut near = 0;
    for _ in 0..6 * near_wanted {
        if near == near_wanted {
            break;
        }
        let cell = target.region
            [(rng.next_f32() * target.region.len() as f32) as usize % target.region.len()];
        let anchor = Pose {
            position: cell,
            heading: 0.0,
        };
        let q = nearby_pose(world, anchor, NEAR_NEGATIVE_RADIUS_M, 180.0, rng);
        if !target.reached(world, q.position) {
            views.push((q, false));
            near += 1;
        }
    }
    let mut negatives = 0;
    for _ in 0..8 {
        if negatives == 2 {
            break;
        }
        let q = random_pose(world, rng)?;
        if !target.reached(world, q.position) {
            views.push((q, false));
            negatives += 1;
        }
    }
    Ok(views)
}

/// Renders and embeds, in every house of `houses`, `rounds` goals of `modality` per goal the
/// house has (a fresh drawing or clip each round), each with its views.
#[allow(clippy::too_many_arguments)]
pub fn category_reach_pairs(
    houses: &Houses,
    view: ViewEncoder<'_>,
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
    let mut out = ReachPairs::new(embedding_size);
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
                for (p, positive) in plan_views(world, &cam, *label, target, &mut rng)? {
                    plan.push((g, p, positive));
                }
            }
        }
        out.push_house(world, &cam, view, goal_encoder, &goal_inputs, &plan)?;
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
        let cam = camera(64).unwrap();
        let (mut pos, mut neg) = (0, 0);
        for (label, target) in &goals {
            let views = plan_views(world, &cam, *label, target, &mut rng).unwrap();
            for (p, positive) in views {
                assert_eq!(positive, target.reached(world, p.position));
                if let (true, GoalLabel::Object(c)) = (positive, label) {
                    let shown = render_labelled(world, &cam, p).unwrap();
                    assert!(shown.shows(*c, MIN_POSITIVE_FRACTION), "{label:?} at {p:?}");
                }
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
