//! A fine grid of room ids for per-pixel floor, ceiling and wall looks.

use super::NO_ROOM;
use crate::scene::Scene;
use glam::Vec2;

/// Room id per 5 cm cell ([`NO_ROOM`] outside).
#[derive(Clone, Debug)]
pub(super) struct RoomGrid {
    origin: Vec2,
    inv_cell: f32,
    nx: i32,
    ny: i32,
    ids: Vec<u8>,
}

impl RoomGrid {
    pub fn build(scene: &Scene) -> RoomGrid {
        let cell = 0.05f32;
        let b = scene.bounds().expanded(0.5);
        let nx = (b.width() / cell).ceil() as i32;
        let ny = (b.height() / cell).ceil() as i32;
        let mut ids = vec![NO_ROOM; (nx * ny) as usize];
        for iy in 0..ny {
            for ix in 0..nx {
                let p = b.min + Vec2::new((ix as f32 + 0.5) * cell, (iy as f32 + 0.5) * cell);
                if let Some(r) = scene.room_at(p) {
                    ids[(iy * nx + ix) as usize] = r;
                }
            }
        }
        RoomGrid {
            origin: b.min,
            inv_cell: 1.0 / cell,
            nx,
            ny,
            ids,
        }
    }

    /// Room id at a point ([`NO_ROOM`] outside the grid or the rooms).
    #[inline(always)]
    pub fn at(&self, x: f32, y: f32) -> u8 {
        let fx = (x - self.origin.x) * self.inv_cell;
        let fy = (y - self.origin.y) * self.inv_cell;
        // Also false for NaN.
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.nx as f32 && fy < self.ny as f32) {
            return NO_ROOM;
        }
        self.ids[fy as usize * self.nx as usize + fx as usize]
    }
}
