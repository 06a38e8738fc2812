//! Top-down maps: rooms in their floor colours, walls, furniture footprints coloured by
//! class, unreachable free space hatched, then paths, goals and the agent drawn on top.

use super::colour::class_colour;
use crate::nav::OccupancyGrid;
use crate::scene::{Footprint, Pose, Scene};
use glam::Vec2;
use std::path::Path;

/// An RGB raster of a house seen from above (+y up in the image).
#[derive(Clone, Debug)]
pub struct TopDownMap {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// RGB bytes, row-major.
    pub rgb: Vec<u8>,
    origin: Vec2,
    px_per_m: f32,
}

impl TopDownMap {
    /// Draws the house at `px_per_m` pixels per metre; with a grid, blocked-but-inside cells
    /// are shaded and free cells outside the main component marked in red.
    pub fn new(scene: &Scene, grid: Option<&OccupancyGrid>, px_per_m: f32) -> TopDownMap {
        let b = scene.bounds().expanded(0.2);
        let width = (b.width() * px_per_m).ceil() as usize;
        let height = (b.height() * px_per_m).ceil() as usize;
        let mut m = TopDownMap {
            width,
            height,
            rgb: vec![255; width * height * 3],
            origin: b.min,
            px_per_m,
        };
        for y in 0..height {
            for x in 0..width {
                let p = m.world(x, y);
                let mut c = [255u8, 255, 255];
                if let Some(r) = scene.room_at(p) {
                    let f = scene.rooms()[r as usize].floor.top_texel(p.x, p.y);
                    c = [
                        (f[0] * 0.5 + 110.0) as u8,
                        (f[1] * 0.5 + 110.0) as u8,
                        (f[2] * 0.5 + 110.0) as u8,
                    ];
                }
                if let Some(g) = grid {
                    if scene.room_at(p).is_some() && !g.is_free(p) {
                        c = c.map(|v| (v as f32 * 0.8) as u8);
                    } else if g.is_free(p) && !g.is_navigable(p) {
                        c = [230, 120, 120];
                    }
                }
                m.put(x, y, c);
            }
        }
        for op in scene.object_parts() {
            if op.part.z_max <= 0.03 {
                continue;
            }
            let kind = scene.objects()[op.object].kind;
            let c = class_colour(kind.class_code());
            m.fill_footprint(&op.part.footprint, c);
        }
        for w in scene.walls() {
            m.fill_footprint(
                &w.footprint,
                if w.z_min > 0.01 {
                    [120, 120, 120]
                } else {
                    [30, 30, 30]
                },
            );
        }
        m
    }

    fn world(&self, x: usize, y: usize) -> Vec2 {
        Vec2::new(
            self.origin.x + (x as f32 + 0.5) / self.px_per_m,
            self.origin.y + (self.height as f32 - y as f32 - 0.5) / self.px_per_m,
        )
    }

    /// Pixel coordinates of a world point.
    pub fn pixel(&self, p: Vec2) -> (f32, f32) {
        (
            (p.x - self.origin.x) * self.px_per_m,
            self.height as f32 - (p.y - self.origin.y) * self.px_per_m,
        )
    }

    fn put(&mut self, x: usize, y: usize, c: [u8; 3]) {
        if x < self.width && y < self.height {
            let k = (y * self.width + x) * 3;
            self.rgb[k..k + 3].copy_from_slice(&c);
        }
    }

    fn fill_footprint(&mut self, f: &Footprint, c: [u8; 3]) {
        let b = f.bounds();
        let (x0, y1) = self.pixel(b.min);
        let (x1, y0) = self.pixel(b.max);
        for y in (y0.floor().max(0.0) as usize)..(y1.ceil().max(0.0) as usize).min(self.height) {
            for x in (x0.floor().max(0.0) as usize)..(x1.ceil().max(0.0) as usize).min(self.width) {
                if f.distance_to(self.world(x, y)) <= 0.5 / self.px_per_m {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// Draws a filled disc of `radius_m` at a world point.
    pub fn draw_disc(&mut self, p: Vec2, radius_m: f32, c: [u8; 3]) {
        let (cx, cy) = self.pixel(p);
        let r = (radius_m * self.px_per_m).max(1.0);
        for y in (cy - r).floor() as i64..=(cy + r).ceil() as i64 {
            for x in (cx - r).floor() as i64..=(cx + r).ceil() as i64 {
                let (dx, dy) = (x as f32 + 0.5 - cx, y as f32 + 0.5 - cy);
                if x >= 0 && y >= 0 && dx * dx + dy * dy <= r * r {
                    self.put(x as usize, y as usize, c);
                }
            }
        }
    }

    /// Draws a polyline through world points, `width_m` wide.
    pub fn draw_path(&mut self, points: &[Vec2], width_m: f32, c: [u8; 3]) {
        for w in points.windows(2) {
            let len = (w[1] - w[0]).length();
            let n = ((len * self.px_per_m * 2.0).ceil() as usize).max(1);
            for s in 0..=n {
                self.draw_disc(
                    w[0] + (w[1] - w[0]) * (s as f32 / n as f32),
                    width_m * 0.5,
                    c,
                );
            }
        }
    }

    /// Draws the agent: a disc with a heading tick.
    pub fn draw_agent(&mut self, pose: &Pose, c: [u8; 3]) {
        self.draw_disc(pose.position, 0.12, c);
        self.draw_path(
            &[pose.position, pose.position + pose.forward() * 0.35],
            0.05,
            c,
        );
    }

    /// Writes the map as a PNG.
    pub fn save_png(&self, path: impl AsRef<Path>) -> anyhow::Result<()> {
        super::write_rgb_png(path, self.width, self.height, &self.rgb)
    }
}
