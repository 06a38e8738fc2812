//! The occupancy grid: square cells (5 cm by default) whose centre the agent's centre may
//! occupy without its cylinder touching a wall or a piece of furniture lower than its height.

use crate::scene::{Footprint, Rect, Scene, SimRng};
use glam::Vec2;

/// How the grid is built.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NavConfig {
    /// Cell side, metres (≤ 0.05 recommended).
    pub cell_size: f32,
    /// Agent cylinder radius, metres.
    pub agent_radius: f32,
    /// Agent height: prisms starting at or above it do not block.
    pub agent_height: f32,
    /// Prisms no taller than this (rugs) do not block.
    pub min_obstacle_height: f32,
}

impl Default for NavConfig {
    fn default() -> Self {
        NavConfig {
            cell_size: 0.05,
            agent_radius: 0.1,
            agent_height: 1.5,
            min_obstacle_height: 0.03,
        }
    }
}

/// Free / blocked cells for the agent's centre, plus the main connected component (the cells
/// from which every room is reachable).
#[derive(Clone, Debug)]
pub struct OccupancyGrid {
    pub(super) origin: Vec2,
    pub(super) cell: f32,
    pub(super) nx: usize,
    pub(super) ny: usize,
    pub(super) free: Vec<bool>,
    pub(super) reachable: Vec<bool>,
    reachable_cells: Vec<u32>,
    config: NavConfig,
}

impl OccupancyGrid {
    /// Rasterizes a scene's walls and blocking furniture, inflated by the agent radius.
    pub fn from_scene(scene: &Scene, config: &NavConfig) -> OccupancyGrid {
        let b = scene.bounds();
        let mut obstacles: Vec<Footprint> = scene
            .walls()
            .iter()
            .filter(|w| w.z_min < config.agent_height)
            .map(|w| w.footprint)
            .collect();
        obstacles.extend(
            scene
                .object_parts()
                .iter()
                .filter(|p| {
                    p.part.z_min < config.agent_height && p.part.z_max > config.min_obstacle_height
                })
                .map(|p| p.part.footprint),
        );
        let rooms: Vec<Rect> = scene.rooms().iter().map(|r| r.rect).collect();
        OccupancyGrid::from_obstacles(b, &rooms, &obstacles, config)
    }

    /// A grid over `bounds` where only points inside `areas` can be free, with `obstacles`
    /// inflated by the agent radius (also used for hand-made test maps).
    pub fn from_obstacles(
        bounds: Rect,
        areas: &[Rect],
        obstacles: &[Footprint],
        config: &NavConfig,
    ) -> OccupancyGrid {
        let cell = config.cell_size;
        let nx = (bounds.width() / cell).ceil().max(1.0) as usize;
        let ny = (bounds.height() / cell).ceil().max(1.0) as usize;
        let origin = bounds.min;
        let center = |i: usize, j: usize| {
            origin + Vec2::new((i as f32 + 0.5) * cell, (j as f32 + 0.5) * cell)
        };
        let mut free = vec![false; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let p = center(i, j);
                free[j * nx + i] = areas.iter().any(|a| a.contains(p));
            }
        }
        let r = config.agent_radius;
        for o in obstacles {
            let ob = o.bounds().expanded(r);
            let i0 = (((ob.min.x - origin.x) / cell).floor().max(0.0)) as usize;
            let j0 = (((ob.min.y - origin.y) / cell).floor().max(0.0)) as usize;
            let i1 = ((((ob.max.x - origin.x) / cell).ceil()) as usize).min(nx);
            let j1 = ((((ob.max.y - origin.y) / cell).ceil()) as usize).min(ny);
            for j in j0..j1 {
                for i in i0..i1 {
                    let k = j * nx + i;
                    if free[k] && o.distance_to(center(i, j)) < r {
                        free[k] = false;
                    }
                }
            }
        }
        let mut grid = OccupancyGrid {
            origin,
            cell,
            nx,
            ny,
            free,
            reachable: Vec::new(),
            reachable_cells: Vec::new(),
            config: *config,
        };
        grid.label_main_component();
        grid
    }

    fn label_main_component(&mut self) {
        let n = self.nx * self.ny;
        let mut label = vec![u32::MAX; n];
        let mut best = (0usize, u32::MAX);
        let mut next = 0u32;
        let mut stack = Vec::new();
        for s in 0..n {
            if !self.free[s] || label[s] != u32::MAX {
                continue;
            }
            let mut size = 0usize;
            label[s] = next;
            stack.push(s);
            while let Some(k) = stack.pop() {
                size += 1;
                for (nk, _) in self.neighbours8(k) {
                    if label[nk] == u32::MAX {
                        label[nk] = next;
                        stack.push(nk);
                    }
                }
            }
            if size > best.0 {
                best = (size, next);
            }
            next += 1;
        }
        self.reachable = label
            .iter()
            .map(|&l| l == best.1 && l != u32::MAX)
            .collect();
        self.reachable_cells = (0..n as u32)
            .filter(|&k| self.reachable[k as usize])
            .collect();
    }

    /// Free 8-neighbours of cell `k` (diagonals only when both side cells are free) with
    /// their step lengths in cells.
    pub(super) fn neighbours8(&self, k: usize) -> impl Iterator<Item = (usize, f32)> + '_ {
        let (i, j) = ((k % self.nx) as i64, (k / self.nx) as i64);
        const D: [(i64, i64, f32); 8] = [
            (1, 0, 1.0),
            (-1, 0, 1.0),
            (0, 1, 1.0),
            (0, -1, 1.0),
            (1, 1, std::f32::consts::SQRT_2),
            (1, -1, std::f32::consts::SQRT_2),
            (-1, 1, std::f32::consts::SQRT_2),
            (-1, -1, std::f32::consts::SQRT_2),
        ];
        D.iter().filter_map(move |&(di, dj, c)| {
            let ok = self.free_at(i + di, j + dj)
                && (di == 0 || dj == 0 || (self.free_at(i + di, j) && self.free_at(i, j + dj)));
            ok.then(|| ((j + dj) as usize * self.nx + (i + di) as usize, c))
        })
    }

    #[inline]
    pub(super) fn free_at(&self, i: i64, j: i64) -> bool {
        i >= 0
            && j >= 0
            && (i as usize) < self.nx
            && (j as usize) < self.ny
            && self.free[j as usize * self.nx + i as usize]
    }

    /// The settings the grid was built with.
    pub fn config(&self) -> &NavConfig {
        &self.config
    }

    /// Cell side in metres.
    pub fn cell_size(&self) -> f32 {
        self.cell
    }

    /// Cells along x and y.
    pub fn dims(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    /// World position of the grid's (0, 0) corner.
    pub fn origin(&self) -> Vec2 {
        self.origin
    }

    /// The cell holding `p`, if inside the grid.
    pub fn cell_of(&self, p: Vec2) -> Option<(usize, usize)> {
        let i = ((p.x - self.origin.x) / self.cell).floor();
        let j = ((p.y - self.origin.y) / self.cell).floor();
        (i >= 0.0 && j >= 0.0 && (i as usize) < self.nx && (j as usize) < self.ny)
            .then_some((i as usize, j as usize))
    }

    /// Centre of cell (i, j).
    pub fn cell_center(&self, i: usize, j: usize) -> Vec2 {
        self.origin + Vec2::new((i as f32 + 0.5) * self.cell, (j as f32 + 0.5) * self.cell)
    }

    /// Whether the agent's centre may be at `p` (no collision there).
    pub fn is_free(&self, p: Vec2) -> bool {
        self.cell_of(p)
            .is_some_and(|(i, j)| self.free[j * self.nx + i])
    }

    /// Whether `p` is free and in the main connected component (reachable from every room).
    pub fn is_navigable(&self, p: Vec2) -> bool {
        self.cell_of(p)
            .is_some_and(|(i, j)| self.reachable[j * self.nx + i])
    }

    /// Whether cell (i, j) is navigable.
    pub fn is_navigable_cell(&self, i: usize, j: usize) -> bool {
        i < self.nx && j < self.ny && self.reachable[j * self.nx + i]
    }

    /// Whether the agent can slide its centre straight from `a` to `b` without collision
    /// (checked every half cell).
    pub fn is_segment_free(&self, a: Vec2, b: Vec2) -> bool {
        let len = (b - a).length();
        let steps = ((len / (self.cell * 0.5)).ceil() as usize).max(1);
        (0..=steps).all(|s| self.is_free(a + (b - a) * (s as f32 / steps as f32)))
    }

    /// Number of navigable cells.
    pub fn navigable_cells(&self) -> usize {
        self.reachable_cells.len()
    }

    /// Navigable area in square metres.
    pub fn navigable_area(&self) -> f32 {
        self.reachable_cells.len() as f32 * self.cell * self.cell
    }

    /// A uniformly random navigable point (seeded); `None` only if nothing is navigable.
    pub fn sample_navigable(&self, rng: &mut SimRng) -> Option<Vec2> {
        if self.reachable_cells.is_empty() {
            return None;
        }
        let k = self.reachable_cells[rng.below(self.reachable_cells.len())] as usize;
        let jitter = Vec2::new(rng.uniform(-0.45, 0.45), rng.uniform(-0.45, 0.45)) * self.cell;
        Some(self.cell_center(k % self.nx, k / self.nx) + jitter)
    }

    /// The navigable cell centre nearest to `p` within `max_distance`, if any.
    pub fn snap_to_navigable(&self, p: Vec2, max_distance: f32) -> Option<Vec2> {
        if self.is_navigable(p) {
            return Some(p);
        }
        let r = (max_distance / self.cell).ceil() as i64;
        let ci = ((p.x - self.origin.x) / self.cell).floor() as i64;
        let cj = ((p.y - self.origin.y) / self.cell).floor() as i64;
        let mut best: Option<(f32, Vec2)> = None;
        for j in cj - r..=cj + r {
            for i in ci - r..=ci + r {
                if i < 0
                    || j < 0
                    || i as usize >= self.nx
                    || j as usize >= self.ny
                    || !self.reachable[j as usize * self.nx + i as usize]
                {
                    continue;
                }
                let c = self.cell_center(i as usize, j as usize);
                let d = (c - p).length();
                if d <= max_distance && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, c));
                }
            }
        }
        best.map(|(_, c)| c)
    }

    /// Navigable cell centres for which `pred` holds (e.g. inside a room, near an object).
    pub fn navigable_points_where(&self, mut pred: impl FnMut(Vec2) -> bool) -> Vec<Vec2> {
        self.reachable_cells
            .iter()
            .map(|&k| self.cell_center(k as usize % self.nx, k as usize / self.nx))
            .filter(|&p| pred(p))
            .collect()
    }
}
