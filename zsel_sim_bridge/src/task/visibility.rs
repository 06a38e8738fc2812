//! Line of sight on the floor plan at camera height: which cells an object can be seen from by
//! turning in place. ObjectNav's goal region is the set of navigable cells within 1 m of an
//! instance with a clear sight line to it (habitat's "view points"); the render-based check in
//! the tests confirms the approximation.

use crate::scene::{Footprint, Scene};
use glam::Vec2;

/// Camera height (m) at which sight lines are tested.
const EYE_HEIGHT: f32 = 1.25;
/// Raster cell (m) of the occlusion map.
const CELL: f32 = 0.05;

/// Which floor cells block sight at camera height: walls and door jambs, and furniture parts
/// reaching above the camera.
#[derive(Clone, Debug)]
pub struct OcclusionMap {
    origin: Vec2,
    width: usize,
    height: usize,
    /// Per cell: the object index whose part blocks there (`u32::MAX - 1` for walls, `u32::MAX` free).
    blocker: Vec<u32>,
}

const FREE: u32 = u32::MAX;
const WALL: u32 = u32::MAX - 1;

impl OcclusionMap {
    /// Rasterizes the scene's walls and tall furniture.
    pub fn new(scene: &Scene) -> OcclusionMap {
        let b = scene.bounds();
        let origin = b.min;
        let width = ((b.max.x - b.min.x) / CELL).ceil() as usize + 1;
        let height = ((b.max.y - b.min.y) / CELL).ceil() as usize + 1;
        let mut map = OcclusionMap {
            origin,
            width,
            height,
            blocker: vec![FREE; width * height],
        };
        for w in scene.walls() {
            if w.z_min < EYE_HEIGHT && w.z_max > EYE_HEIGHT {
                map.fill(&w.footprint, WALL);
            }
        }
        for p in scene.object_parts() {
            if p.part.z_min < EYE_HEIGHT && p.part.z_max > EYE_HEIGHT {
                map.fill(&p.part.footprint, p.object as u32);
            }
        }
        map
    }

    fn fill(&mut self, f: &Footprint, value: u32) {
        let r = f.bounds();
        let (x0, y0) = self.cell_of(r.min);
        let (x1, y1) = self.cell_of(r.max);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let c = self.origin + Vec2::new(x as f32 + 0.5, y as f32 + 0.5) * CELL;
                if f.distance_to(c) == 0.0 {
                    let i = y * self.width + x;
                    if self.blocker[i] != WALL {
                        self.blocker[i] = value;
                    }
                }
            }
        }
    }

    fn cell_of(&self, p: Vec2) -> (usize, usize) {
        let q = (p - self.origin) / CELL;
        (
            (q.x.floor().max(0.0) as usize).min(self.width - 1),
            (q.y.floor().max(0.0) as usize).min(self.height - 1),
        )
    }

    /// Whether the straight sight line from `from` to `to` is clear, ignoring parts of `target`
    /// (the object looked at).
    pub fn clear(&self, from: Vec2, to: Vec2, target: Option<usize>) -> bool {
        let d = to - from;
        let steps = (d.length() / (CELL * 0.5)).ceil() as usize;
        for s in 0..=steps {
            let p = from + d * (s as f32 / steps.max(1) as f32);
            let (x, y) = self.cell_of(p);
            let b = self.blocker[y * self.width + x];
            if b != FREE && Some(b as usize) != target {
                return false;
            }
        }
        true
    }

    /// Whether object `index` of the scene is visible from `from` by turning in place: a clear
    /// sight line to its centre or to a point inset from one of its corners.
    pub fn object_visible(&self, scene: &Scene, index: usize, from: Vec2) -> bool {
        let o = &scene.objects()[index];
        let (s, c) = o.yaw.sin_cos();
        let (ax, ay) = (Vec2::new(c, s), Vec2::new(-s, c));
        let (hd, hw) = (o.size.x * 0.4, o.size.y * 0.4);
        let points = [
            o.position,
            o.position + ax * hd + ay * hw,
            o.position + ax * hd - ay * hw,
            o.position - ax * hd + ay * hw,
            o.position - ax * hd - ay * hw,
        ];
        points.iter().any(|&p| self.clear(from, p, Some(index)))
    }
}

/// Straight-line distance (m) from `p` to the nearest of an object's parts.
pub fn distance_to_object(scene: &Scene, index: usize, p: Vec2) -> f32 {
    scene
        .object_parts()
        .iter()
        .filter(|part| part.object == index)
        .map(|part| part.part.footprint.distance_to(p))
        .fold(f32::INFINITY, f32::min)
}
