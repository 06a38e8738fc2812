//! Offline data for the reach head of a pose goal (image, edgemap): in training houses, goal
//! views at random poses and views around each — one within 0.9 m in the open and within 30° of
//! the goal's heading (a STOP there succeeds and the agent looks where the goal photo was taken:
//! positive), one 1.2–3 m away at any heading, two anywhere else in the house and, on request,
//! look-alikes: 1.2–2.5 m away in sight of the goal, facing within 45° of its heading (negatives).
//! The look-alikes are where a head trained without them STOPs wrongly: its wrong STOPs on
//! validation paths are nearly all 1–2.5 m from the goal. Views are embedded with
//! the frozen image-goal encoder f_G^I, goals with their modality's encoder, house by house, so
//! only embeddings are kept (no interaction with any task, no pixels in memory).

use anyhow::{bail, Context, Result};
use candle_core::Tensor;
use rayon::prelude::*;
use zsel_msgs::GoalModality;
use zsel_node::frame::{Frame, PixelEncoding};
use zsel_node::goal::GoalEncoder;
use zsel_sim_bridge::goal::{edgemap, EdgeParams, GoalData};
use zsel_sim_bridge::render::{Camera, FrameMut};
use zsel_sim_bridge::scene::{Pose, SimRng};
use zsel_sim_bridge::task::World;

use crate::embed::{goal_features, ViewEncoder};
use crate::eval::to_node_goal;
use crate::sim_views::{camera, nearby_pose, random_pose, Houses};
use zsel_node::nn::{map_correlation, MapGrid};

/// Positives lie within this distance (m) of the goal pose by default (success needs < 1 m).
pub const POSITIVE_RADIUS_M: f32 = 0.9;
/// … and within this many degrees of its heading.
pub const POSITIVE_HEADING_DEG: f32 = 30.0;
/// Negatives lie at least this far (m) from the goal pose by default.
pub const NEGATIVE_MIN_DISTANCE_M: f32 = 1.2;
/// Near negatives lie within this distance (m).
pub const NEAR_NEGATIVE_RADIUS_M: f32 = 3.0;
/// Look-alike negatives lie within this distance (m) …
pub const LOOK_ALIKE_RADIUS_M: f32 = 2.5;
/// … and within this many degrees of the goal's heading.
pub const LOOK_ALIKE_HEADING_DEG: f32 = 45.0;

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
    /// The map of a head that compares maps (None: it compares embeddings only).
    pub map: Option<MapGrid>,
    /// With maps: each view's `map_correlation` with its goal, row-major [views, cells²].
    pub correlations: Vec<f32>,
}

impl ReachPairs {
    /// No pairs yet, for `embedding_size`-wide embeddings.
    pub fn new(embedding_size: usize) -> Self {
        Self::with_maps(embedding_size, None)
    }

    /// No pairs yet, for a head that also compares maps of grid `map` (None: none).
    pub fn with_maps(embedding_size: usize, map: Option<MapGrid>) -> Self {
        ReachPairs {
            embedding_size,
            goals: Vec::new(),
            views: Vec::new(),
            goal_of: Vec::new(),
            labels: Vec::new(),
            map,
            correlations: Vec::new(),
        }
    }

    /// How many map correlations each pair holds (0 without maps).
    pub fn correlations_per_pair(&self) -> usize {
        self.map.map_or(0, |g| g.cells * g.cells)
    }

    /// Appends one house's goals (prepared encoder inputs) and their planned views
    /// (goal index, pose, positive?), rendering the views and embedding everything.
    pub fn push_house(
        &mut self,
        world: &World,
        cam: &Camera,
        view: ViewEncoder<'_>,
        goal_encoder: &dyn GoalEncoder,
        goal_inputs: &[Tensor],
        plan: &[(usize, Pose, bool)],
    ) -> Result<()> {
        let poses: Vec<Pose> = plan.iter().map(|(_, p, _)| *p).collect();
        let view_inputs = render_view_inputs(world, cam, &poses)?;
        if plan.is_empty() {
            return Ok(()); // a house without views adds no pairs
        }
        let base = (self.goals.len() / self.embedding_size) as u32;
        let block = self.map.map(|g| g.block);
        let goals = goal_features(goal_encoder, goal_inputs, block)?;
        let views = view.features_inputs(&view_inputs, block)?;
        if let (Some(v), Some(g)) = (&views.map, &goals.map) {
            let of: Vec<u32> = plan.iter().map(|(g, _, _)| *g as u32).collect();
            let of = Tensor::from_vec(of, plan.len(), &candle_core::Device::Cpu)?;
            let c = map_correlation(v, &g.index_select(&of, 0)?)?;
            if c.dim(1)? != self.correlations_per_pair() {
                bail!(
                    "maps of {} correlations, pairs for {}",
                    c.dim(1)?,
                    self.correlations_per_pair()
                )
            }
            self.correlations.extend(c.flatten_all()?.to_vec1::<f32>()?);
        }
        self.goals
            .extend(goals.embedding.flatten_all()?.to_vec1::<f32>()?);
        self.views
            .extend(views.embedding.flatten_all()?.to_vec1::<f32>()?);
        for (g, _, positive) in plan {
            self.goal_of.push(base + *g as u32);
            self.labels.push(*positive as u8 as f32);
        }
        Ok(())
    }

    /// Appends `other`'s goals and views (same embedding size).
    pub fn append(&mut self, other: ReachPairs) -> Result<()> {
        if other.embedding_size != self.embedding_size || other.map != self.map {
            bail!(
                "reach pairs of embedding size {} and map {:?} cannot join pairs of size {} \
                 and map {:?}",
                other.embedding_size,
                other.map,
                self.embedding_size,
                self.map
            );
        }
        self.correlations.extend(other.correlations);
        let base = (self.goals.len() / self.embedding_size) as u32;
        self.goals.extend(other.goals);
        self.views.extend(other.views);
        self.goal_of.extend(other.goal_of.iter().map(|g| base + g));
        self.labels.extend(other.labels);
        Ok(())
    }

    /// Number of views.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
}

/// Which views each goal pose gets beyond its positive and its near and far negatives.
#[derive(Clone, Copy, Debug)]
pub struct ViewPlan {
    /// Look-alike negatives per goal.
    pub look_alikes: usize,
    /// Positives lie within this distance (m) of the goal pose. A view 0.9 m beside the goal
    /// looks like one 1.1 m beside it, where a STOP fails: a smaller radius moves the head's
    /// firing inwards (views between it and `negative_min_distance_m` are not sampled).
    pub positive_radius_m: f32,
    /// … and within this many degrees of its heading. A STOP succeeds at any heading; a
    /// wider bound lets the head fire where the agent arrives beside the goal view's heading,
    /// with less of the goal photo in view.
    pub positive_heading_deg: f32,
    /// Negatives (and look-alikes) lie at least this far (m) from the goal pose. The head's
    /// wrong STOPs on validation paths lie mostly 1–1.5 m from the goal, beside it: with the
    /// default 1.2 m, the band just outside the 1 m success radius is never shown as negative.
    pub negative_min_distance_m: f32,
}

impl ViewPlan {
    /// Whether positives and negatives are apart and a STOP at every positive succeeds.
    pub fn check(&self) -> Result<()> {
        if !(self.positive_radius_m > 0.0
            && self.positive_radius_m < self.negative_min_distance_m
            && self.negative_min_distance_m >= 1.0)
        {
            bail!(
                "positives must lie within a radius above 0 and below the negatives' least \
             distance, itself 1 m (the success radius) or more; got {} m and {} m",
                self.positive_radius_m,
                self.negative_min_distance_m
            )
        }
        if !(self.positive_heading_deg > 0.0 && self.positive_heading_deg <= 180.0) {
            bail!(
                "positives' heading bound must lie in (0°, 180°]; got {}°",
                self.positive_heading_deg
            )
        }
        Ok(())
    }
}

impl Default for ViewPlan {
    fn default() -> Self {
        ViewPlan {
            look_alikes: 0,
            positive_radius_m: POSITIVE_RADIUS_M,
            positive_heading_deg: POSITIVE_HEADING_DEG,
            negative_min_distance_m: NEGATIVE_MIN_DISTANCE_M,
        }
    }
}

/// The goal pose's views: (pose, positive?), as `plan` says.
pub fn plan_views(
    world: &World,
    goal: Pose,
    plan: ViewPlan,
    rng: &mut SimRng,
) -> Result<Vec<(Pose, bool)>> {
    let look_alikes = plan.look_alikes;
    let mut views = vec![(
        nearby_pose(
            world,
            goal,
            plan.positive_radius_m,
            plan.positive_heading_deg,
            rng,
        ),
        true,
    )];
    let far = |q: &Pose| (q.position - goal.position).length() >= plan.negative_min_distance_m;
    let mut found = 0;
    for _ in 0..4 * look_alikes {
        if found == look_alikes {
            break;
        }
        let q = nearby_pose(
            world,
            goal,
            LOOK_ALIKE_RADIUS_M,
            LOOK_ALIKE_HEADING_DEG,
            rng,
        );
        if far(&q) {
            views.push((q, false));
            found += 1;
        }
    }
    for _ in 0..6 {
        let q = nearby_pose(world, goal, NEAR_NEGATIVE_RADIUS_M, 180.0, rng);
        if far(&q) {
            views.push((q, false));
            break;
        }
    }
    for _ in 0..8 {
        if views.len() >= 4 + found {
            break;
        }
        let q = random_pose(world, rng)?;
        if far(&q) {
            views.push((q, false));
        }
    }
    Ok(views)
}

/// Renders `pose` in `world` as RGB (and depth when `depth` is asked for).
pub(crate) fn render_view(
    world: &World,
    cam: &Camera,
    pose: &Pose,
    depth: bool,
) -> Result<(image::RgbImage, Vec<f32>)> {
    let res = cam.width();
    let mut rgb = vec![0u8; res * cam.height() * 3];
    let mut d = vec![0f32; if depth { res * cam.height() } else { 0 }];
    world
        .renderer
        .render(
            cam,
            pose,
            FrameMut {
                rgb: &mut rgb,
                depth: depth.then_some(d.as_mut_slice()),
                semantic: None,
            },
        )
        .map_err(|e| anyhow::anyhow!("rendering scene {}: {e}", world.scene.seed()))?;
    let img = image::RgbImage::from_raw(res as u32, cam.height() as u32, rgb)
        .context("rendered frame does not match the camera")?;
    Ok((img, d))
}

/// `pose`'s view in `world` as the frame-goal encoders take it: `[3, res, res]`, 0..255.
/// Renders `poses` (in parallel) as the encoders' inputs.
pub fn render_view_inputs(world: &World, cam: &Camera, poses: &[Pose]) -> Result<Vec<Tensor>> {
    poses
        .par_iter()
        .map(|p| view_input(world, cam, p))
        .collect()
}

fn view_input(world: &World, cam: &Camera, pose: &Pose) -> Result<Tensor> {
    let (img, _) = render_view(world, cam, pose, false)?;
    let (w, h) = img.dimensions();
    Frame::packed(w, h, PixelEncoding::Rgb8, img.into_raw())?
        .to_tensor(cam.width(), &candle_core::Device::Cpu)
}

/// Renders and embeds `goals_per_house` goal poses with their views (as `plan` says) in every
/// house of `houses`, with the map correlations of a head
/// comparing maps of grid `map` (None: none). Views are embedded as `view` sees
/// them; goals by `goal_encoder` from the goal pose's view as its modality sees it: the image
/// itself (ImageNav) or its edgemap (ViewNav).
#[allow(clippy::too_many_arguments)]
pub fn reach_pairs(
    houses: &Houses,
    view: ViewEncoder<'_>,
    goal_encoder: &dyn GoalEncoder,
    embedding_size: usize,
    res: usize,
    goals_per_house: usize,
    plan: ViewPlan,
    map: Option<MapGrid>,
    seed: u64,
) -> Result<ReachPairs> {
    plan.check()?;
    let modality = goal_encoder.modality();
    if !matches!(modality, GoalModality::Image | GoalModality::Edgemap) {
        bail!("pose-goal reach pairs are for image and edgemap goals, not {modality}")
    }
    let cam = camera(res)?;
    let mut out = ReachPairs::with_maps(embedding_size, map);
    for world in &houses.worlds {
        let mut rng = SimRng::new(seed ^ world.scene.seed().wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut goal_poses = Vec::new();
        let mut views = Vec::new();
        for g in 0..goals_per_house {
            let goal = random_pose(world, &mut rng)?;
            goal_poses.push(goal);
            for (p, positive) in plan_views(world, goal, plan, &mut rng)? {
                views.push((g, p, positive));
            }
        }
        let goal_inputs = pose_goal_inputs(world, &cam, &goal_poses, goal_encoder)?;
        out.push_house(world, &cam, view, goal_encoder, &goal_inputs, &views)?;
    }
    Ok(out)
}

/// The goal inputs `goal_encoder` takes for goal views at `poses`: the rendered image (image
/// goals) or its edgemap (edgemap goals), prepared.
pub fn pose_goal_inputs(
    world: &World,
    cam: &Camera,
    poses: &[Pose],
    goal_encoder: &dyn GoalEncoder,
) -> Result<Vec<Tensor>> {
    poses
        .par_iter()
        .map(|p| {
            let data = match goal_encoder.modality() {
                GoalModality::Edgemap => {
                    let (img, depth) = render_view(world, cam, p, true)?;
                    GoalData::Edgemap(edgemap(&img, Some(&depth), &EdgeParams::default()))
                }
                _ => GoalData::Image(render_view(world, cam, p, false)?.0),
            };
            goal_encoder.prepare(&to_node_goal(&data)?)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_goal_gets_one_positive_near_it_and_negatives_away_from_it() {
        let houses = Houses::generate(&crate::sim_views::healthy_seeds(&[11, 12])).unwrap();
        let world = &houses.worlds[0];
        let mut rng = SimRng::new(3);
        let mut look_alikes = 0;
        for _ in 0..20 {
            let goal = random_pose(world, &mut rng).unwrap();
            let plan = ViewPlan {
                look_alikes: 2,
                ..ViewPlan::default()
            };
            let views = plan_views(world, goal, plan, &mut rng).unwrap();
            assert!(views[0].1 && views.iter().skip(1).all(|v| !v.1));
            assert!(views.len() >= 2, "{views:?}");
            let dh =
                |p: &Pose| zsel_sim_bridge::metrics::heading_difference(p.heading, goal.heading);
            look_alikes += views[1..]
                .iter()
                .filter(|(p, _)| {
                    (p.position - goal.position).length() <= LOOK_ALIKE_RADIUS_M + 1e-4
                        && dh(p) <= LOOK_ALIKE_HEADING_DEG.to_radians() + 1e-4
                })
                .count();
            let d = |p: &Pose| (p.position - goal.position).length();
            assert!(d(&views[0].0) <= POSITIVE_RADIUS_M + 1e-4);
            let dh = zsel_sim_bridge::metrics::heading_difference(views[0].0.heading, goal.heading);
            assert!(dh <= POSITIVE_HEADING_DEG.to_radians() + 1e-4);
            assert!(views[1..]
                .iter()
                .all(|(p, _)| d(p) >= NEGATIVE_MIN_DISTANCE_M));
        }
        // Two asked for per goal; open floor lets most goals have both.
        assert!(
            look_alikes >= 25,
            "{look_alikes} look-alike negatives in 20 goals"
        );
    }

    #[test]
    fn map_pairs_correlate_each_view_with_its_own_goal() -> Result<()> {
        use zsel_node::model_files::{Manifest, Model};
        use zsel_node::nn::ReachFeatures;
        let dev = candle_core::Device::Cpu;
        let model = Model::init(
            Manifest::reference(32),
            3,
            zsel_node::nn::Kernels::Stock,
            &dev,
        )?;
        let enc = model.goal_encoders[&GoalModality::Image].net.as_ref();
        let view = ViewEncoder {
            view: zsel_node::goal::ReachView::Image,
            encoder: enc,
        };
        let houses = Houses::generate(&crate::sim_views::healthy_seeds(&[11]))?;
        let world = &houses.worlds[0];
        let cam = camera(32)?;
        let mut rng = SimRng::new(9);
        let goals: Vec<Pose> = (0..2)
            .map(|_| random_pose(world, &mut rng))
            .collect::<Result<_>>()?;
        let plan: Vec<(usize, Pose, bool)> = vec![
            (1, random_pose(world, &mut rng)?, true),
            (0, random_pose(world, &mut rng)?, false),
            (1, random_pose(world, &mut rng)?, false),
        ];
        let goal_inputs: Vec<Tensor> = goals
            .iter()
            .map(|p| view_input(world, &cam, p))
            .collect::<Result<_>>()?;
        // 32² input: the third block's map is 2×2, so 16 correlations per view.
        let mut pairs = ReachPairs::with_maps(128, Some(MapGrid { block: 3, cells: 4 }));
        pairs.push_house(world, &cam, view, enc, &goal_inputs, &plan)?;
        assert_eq!(pairs.correlations.len(), 3 * 16);
        let features = |x: &Tensor| -> Result<ReachFeatures> {
            Ok(view.view.features(enc, &x.unsqueeze(0)?, Some(3))?)
        };
        for (i, (g, pose, _)) in plan.iter().enumerate() {
            let v = features(&view_input(world, &cam, pose)?)?;
            let goal = features(&goal_inputs[*g])?;
            let want = map_correlation(v.map.as_ref().unwrap(), goal.map.as_ref().unwrap())?
                .flatten_all()?
                .to_vec1::<f32>()?;
            let got = &pairs.correlations[i * 16..(i + 1) * 16];
            for (a, b) in want.iter().zip(got) {
                assert!((a - b).abs() < 1e-5, "view {i}: {want:?} vs {got:?}");
            }
        }
        // Pairs with and without maps do not mix.
        assert!(pairs.append(ReachPairs::new(128)).is_err());
        Ok(())
    }

    #[test]
    fn the_plan_sets_how_near_positives_and_negatives_lie() {
        let houses = Houses::generate(&crate::sim_views::healthy_seeds(&[11])).unwrap();
        let world = &houses.worlds[0];
        let mut rng = SimRng::new(4);
        let plan = ViewPlan {
            look_alikes: 2,
            positive_radius_m: 0.5,
            positive_heading_deg: 60.0,
            negative_min_distance_m: 1.0,
        };
        let (mut beyond_half, mut beyond_30) = (0, 0);
        for _ in 0..30 {
            let goal = random_pose(world, &mut rng).unwrap();
            let views = plan_views(world, goal, plan, &mut rng).unwrap();
            let d = (views[0].0.position - goal.position).length();
            assert!(
                views[0].1 && d <= 0.5 + 1e-4,
                "positive {d} m from its goal"
            );
            let turned =
                zsel_sim_bridge::metrics::heading_difference(views[0].0.heading, goal.heading)
                    .to_degrees();
            assert!(turned <= 60.0 + 1e-3, "positive {turned}° off its goal");
            beyond_30 += (turned > 30.0) as usize;
            for (p, _) in &views[1..] {
                assert!((p.position - goal.position).length() >= 1.0, "{p:?}");
            }
            let wide = plan_views(world, goal, ViewPlan::default(), &mut rng).unwrap();
            beyond_half += ((wide[0].0.position - goal.position).length() > 0.5) as usize;
        }
        assert!(
            beyond_half > 0,
            "the default 0.9 m radius never went past 0.5 m"
        );
        assert!(beyond_30 > 0, "a 60° bound never went past 30°");
        let bad = ViewPlan {
            positive_heading_deg: 0.0,
            ..ViewPlan::default()
        };
        assert!(bad.check().is_err());
        assert!(plan.check().is_ok());
    }

    #[test]
    fn no_look_alikes_unless_asked() {
        let houses = Houses::generate(&crate::sim_views::healthy_seeds(&[11])).unwrap();
        let world = &houses.worlds[0];
        let (mut a, mut b) = (SimRng::new(5), SimRng::new(5));
        for _ in 0..10 {
            let goal = random_pose(world, &mut a).unwrap();
            let _ = random_pose(world, &mut b).unwrap();
            let plain = plan_views(world, goal, ViewPlan::default(), &mut a).unwrap();
            let three = ViewPlan {
                look_alikes: 3,
                ..ViewPlan::default()
            };
            let more = plan_views(world, goal, three, &mut b).unwrap();
            assert!(
                plain.len() <= 4 && more.len() > plain.len(),
                "{plain:?} {more:?}"
            );
        }
    }
}
