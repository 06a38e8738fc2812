//! Geodesic distances: multi-source Dijkstra over the free cells with a 16-neighbourhood
//! (straight, diagonal and knight moves, each only through free cells), whose shortest paths
//! are within about 3% of the true Euclidean length in open space.

use super::grid::OccupancyGrid;
use glam::Vec2;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Geodesic distance from every cell to a goal set (infinite where unreachable).
#[derive(Clone, Debug)]
pub struct DistanceField {
    origin: Vec2,
    cell: f32,
    nx: usize,
    ny: usize,
    dist: Vec<f32>,
    is_source: Vec<bool>,
}

/// A grid move: (di, dj, length in cells, cells that must also be free).
type Move = (i64, i64, f32, [(i64, i64); 2]);

/// The 16 moves.
const MOVES: [Move; 16] = {
    const S2: f32 = std::f32::consts::SQRT_2;
    const S5: f32 = 2.236_068;
    [
        (1, 0, 1.0, [(1, 0), (1, 0)]),
        (-1, 0, 1.0, [(-1, 0), (-1, 0)]),
        (0, 1, 1.0, [(0, 1), (0, 1)]),
        (0, -1, 1.0, [(0, -1), (0, -1)]),
        (1, 1, S2, [(1, 0), (0, 1)]),
        (1, -1, S2, [(1, 0), (0, -1)]),
        (-1, 1, S2, [(-1, 0), (0, 1)]),
        (-1, -1, S2, [(-1, 0), (0, -1)]),
        (1, 2, S5, [(0, 1), (1, 1)]),
        (-1, 2, S5, [(0, 1), (-1, 1)]),
        (1, -2, S5, [(0, -1), (1, -1)]),
        (-1, -2, S5, [(0, -1), (-1, -1)]),
        (2, 1, S5, [(1, 0), (1, 1)]),
        (2, -1, S5, [(1, 0), (1, -1)]),
        (-2, 1, S5, [(-1, 0), (-1, 1)]),
        (-2, -1, S5, [(-1, 0), (-1, -1)]),
    ]
};

impl OccupancyGrid {
    /// Moves from cell k to free cells: (neighbour, length in metres).
    #[inline]
    fn moves16(&self, k: usize) -> impl Iterator<Item = (usize, f32)> + '_ {
        let (i, j) = ((k % self.nx) as i64, (k / self.nx) as i64);
        MOVES.iter().filter_map(move |&(di, dj, len, via)| {
            let ok = self.free_at(i + di, j + dj)
                && via.iter().all(|&(vi, vj)| self.free_at(i + vi, j + vj));
            ok.then(|| {
                (
                    (j + dj) as usize * self.nx + (i + di) as usize,
                    len * self.cell,
                )
            })
        })
    }

    fn dijkstra(&self, sources: &[(usize, f32)], target: Option<usize>) -> DistanceField {
        let n = self.nx * self.ny;
        let mut dist = vec![f32::INFINITY; n];
        let mut is_source = vec![false; n];
        let mut heap = BinaryHeap::new();
        for &(k, d0) in sources {
            if self.free[k] && d0 < dist[k] {
                dist[k] = d0;
                is_source[k] = true;
                heap.push(Reverse((d0.to_bits(), k as u32)));
            }
        }
        let mut stop_after = f32::INFINITY;
        while let Some(Reverse((bits, k))) = heap.pop() {
            let d = f32::from_bits(bits);
            let k = k as usize;
            if d > dist[k] {
                continue;
            }
            if d > stop_after {
                break;
            }
            if Some(k) == target {
                // The target's neighbours (used for interpolation) settle within 1.5 cells.
                stop_after = d + 1.5 * self.cell;
            }
            for (nk, len) in self.moves16(k) {
                let nd = d + len;
                if nd < dist[nk] {
                    dist[nk] = nd;
                    heap.push(Reverse((nd.to_bits(), nk as u32)));
                }
            }
        }
        DistanceField {
            origin: self.origin,
            cell: self.cell,
            nx: self.nx,
            ny: self.ny,
            dist,
            is_source,
        }
    }

    /// Distance field to a set of goal points (each counted from its exact position to its
    /// cell centre); goals on blocked cells are ignored.
    pub fn distance_field(&self, goals: &[Vec2]) -> DistanceField {
        let sources: Vec<(usize, f32)> = goals
            .iter()
            .filter_map(|&g| {
                self.cell_of(g)
                    .map(|(i, j)| (j * self.nx + i, (g - self.cell_center(i, j)).length()))
            })
            .collect();
        self.dijkstra(&sources, None)
    }

    /// Distance field to every free cell whose centre satisfies `pred` (distance 0 there):
    /// e.g. "inside a bedroom" or "within 1 m of a chair with it in view".
    pub fn distance_field_where(&self, mut pred: impl FnMut(Vec2) -> bool) -> DistanceField {
        let sources: Vec<(usize, f32)> = (0..self.nx * self.ny)
            .filter(|&k| self.free[k] && pred(self.cell_center(k % self.nx, k / self.nx)))
            .map(|k| (k, 0.0))
            .collect();
        self.dijkstra(&sources, None)
    }

    /// Geodesic distance between two points (`None` if either is blocked or they are not
    /// connected); stops searching once `a` is settled.
    pub fn geodesic_distance(&self, a: Vec2, b: Vec2) -> Option<f32> {
        let (ia, ja) = self.cell_of(a)?;
        let (ib, jb) = self.cell_of(b)?;
        let src = jb * self.nx + ib;
        let field = self.dijkstra(
            &[(src, (b - self.cell_center(ib, jb)).length())],
            Some(ja * self.nx + ia),
        );
        field.distance(a)
    }

    /// A shortest path from `a` to `b` as points (cell centres between the two ends).
    pub fn shortest_path(&self, a: Vec2, b: Vec2) -> Option<Vec<Vec2>> {
        let field = self.distance_field(&[b]);
        let mut path = field.path_from(self, a)?;
        path.push(b);
        Some(path)
    }
}

impl DistanceField {
    /// Geodesic distance at cell (i, j) (infinite if unreachable or outside).
    pub fn cell_distance(&self, i: usize, j: usize) -> f32 {
        if i < self.nx && j < self.ny {
            self.dist[j * self.nx + i]
        } else {
            f32::INFINITY
        }
    }

    /// Geodesic distance at a point, bilinear between the reachable neighbouring cell
    /// centres; `None` if the point's cell is blocked or cannot reach the goals.
    pub fn distance(&self, p: Vec2) -> Option<f32> {
        let fx = (p.x - self.origin.x) / self.cell;
        let fy = (p.y - self.origin.y) / self.cell;
        if fx < 0.0 || fy < 0.0 || fx >= self.nx as f32 || fy >= self.ny as f32 {
            return None;
        }
        let own = self.dist[fy as usize * self.nx + fx as usize];
        if !own.is_finite() {
            return None;
        }
        let (gx, gy) = (fx - 0.5, fy - 0.5);
        let (i0, j0) = (gx.floor() as i64, gy.floor() as i64);
        let (tx, ty) = (gx - i0 as f32, gy - j0 as f32);
        let mut sum = 0.0f32;
        let mut wsum = 0.0f32;
        for (di, dj, w) in [
            (0, 0, (1.0 - tx) * (1.0 - ty)),
            (1, 0, tx * (1.0 - ty)),
            (0, 1, (1.0 - tx) * ty),
            (1, 1, tx * ty),
        ] {
            let (i, j) = (i0 + di, j0 + dj);
            if i < 0 || j < 0 || i as usize >= self.nx || j as usize >= self.ny {
                continue;
            }
            let d = self.dist[j as usize * self.nx + i as usize];
            // Skip cells across a wall (much farther than one cell away in geodesic terms).
            if d.is_finite() && (d - own).abs() <= 2.0 * self.cell {
                sum += w * d;
                wsum += w;
            }
        }
        Some(if wsum > 1e-6 { sum / wsum } else { own })
    }

    /// Whether the goals can be reached from `p`.
    pub fn is_reachable(&self, p: Vec2) -> bool {
        self.distance(p).is_some()
    }

    /// Steepest-descent path of cell centres from `p` to the nearest goal cell (inclusive).
    pub fn path_from(&self, grid: &OccupancyGrid, p: Vec2) -> Option<Vec<Vec2>> {
        let (i, j) = grid.cell_of(p)?;
        let mut k = j * self.nx + i;
        if !self.dist[k].is_finite() {
            return None;
        }
        let mut path = vec![p];
        let mut guard = self.nx * self.ny;
        while !self.is_source[k] && guard > 0 {
            guard -= 1;
            let mut best: Option<(f32, usize)> = None;
            for (nk, len) in grid.moves16(k) {
                if self.dist[nk] < self.dist[k] {
                    let via = self.dist[nk] + len;
                    if best.is_none_or(|(b, _)| via < b) {
                        best = Some((via, nk));
                    }
                }
            }
            let Some((_, next)) = best else { break };
            k = next;
            path.push(grid.cell_center(k % self.nx, k / self.nx));
        }
        Some(path)
    }
}
