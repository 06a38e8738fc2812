//! Offline data for the reach head: in training houses, goal views at random poses and views
//! around each — one within 0.9 m in the open and within 30° of the goal's heading (a STOP
//! there succeeds and the agent looks where the goal photo was taken: positive), one 1.2–3 m
//! away at any heading and two anywhere else in the house (negatives). Goal and views are
//! embedded with the frozen image-goal encoder f_G^I as they are rendered, so only embeddings
//! are kept (no interaction with any task, no pixels in memory).

use anyhow::Result;
use candle_core::Tensor;
use rayon::prelude::*;
use zsel_node::frame::{Frame, PixelEncoding};
use zsel_node::goal::{Goal, GoalEncoder};
use zsel_sim_bridge::render::FrameMut;
use zsel_sim_bridge::scene::{Pose, SimRng};
use zsel_sim_bridge::task::World;

use crate::sim_views::{camera, nearby_pose, random_pose, Houses};

/// Positives lie within this distance (m) of the goal pose (success needs < 1 m).
pub const POSITIVE_RADIUS_M: f32 = 0.9;
/// … and within this many degrees of its heading.
pub const POSITIVE_HEADING_DEG: f32 = 30.0;
/// Negatives lie at least this far (m) from the goal pose.
pub const NEGATIVE_MIN_DISTANCE_M: f32 = 1.2;
/// Near negatives lie within this distance (m).
pub const NEAR_NEGATIVE_RADIUS_M: f32 = 3.0;

/// Embedded pairs: `views[i]` is seen against `goals[goal_of[i]]`, `labels[i]` is 1 for a
/// positive.
pub struct ReachPairs {
    /// Embedding size.
    pub embedding_size: usize,
    /// Goal embeddings, row-major [goals, E].
    pub goals: Vec<f32>,
    /// View embeddings, row-major [views, E].
    pub views: Vec<f32>,
    /// Goal row of each view.
    pub goal_of: Vec<u32>,
    /// 1 (a STOP at the view succeeds, facing the goal view) or 0.
    pub labels: Vec<f32>,
}

impl ReachPairs {
    /// Number of views.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
}

/// The goal pose's views: (pose, positive?).
fn plan_views(world: &World, goal: Pose, rng: &mut SimRng) -> Result<Vec<(Pose, bool)>> {
    let mut views = vec![(
        nearby_pose(world, goal, POSITIVE_RADIUS_M, POSITIVE_HEADING_DEG, rng),
        true,
    )];
    let far = |q: &Pose| (q.position - goal.position).length() >= NEGATIVE_MIN_DISTANCE_M;
    for _ in 0..6 {
        let q = nearby_pose(world, goal, NEAR_NEGATIVE_RADIUS_M, 180.0, rng);
        if far(&q) {
            views.push((q, false));
            break;
        }
    }
    for _ in 0..8 {
        if views.len() >= 4 {
            break;
        }
        let q = random_pose(world, rng)?;
        if far(&q) {
            views.push((q, false));
        }
    }
    Ok(views)
}

/// Renders and embeds `goals_per_house` goals with their views in every house of `houses`.
pub fn reach_pairs(
    houses: &Houses,
    encoder: &dyn GoalEncoder,
    embedding_size: usize,
    res: usize,
    goals_per_house: usize,
    seed: u64,
) -> Result<ReachPairs> {
    let cam = camera(res)?;
    let mut out = ReachPairs {
        embedding_size,
        goals: Vec::new(),
        views: Vec::new(),
        goal_of: Vec::new(),
        labels: Vec::new(),
    };
    for world in &houses.worlds {
        let mut rng = SimRng::new(seed ^ world.scene.seed().wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut poses = Vec::new();
        let mut plan = Vec::new();
        for g in 0..goals_per_house {
            let goal = random_pose(world, &mut rng)?;
            poses.push(goal);
            for (p, positive) in plan_views(world, goal, &mut rng)? {
                plan.push((g, p, positive));
                poses.push(p);
            }
        }
        let frames: Vec<Tensor> = poses
            .par_iter()
            .map(|p| {
                let mut rgb = vec![0u8; res * res * 3];
                world
                    .renderer
                    .render(
                        &cam,
                        p,
                        FrameMut {
                            rgb: &mut rgb,
                            depth: None,
                            semantic: None,
                        },
                    )
                    .map_err(|e| anyhow::anyhow!("rendering scene {}: {e}", world.scene.seed()))?;
                let frame = Frame::packed(res as u32, res as u32, PixelEncoding::Rgb8, rgb)?;
                encoder.prepare(&Goal::Image(frame))
            })
            .collect::<Result<_>>()?;
        let mut embedded = Vec::with_capacity(frames.len() * embedding_size);
        for chunk in frames.chunks(64) {
            let y = encoder.forward(&Tensor::stack(chunk, 0)?)?;
            embedded.extend(y.flatten_all()?.to_vec1::<f32>()?);
        }
        // Rows: goal 0, its views, goal 1, its views, ... (the order `poses` was built in).
        let base = (out.goals.len() / embedding_size) as u32;
        let mut row = 0;
        let mut next = plan.iter().peekable();
        for g in 0..goals_per_house {
            let r = &embedded[row * embedding_size..(row + 1) * embedding_size];
            out.goals.extend_from_slice(r);
            row += 1;
            while let Some((_, _, positive)) = next.next_if(|(pg, _, _)| *pg == g) {
                let r = &embedded[row * embedding_size..(row + 1) * embedding_size];
                out.views.extend_from_slice(r);
                out.goal_of.push(base + g as u32);
                out.labels.push(*positive as u8 as f32);
                row += 1;
            }
        }
        anyhow::ensure!(row == poses.len(), "reach pairs: rows out of step");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_goal_gets_one_positive_near_it_and_negatives_away_from_it() {
        let houses = Houses::generate(&crate::sim_views::healthy_seeds(&[11, 12])).unwrap();
        let world = &houses.worlds[0];
        let mut rng = SimRng::new(3);
        for _ in 0..20 {
            let goal = random_pose(world, &mut rng).unwrap();
            let views = plan_views(world, goal, &mut rng).unwrap();
            assert!(views[0].1 && views.iter().skip(1).all(|v| !v.1));
            assert!(views.len() >= 2, "{views:?}");
            let d = |p: &Pose| (p.position - goal.position).length();
            assert!(d(&views[0].0) <= POSITIVE_RADIUS_M + 1e-4);
            let dh = zsel_sim_bridge::metrics::heading_difference(views[0].0.heading, goal.heading);
            assert!(dh <= POSITIVE_HEADING_DEG.to_radians() + 1e-4);
            assert!(views[1..]
                .iter()
                .all(|(p, _)| d(p) >= NEGATIVE_MIN_DISTANCE_M));
        }
    }
}
