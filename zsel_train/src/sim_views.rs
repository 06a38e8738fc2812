//! Rendered views of the simulator's houses for the offline stages: random navigable poses,
//! their RGB, which goal categories are visible (from the semantic buffer) and which room type
//! the camera stands in. Feeds pretraining (pairs of nearby views) and distillation (a bank of
//! labelled views).

use std::sync::Arc;

use anyhow::{bail, Context, Result};
use glam::Vec2;
use rayon::prelude::*;
use zsel_msgs::{ObjectCategory, RoomType};
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::render::{Camera, CameraConfig, FrameMut, SemanticPixel};
use zsel_sim_bridge::scene::{Pose, SimRng};
use zsel_sim_bridge::task::World;

use crate::pretrain::{ViewPairBatch, ViewPairSource, NO_ROOM_LABEL};

/// Houses generated from seeds, kept in memory.
pub struct Houses {
    /// The worlds (scene, renderer, occupancy grid).
    pub worlds: Vec<Arc<World>>,
}

impl Houses {
    /// Generates the houses of `seeds` in parallel; seeds whose generation fails (a simulator
    /// bug) are skipped and named on stderr, so one bad house does not stop a run.
    pub fn generate(seeds: &[u64]) -> Result<Self> {
        let (worlds, bad) = generate_checked(seeds);
        if !bad.is_empty() {
            eprintln!(
                "warning: skipped {} house(s) whose generation failed: {bad:?}",
                bad.len()
            );
        }
        if worlds.is_empty() {
            bail!("none of the {} scene seeds gave a house", seeds.len());
        }
        if let Some(w) = worlds.iter().find(|w| w.grid.navigable_cells() == 0) {
            bail!("scene {} has no navigable cell", w.scene.seed());
        }
        Ok(Houses { worlds })
    }
}

/// Generates every seed's world, catching panics inside the simulator's generator: returns the
/// worlds that were built and the seeds that failed.
pub fn generate_checked(seeds: &[u64]) -> (Vec<Arc<World>>, Vec<u64>) {
    let nav = NavConfig::default();
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let results: Vec<(u64, Option<Arc<World>>)> = seeds
        .par_iter()
        .map(|s| {
            (
                *s,
                std::panic::catch_unwind(|| Arc::new(World::generate(*s, &nav))).ok(),
            )
        })
        .collect();
    std::panic::set_hook(hook);
    let mut worlds = Vec::with_capacity(results.len());
    let mut bad = Vec::new();
    for (s, w) in results {
        match w {
            Some(w) => worlds.push(w),
            None => bad.push(s),
        }
    }
    (worlds, bad)
}

/// The seeds of `seeds` whose houses generate (see [`generate_checked`]).
pub fn healthy_seeds(seeds: &[u64]) -> Vec<u64> {
    let (worlds, bad) = generate_checked(seeds);
    if !bad.is_empty() {
        eprintln!(
            "warning: skipped {} house(s) whose generation failed: {bad:?}",
            bad.len()
        );
    }
    worlds.iter().map(|w| w.scene.seed()).collect()
}

/// One rendered, labelled view.
#[derive(Clone, Debug)]
pub struct LabelledView {
    /// Scene seed.
    pub scene_seed: u64,
    /// Camera pose.
    pub pose: Pose,
    /// RGB, R×R×3.
    pub rgb: Vec<u8>,
    /// Depth in metres, R×R (for edgemaps).
    pub depth: Vec<f32>,
    /// Fraction of the image each goal category covers.
    pub category_fraction: [f32; 6],
    /// Room type the camera stands in.
    pub room: Option<RoomType>,
}

impl LabelledView {
    /// Whether `category` covers at least `min_fraction` of the view.
    pub fn shows(&self, category: ObjectCategory, min_fraction: f32) -> bool {
        self.category_fraction[category.index()] >= min_fraction
    }

    /// Whether any pixel shows `category` (negatives must not even partly show it).
    pub fn shows_any(&self, category: ObjectCategory) -> bool {
        self.category_fraction[category.index()] > 0.0
    }
}

/// Renders `pose` in `world` at side `res` with labels.
pub fn render_labelled(world: &World, camera: &Camera, pose: Pose) -> Result<LabelledView> {
    let (w, h) = (camera.width(), camera.height());
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![0f32; w * h];
    let mut sem = vec![SemanticPixel::default(); w * h];
    world
        .renderer
        .render(
            camera,
            &pose,
            FrameMut {
                rgb: &mut rgb,
                depth: Some(&mut depth),
                semantic: Some(&mut sem),
            },
        )
        .with_context(|| format!("rendering scene {}", world.scene.seed()))?;
    let mut counts = [0usize; 6];
    for s in &sem {
        if let Some(c) = s.category() {
            counts[c.index()] += 1;
        }
    }
    let total = (w * h).max(1) as f32;
    let category_fraction = counts.map(|c| c as f32 / total);
    let room = world
        .scene
        .room_at(pose.position)
        .and_then(|id| world.scene.rooms().iter().find(|r| r.id == id))
        .map(|r| r.room_type);
    Ok(LabelledView {
        scene_seed: world.scene.seed(),
        pose,
        rgb,
        depth,
        category_fraction,
        room,
    })
}

/// A square camera of side `res` (90° FoV, 1.25 m).
pub fn camera(res: usize) -> Result<Camera> {
    Camera::new(CameraConfig::with_size(res, res))
        .map_err(|e| anyhow::anyhow!("camera {res}×{res}: {e}"))
}

/// A random navigable pose in `world`.
pub fn random_pose(world: &World, rng: &mut SimRng) -> Result<Pose> {
    let p = world
        .grid
        .sample_navigable(rng)
        .with_context(|| format!("scene {} has no navigable point", world.scene.seed()))?;
    Ok(Pose {
        position: p,
        heading: rng.uniform(-std::f32::consts::PI, std::f32::consts::PI),
    })
}

/// A pose near `pose`: within `radius` metres in the open (navigable, straight line free) and
/// within `heading_deg` degrees of its heading; the pose itself when no nearby point is free.
pub fn nearby_pose(
    world: &World,
    pose: Pose,
    radius: f32,
    heading_deg: f32,
    rng: &mut SimRng,
) -> Pose {
    let dh = heading_deg.to_radians();
    let heading = pose.heading + rng.uniform(-dh, dh);
    for _ in 0..12 {
        let r = radius * rng.next_f32().sqrt();
        let a = rng.uniform(-std::f32::consts::PI, std::f32::consts::PI);
        let q = pose.position + Vec2::new(a.cos(), a.sin()) * r;
        if world.grid.is_navigable(q) && world.grid.is_segment_free(pose.position, q) {
            return Pose {
                position: q,
                heading,
            };
        }
    }
    Pose {
        position: pose.position,
        heading,
    }
}

/// Pretraining pairs from a set of houses.
pub struct SimViewPairs {
    houses: Houses,
    camera: Camera,
    res: usize,
    radius: f32,
    heading_deg: f32,
    min_fraction: f32,
    rng: SimRng,
}

impl SimViewPairs {
    /// Pairs at side `res`; positives within `radius` m and `heading_deg` degrees.
    pub fn new(
        houses: Houses,
        res: usize,
        radius: f32,
        heading_deg: f32,
        min_fraction: f32,
        seed: u64,
    ) -> Result<Self> {
        Ok(SimViewPairs {
            houses,
            camera: camera(res)?,
            res,
            radius,
            heading_deg,
            min_fraction,
            rng: SimRng::new(seed),
        })
    }
}

fn room_label(room: Option<RoomType>) -> u32 {
    room.map(|r| r.index() as u32).unwrap_or(NO_ROOM_LABEL)
}

impl ViewPairSource for SimViewPairs {
    fn batch(&mut self, pairs: usize) -> Result<ViewPairBatch> {
        let mut plan = Vec::with_capacity(pairs);
        for _ in 0..pairs {
            let w = self.rng.below(self.houses.worlds.len());
            let world = &self.houses.worlds[w];
            let a = random_pose(world, &mut self.rng)?;
            let b = nearby_pose(world, a, self.radius, self.heading_deg, &mut self.rng);
            plan.push((w, a, b));
        }
        let views: Vec<Result<(LabelledView, LabelledView)>> = plan
            .par_iter()
            .map(|(w, a, b)| {
                let world = &self.houses.worlds[*w];
                Ok((
                    render_labelled(world, &self.camera, *a)?,
                    render_labelled(world, &self.camera, *b)?,
                ))
            })
            .collect();
        let mut out = ViewPairBatch {
            pairs,
            resolution: self.res,
            ..Default::default()
        };
        let mut second_visible = Vec::new();
        let mut second_room = Vec::new();
        for v in views {
            let (a, b) = v?;
            out.first.extend_from_slice(&a.rgb);
            out.second.extend_from_slice(&b.rgb);
            for c in ObjectCategory::ALL {
                out.visible
                    .push(a.shows(c, self.min_fraction) as u32 as f32);
                second_visible.push(b.shows(c, self.min_fraction) as u32 as f32);
            }
            out.room.push(room_label(a.room));
            second_room.push(room_label(b.room));
        }
        out.visible.extend(second_visible);
        out.room.extend(second_room);
        Ok(out)
    }
}

/// A bank of labelled views: `per_scene` random poses in every house.
pub fn view_bank(
    houses: &Houses,
    res: usize,
    per_scene: usize,
    seed: u64,
) -> Result<Vec<LabelledView>> {
    let cam = camera(res)?;
    let views: Vec<Result<Vec<LabelledView>>> = houses
        .worlds
        .par_iter()
        .map(|world| {
            let mut rng =
                SimRng::new(seed ^ world.scene.seed().wrapping_mul(0x9E37_79B9_7F4A_7C15));
            (0..per_scene)
                .map(|_| render_labelled(world, &cam, random_pose(world, &mut rng)?))
                .collect()
        })
        .collect();
    let mut out = Vec::new();
    for v in views {
        out.extend(v?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use zsel_sim_bridge::scene::{scene_seeds, SceneSplit};

    #[test]
    fn pairs_have_the_promised_shapes_and_labels() {
        let seeds: Vec<u64> = scene_seeds(SceneSplit::Train).take(2).collect();
        let mut src =
            SimViewPairs::new(Houses::generate(&seeds).unwrap(), 32, 0.5, 30.0, 0.01, 1).unwrap();
        let b = src.batch(4).unwrap();
        assert_eq!(b.first.len(), 4 * 32 * 32 * 3);
        assert_eq!(b.second.len(), b.first.len());
        assert_eq!(b.visible.len(), 2 * 4 * 6);
        assert_eq!(b.room.len(), 8);
        assert!(b.visible.iter().all(|v| *v == 0.0 || *v == 1.0));
        // Views are not blank.
        assert!(b.first.iter().any(|p| *p != b.first[0]));
    }

    #[test]
    fn bank_views_stand_in_rooms_and_see_objects() {
        let seeds: Vec<u64> = scene_seeds(SceneSplit::Train).take(3).collect();
        let bank = view_bank(&Houses::generate(&seeds).unwrap(), 32, 20, 2).unwrap();
        assert_eq!(bank.len(), 60);
        let in_rooms = bank.iter().filter(|v| v.room.is_some()).count();
        assert!(in_rooms > 40, "{in_rooms} of 60 views inside a room");
        let seeing = bank
            .iter()
            .filter(|v| v.category_fraction.iter().any(|f| *f > 0.01))
            .count();
        assert!(seeing > 5, "{seeing} of 60 views show a goal category");
    }
}
