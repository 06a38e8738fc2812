//! Acceleration structures for the column renderer: a uniform 2D grid listing the prisms whose
//! bounds touch each cell (walked cell by cell along each column's ray), and a fine grid of
//! room ids for per-pixel floor, ceiling and wall looks.

use super::column::RenderPrism;
use super::NO_ROOM;
use crate::scene::{Rect, Scene};
use glam::Vec2;

/// Uniform grid of prism lists in compressed rows.
#[derive(Clone, Debug)]
pub(super) struct PrismGrid {
    pub origin: Vec2,
    pub cell: f32,
    pub inv_cell: f32,
    pub nx: i32,
    pub ny: i32,
    /// `start[k]..start[k+1]` indexes `items` for cell k = iy * nx + ix.
    pub start: Vec<u32>,
    pub items: Vec<u32>,
}

impl PrismGrid {
    pub fn build(bounds: Rect, prisms: &[RenderPrism]) -> PrismGrid {
        let cell = 0.5f32;
        let b = bounds.expanded(0.5);
        let nx = ((b.width() / cell).ceil() as i32).max(1);
        let ny = ((b.height() / cell).ceil() as i32).max(1);
        let n = (nx * ny) as usize;
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); n];
        for (i, p) in prisms.iter().enumerate() {
            let r = p.bounds.expanded(1e-3);
            let x0 = (((r.min.x - b.min.x) / cell).floor() as i32).clamp(0, nx - 1);
            let x1 = (((r.max.x - b.min.x) / cell).floor() as i32).clamp(0, nx - 1);
            let y0 = (((r.min.y - b.min.y) / cell).floor() as i32).clamp(0, ny - 1);
            let y1 = (((r.max.y - b.min.y) / cell).floor() as i32).clamp(0, ny - 1);
            for iy in y0..=y1 {
                for ix in x0..=x1 {
                    lists[(iy * nx + ix) as usize].push(i as u32);
                }
            }
        }
        let mut start = Vec::with_capacity(n + 1);
        let mut items = Vec::new();
        for l in &lists {
            start.push(items.len() as u32);
            items.extend_from_slice(l);
        }
        start.push(items.len() as u32);
        PrismGrid {
            origin: b.min,
            cell,
            inv_cell: 1.0 / cell,
            nx,
            ny,
            start,
            items,
        }
    }

    #[inline(always)]
    pub fn cell_items(&self, ix: i32, iy: i32) -> &[u32] {
        let k = (iy * self.nx + ix) as usize;
        &self.items[self.start[k] as usize..self.start[k + 1] as usize]
    }
}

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
