//! Ray casting for the column renderer. Once per frame every prism in front of the camera is
//! projected to the range of image columns it can cover and a lower bound on its depth, and
//! listed, nearest bound first, in each block of columns it touches ([`ViewPrisms`]). The
//! rays of a block are cast together ([`ViewPrisms::trace_block`]): each listed prism is
//! tested against all eight at once, lane by lane, and each column keeps its hits in list
//! order, stopping at the first prism whose depth bound lies beyond the nearest full-height
//! wall it has hit. The intersection does the same float operations as a direct ray–prism
//! test (the parts that depend only on the camera position are computed once per frame), so
//! hits are exact; `ViewPrisms::trace`, one ray at a time, is the tests' reference.

use super::transpose::BLOCK;
use crate::scene::{Footprint, Rect};
use glam::Vec2;

/// Most prism hits kept per column (nearest first).
pub(super) const MAX_HITS: usize = 48;

/// A prism in render form.
#[derive(Clone, Copy, Debug)]
pub(super) struct RenderPrism {
    is_cylinder: bool,
    center: Vec2,
    /// (cos yaw, sin yaw) for boxes.
    axis: Vec2,
    /// Half-extents for boxes; x is the radius for cylinders.
    half: Vec2,
    pub z0: f32,
    pub z1: f32,
    pub material: u16,
    pub instance: u16,
    pub class: u8,
    pub room: u8,
    /// Floor-to-ceiling wall: nothing behind it can be seen.
    terminator: bool,
    /// Radius of a circle about `center` holding the footprint.
    radius: f32,
}

impl RenderPrism {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        footprint: Footprint,
        z0: f32,
        z1: f32,
        material: u16,
        instance: u16,
        class: u8,
        room: u8,
        terminator: bool,
    ) -> Self {
        let (is_cylinder, center, axis, half) = match footprint {
            Footprint::Box { center, half, yaw } => {
                let (s, c) = yaw.sin_cos();
                (false, center, Vec2::new(c, s), half)
            }
            Footprint::Cylinder { center, radius } => {
                (true, center, Vec2::X, Vec2::new(radius, radius))
            }
        };
        RenderPrism {
            is_cylinder,
            center,
            axis,
            half,
            radius: if is_cylinder { half.x } else { half.length() } * (1.0 + 1e-5) + 1e-4,
            z0,
            z1,
            material,
            instance,
            class,
            room,
            terminator,
        }
    }
}

/// Where rays are cast: a pose outside this rectangle (the house bounds with a margin, in
/// half-metre cells) sees no prisms, only floor and ceiling.
#[derive(Clone, Copy, Debug)]
pub(super) struct TraceArea {
    origin: Vec2,
    nx: i32,
    ny: i32,
}

impl TraceArea {
    const CELL: f32 = 0.5;

    pub fn new(bounds: Rect) -> TraceArea {
        let b = bounds.expanded(0.5);
        TraceArea {
            origin: b.min,
            nx: ((b.width() / Self::CELL).ceil() as i32).max(1),
            ny: ((b.height() / Self::CELL).ceil() as i32).max(1),
        }
    }

    fn contains(&self, o: Vec2) -> bool {
        let inv_cell = 1.0 / Self::CELL;
        let gx = (o.x - self.origin.x) * inv_cell;
        let gy = (o.y - self.origin.y) * inv_cell;
        gx >= 0.0 && gy >= 0.0 && gx < self.nx as f32 && gy < self.ny as f32
    }
}

/// A ray's hit on a prism.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Hit {
    pub t_in: f32,
    pub t_out: f32,
    pub prism: u32,
    pub normal: Vec2,
    /// Coordinate along the entry face, 0..width.
    pub u: f32,
    pub width: f32,
    /// The prism stands on the floor (its front edge darkens the floor in front of it).
    pub grounded: bool,
}

/// One prism as seen from this frame's camera position: what its ray tests need that does
/// not depend on the ray.
#[derive(Clone, Copy, Debug, Default)]
struct FramePrism {
    prism: u32,
    is_cylinder: bool,
    terminator: bool,
    grounded: bool,
    axis: Vec2,
    half: Vec2,
    /// Boxes: camera position in the box frame. Cylinders: camera position − centre.
    lo: Vec2,
    /// Boxes: −half − lo and half − lo (slab numerators). Cylinders: x = |lo|² − r².
    slab_lo: Vec2,
    slab_hi: Vec2,
}

/// A block's entry for one prism: its depth bound and column range, and where its
/// [`FramePrism`] is.
#[derive(Clone, Copy, Debug)]
struct Entry {
    /// No ray meets the prism at a smaller distance.
    t_min: f32,
    col_lo: u16,
    col_hi: u16,
    index: u32,
}

/// The prisms in front of the camera for one frame, listed per block of [`BLOCK`] columns
/// nearest depth bound first. Lives in the per-thread scratch so its lists are reused.
#[derive(Default)]
pub(super) struct ViewPrisms {
    prisms: Vec<FramePrism>,
    /// (depth bound, first column, last column, index into `prisms`), in `prisms` order.
    order: Vec<Entry>,
    /// Sort keys of `order`.
    keys: Vec<u64>,
    blocks: Vec<Vec<Entry>>,
}

/// Distance to the camera within which a prism counts as covering every column.
const NEAR: f32 = 0.05;

impl ViewPrisms {
    /// Projects every prism for the camera at `o` looking along `fwd` (`right` to its right,
    /// `tan_h` the half-FoV tangent, `w` columns).
    #[allow(clippy::too_many_arguments)]
    pub fn prepare(
        &mut self,
        prisms: &[RenderPrism],
        area: &TraceArea,
        o: Vec2,
        fwd: Vec2,
        right: Vec2,
        tan_h: f32,
        w: usize,
    ) {
        self.prisms.clear();
        self.order.clear();
        let n_blocks = w.div_ceil(BLOCK);
        if self.blocks.len() < n_blocks {
            self.blocks.resize_with(n_blocks, Vec::new);
        }
        for b in &mut self.blocks[..n_blocks] {
            b.clear();
        }
        if !area.contains(o) {
            return;
        }
        // In-view points nearer the image plane than `z_near` are within NEAR of the camera.
        let z_near = NEAR / (1.0 + tan_h * tan_h).sqrt();
        let last = w as f32 - 1.0;
        // A circle this far (times its radius) past a side of the view wedge is out of view.
        let side = (1.0 + tan_h * tan_h).sqrt() * (1.0 + 1e-5);
        // Column of image-plane coordinate s (inverse of `Camera::col_u`).
        let col_of = |s: f32| (s / tan_h + 1.0) * (w as f32 * 0.5) - 0.5;
        for (i, p) in prisms.iter().enumerate() {
            let rel = p.center - o;
            let depth = rel.dot(fwd);
            let lateral = rel.dot(right);
            // Cheap rejections first: wholly behind the camera, or beside the view.
            let reach = p.radius * side + 1e-3;
            if depth + p.radius < -1e-3 || lateral.abs() - tan_h * depth > reach {
                continue;
            }
            // Footprint in camera coordinates (lateral, depth): centre and half-axes.
            let (ea, eb, dist) = if p.is_cylinder {
                let r = p.half.x;
                (
                    Vec2::new(r, 0.0),
                    Vec2::new(0.0, r),
                    (rel.length() - r).max(0.0),
                )
            } else {
                let ax = p.axis;
                let ay = Vec2::new(-ax.y, ax.x);
                let ea = Vec2::new(ax.dot(right), ax.dot(fwd)) * p.half.x;
                let eb = Vec2::new(ay.dot(right), ay.dot(fwd)) * p.half.y;
                let local = Vec2::new(rel.dot(ax).abs(), rel.dot(ay).abs());
                let out = (local - p.half).max(Vec2::ZERO);
                (ea, eb, out.length())
            };
            let ext = ea.y.abs() + eb.y.abs();
            // Margins cover the rounding of the per-ray test.
            let slack = 1e-3 + 1e-5 * depth.abs();
            if depth + ext < -slack {
                continue;
            }
            let t_min = depth - ext - slack;
            let (col_lo, col_hi) = if dist <= NEAR {
                (0, w - 1)
            } else {
                // Image-plane extent of the footprint clipped to depth ≥ z_near.
                let c = Vec2::new(lateral, depth);
                let corners = [c - ea - eb, c + ea - eb, c + ea + eb, c - ea + eb];
                let (mut s_lo, mut s_hi) = (f32::INFINITY, f32::NEG_INFINITY);
                for k in 0..4 {
                    let (a, b) = (corners[k], corners[(k + 1) % 4]);
                    if a.y >= z_near {
                        let s = a.x / a.y;
                        s_lo = s_lo.min(s);
                        s_hi = s_hi.max(s);
                    }
                    if (a.y < z_near) != (b.y < z_near) {
                        let x = a.x + (b.x - a.x) * ((z_near - a.y) / (b.y - a.y));
                        let s = x / z_near;
                        s_lo = s_lo.min(s);
                        s_hi = s_hi.max(s);
                    }
                }
                // Nothing at depth ≥ z_near (also NaN-safe).
                #[allow(clippy::neg_cmp_op_on_partial_ord)]
                if !(s_lo <= s_hi) {
                    continue;
                }
                // One column of margin each side; clamped before rounding (no libm call).
                let c_lo = col_of(s_lo).max(-2.0) as i32 - 2;
                let c_hi = col_of(s_hi).min(last + 2.0) as i32 + 2;
                if c_hi < 0 || c_lo > last as i32 {
                    continue;
                }
                (c_lo.max(0) as usize, c_hi.min(last as i32) as usize)
            };
            let index = self.prisms.len() as u32;
            self.prisms.push(FramePrism::new(p, i as u32, o));
            self.order.push(Entry {
                t_min,
                col_lo: col_lo as u16,
                col_hi: col_hi as u16,
                index,
            });
        }
        // Sorted by (depth bound, index) as one integer key each.
        self.keys.clear();
        self.keys.extend(self.order.iter().map(|e| {
            let bits = e.t_min.to_bits();
            let ordered = if bits >> 31 == 1 {
                !bits
            } else {
                bits | 1 << 31
            };
            (ordered as u64) << 32 | e.index as u64
        }));
        self.keys.sort_unstable();
        for &key in &self.keys {
            let e = self.order[key as u32 as usize];
            let (b0, b1) = (e.col_lo as usize / BLOCK, e.col_hi as usize / BLOCK);
            for b in &mut self.blocks[b0..=b1] {
                b.push(e);
            }
        }
    }

    /// Casts the rays of the block of columns `c0..c0 + bw` (directions `d`, lanes from
    /// `bw` on ignored): for each column, what `ViewPrisms::trace` gives it — `hits[l]`
    /// sorted by entry distance up to the first full-height wall, and in `out[l]` how many
    /// there are and that wall's distance. Each prism is tested against all the block's
    /// rays at once — boxes exactly, lane by lane ([`FramePrism::box_lanes`]), cylinders by
    /// a lane-wise filter ([`FramePrism::cylinder_may_hit`]) then the exact one-ray test —
    /// and the hits are kept in the one-column trace's order, so they are the same.
    #[inline(always)]
    pub fn trace_block(
        &self,
        c0: usize,
        bw: usize,
        d: &[Vec2; BLOCK],
        hits: &mut [[Hit; MAX_HITS]; BLOCK],
        out: &mut [(usize, f32); BLOCK],
    ) {
        let mut n = [0usize; BLOCK];
        let mut t_term = [f32::INFINITY; BLOCK];
        let mut term = [u32::MAX; BLOCK];
        let dx: [f32; BLOCK] = std::array::from_fn(|l| d[l].x);
        let dy: [f32; BLOCK] = std::array::from_fn(|l| d[l].y);
        let lanes = (1u32 << bw) - 1;
        // Columns whose scan has stopped (the one-column trace's `break`).
        let mut done = !lanes & 0xFF;
        for e in &self.blocks[c0 / BLOCK] {
            for (l, &t) in t_term.iter().enumerate() {
                if e.t_min > t {
                    done |= 1 << l;
                }
            }
            if done == 0xFF {
                break;
            }
            // Columns of the block inside the entry's column range.
            let lo = (e.col_lo as usize).saturating_sub(c0).min(BLOCK);
            let hi = (e.col_hi as usize + 1).saturating_sub(c0).min(BLOCK);
            let range = (0xFFu32 >> (BLOCK - hi)) & (0xFFu32 << lo);
            let mut todo = range & !done;
            if todo == 0 {
                continue;
            }
            // SAFETY: entries index `self.prisms` (both are built together in `prepare`).
            let fp = unsafe { self.prisms.get_unchecked(e.index as usize) };
            if !fp.is_cylinder {
                // Boxes: every lane's exact hit at once.
                let b = fp.box_lanes(&dx, &dy);
                todo &= b.hit;
                while todo != 0 {
                    let l = todo.trailing_zeros() as usize;
                    todo &= todo - 1;
                    let (t_in, pi) = (b.t_in[l], fp.prism);
                    if t_in > t_term[l] || (t_in == t_term[l] && pi > term[l]) {
                        continue;
                    }
                    if fp.terminator {
                        t_term[l] = t_in;
                        term[l] = pi;
                    }
                    let hit = Hit {
                        t_in,
                        t_out: b.t_out[l],
                        prism: pi,
                        normal: Vec2::new(b.nx[l], b.ny[l]),
                        u: b.u[l],
                        width: b.width[l],
                        grounded: fp.grounded,
                    };
                    insert_hit(&mut hits[l], &mut n[l], hit);
                }
                continue;
            }
            todo &= fp.cylinder_may_hit(&dx, &dy, &t_term);
            while todo != 0 {
                let l = todo.trailing_zeros() as usize;
                todo &= todo - 1;
                let Some((t_in, t_out, normal, u, width)) = fp.intersect(d[l]) else {
                    continue;
                };
                let pi = fp.prism;
                if t_in > t_term[l] || (t_in == t_term[l] && pi > term[l]) {
                    continue;
                }
                if fp.terminator {
                    t_term[l] = t_in;
                    term[l] = pi;
                }
                let hit = Hit {
                    t_in,
                    t_out,
                    prism: pi,
                    normal,
                    u,
                    width,
                    grounded: fp.grounded,
                };
                insert_hit(&mut hits[l], &mut n[l], hit);
            }
        }
        for l in 0..bw {
            let hits = &hits[l];
            let (mut k, tt, tm) = (n[l], t_term[l], term[l]);
            while k > 0 && {
                let h = &hits[k - 1];
                h.t_in > tt || (h.t_in == tt && h.prism > tm)
            } {
                k -= 1;
            }
            out[l] = (k, tt);
        }
    }

    /// Casts the ray of column `col` (direction `d`) one prism at a time: fills `hits`
    /// sorted by entry distance up to the first full-height wall and returns how many there
    /// are and that wall's distance (infinite if none). The reference for
    /// [`ViewPrisms::trace_block`].
    #[cfg(test)]
    pub fn trace(&self, col: usize, d: Vec2, hits: &mut [Hit; MAX_HITS]) -> (usize, f32) {
        let mut n = 0usize;
        let mut t_term = f32::INFINITY;
        // The terminator giving `t_term`: prisms at exactly its distance are kept only if
        // they come before it in scene order.
        let mut term = u32::MAX;
        let col16 = col as u16;
        for e in &self.blocks[col / BLOCK] {
            if e.t_min > t_term {
                break;
            }
            if col16 < e.col_lo || col16 > e.col_hi {
                continue;
            }
            // SAFETY: entries index `self.prisms` (both are built together in `prepare`).
            let fp = unsafe { self.prisms.get_unchecked(e.index as usize) };
            let Some((t_in, t_out, normal, u, width)) = fp.intersect(d) else {
                continue;
            };
            let pi = fp.prism;
            if t_in > t_term || (t_in == t_term && pi > term) {
                continue;
            }
            if fp.terminator {
                t_term = t_in;
                term = pi;
            }
            let hit = Hit {
                t_in,
                t_out,
                prism: pi,
                normal,
                u,
                width,
                grounded: fp.grounded,
            };
            insert_hit(hits, &mut n, hit);
        }
        while n > 0 && {
            let h = &hits[n - 1];
            h.t_in > t_term || (h.t_in == t_term && h.prism > term)
        } {
            n -= 1;
        }
        (n, t_term)
    }
}

/// A box's hits by the rays of a block, lane by lane: bit `l` of `hit` set if ray `l` meets
/// it ahead of the camera, with what [`FramePrism::intersect`] returns for that ray.
struct BoxLanes {
    hit: u32,
    t_in: [f32; BLOCK],
    t_out: [f32; BLOCK],
    nx: [f32; BLOCK],
    ny: [f32; BLOCK],
    u: [f32; BLOCK],
    width: [f32; BLOCK],
}

/// Sorted insert of `hit` into the first `*n` of `hits` by (distance, scene order), keeping
/// the nearest [`MAX_HITS`].
#[inline(always)]
fn insert_hit(hits: &mut [Hit; MAX_HITS], n: &mut usize, hit: Hit) {
    let (t_in, pi) = (hit.t_in, hit.prism);
    let after = |h: &Hit| h.t_in > t_in || (h.t_in == t_in && h.prism > pi);
    let mut k = *n;
    if *n == MAX_HITS {
        if !after(&hits[k - 1]) {
            return;
        }
        k -= 1;
    } else {
        *n += 1;
    }
    while k > 0 && after(&hits[k - 1]) {
        hits[k] = hits[k - 1];
        k -= 1;
    }
    hits[k] = hit;
}

impl FramePrism {
    /// [`Self::intersect`] of a box for the rays `(dx[l], dy[l])`, with the same float
    /// operations lane by lane (so it vectorises; the same bits: the block-trace test
    /// compares them with the one-ray test).
    #[inline(always)]
    fn box_lanes(&self, dx: &[f32; BLOCK], dy: &[f32; BLOCK]) -> BoxLanes {
        let ax = self.axis;
        let (lo, h) = (self.lo, self.half);
        let (slo, shi) = (self.slab_lo, self.slab_hi);
        // Rays parallel to a slab miss unless the camera lies inside it.
        let (out_x, out_y) = (lo.x.abs() > h.x, lo.y.abs() > h.y);
        let mut b = BoxLanes {
            hit: 0,
            t_in: [0.0; BLOCK],
            t_out: [0.0; BLOCK],
            nx: [0.0; BLOCK],
            ny: [0.0; BLOCK],
            u: [0.0; BLOCK],
            width: [0.0; BLOCK],
        };
        let mut keep = [0u32; BLOCK];
        for l in 0..BLOCK {
            let (x, y) = (dx[l], dy[l]);
            let ldx = x * ax.x + y * ax.y;
            let ldy = -x * ax.y + y * ax.x;
            let px = ldx.abs() < 1e-9;
            let py = ldy.abs() < 1e-9;
            let (ix, iy) = (1.0 / ldx, 1.0 / ldy);
            let (ax0, ax1) = (slo.x * ix, shi.x * ix);
            let (ay0, ay1) = (slo.y * iy, shi.y * iy);
            let tx0 = if px { f32::NEG_INFINITY } else { ax0.min(ax1) };
            let tx1 = if px { f32::INFINITY } else { ax0.max(ax1) };
            let ty0 = if py { f32::NEG_INFINITY } else { ay0.min(ay1) };
            let ty1 = if py { f32::INFINITY } else { ay0.max(ay1) };
            let t_in = tx0.max(ty0);
            let t_out = tx1.min(ty1);
            let miss = (px & out_x) | (py & out_y) | (t_out <= t_in) | (t_out <= 0.0);
            keep[l] = !miss as u32;
            let x_face = tx0 > ty0;
            let nlx = if x_face { -ldx.signum() } else { 0.0 };
            let nly = if x_face { 0.0 } else { -ldy.signum() };
            b.u[l] = if x_face {
                lo.y + t_in * ldy + h.y
            } else {
                lo.x + t_in * ldx + h.x
            };
            b.width[l] = if x_face { 2.0 * h.y } else { 2.0 * h.x };
            b.nx[l] = ax.x * nlx - ax.y * nly;
            b.ny[l] = ax.y * nlx + ax.x * nly;
            b.t_in[l] = t_in;
            b.t_out[l] = t_out;
        }
        for (l, &k) in keep.iter().enumerate() {
            b.hit |= k << l;
        }
        b
    }

    /// Bit `l` set for each ray `(dx[l], dy[l])` that may meet the cylinder ahead of the
    /// camera nearer than `t_term[l]`: the entry and exit distances of [`Self::intersect`]
    /// with the same float operations, lane by lane (so it vectorises); a ray it leaves out
    /// has no hit that `ViewPrisms::trace` would keep (NaN distances are kept, for the
    /// exact test).
    #[inline(always)]
    fn cylinder_may_hit(&self, dx: &[f32; BLOCK], dy: &[f32; BLOCK], t_term: &[f32; BLOCK]) -> u32 {
        let mut keep = [0u32; BLOCK];
        let (ox, oy, c) = (self.lo.x, self.lo.y, self.slab_lo.x);
        for l in 0..BLOCK {
            let (x, y) = (dx[l], dy[l]);
            let a = x * x + y * y;
            let b = ox * x + oy * y;
            let disc = b * b - a * c;
            let sq = disc.sqrt();
            let inv_a = 1.0 / a;
            let t_in = (-b - sq) * inv_a;
            let t_out = (-b + sq) * inv_a;
            let miss = (disc <= 0.0) | (t_out <= 0.0) | (t_in > t_term[l]);
            keep[l] = !miss as u32;
        }
        let mut bits = 0;
        for (l, &k) in keep.iter().enumerate() {
            bits |= k << l;
        }
        bits
    }

    fn new(p: &RenderPrism, prism: u32, o: Vec2) -> FramePrism {
        let mut fp = FramePrism {
            prism,
            is_cylinder: p.is_cylinder,
            terminator: p.terminator,
            grounded: p.z0 <= 0.02,
            axis: p.axis,
            half: p.half,
            ..FramePrism::default()
        };
        if p.is_cylinder {
            let r = p.half.x;
            let oc = o - p.center;
            fp.lo = oc;
            fp.slab_lo = Vec2::new(oc.dot(oc) - r * r, 0.0);
        } else {
            let ax = p.axis;
            let rel = o - p.center;
            let lo = Vec2::new(rel.x * ax.x + rel.y * ax.y, -rel.x * ax.y + rel.y * ax.x);
            let h = p.half;
            fp.lo = lo;
            fp.slab_lo = Vec2::new(-h.x - lo.x, -h.y - lo.y);
            fp.slab_hi = Vec2::new(h.x - lo.x, h.y - lo.y);
        }
        fp
    }

    /// The ray `o + t·d`'s entry and exit distances, entry normal, coordinate along the
    /// entry face and that face's width, if it meets the prism ahead of the camera.
    #[inline(always)]
    fn intersect(&self, d: Vec2) -> Option<(f32, f32, Vec2, f32, f32)> {
        if self.is_cylinder {
            let r = self.half.x;
            let oc = self.lo;
            let a = d.dot(d);
            let b = oc.dot(d);
            let c = self.slab_lo.x;
            let disc = b * b - a * c;
            if disc <= 0.0 {
                return None;
            }
            let sq = disc.sqrt();
            let inv_a = 1.0 / a;
            let t_in = (-b - sq) * inv_a;
            let t_out = (-b + sq) * inv_a;
            if t_out <= 0.0 {
                return None;
            }
            let n = (oc + d * t_in) * (1.0 / r);
            let u = (n.y.atan2(n.x) + std::f32::consts::PI) * r;
            Some((t_in, t_out, n, u, std::f32::consts::TAU * r))
        } else {
            let ax = self.axis;
            let lo = self.lo;
            let ld = Vec2::new(d.x * ax.x + d.y * ax.y, -d.x * ax.y + d.y * ax.x);
            let h = self.half;
            let (tx0, tx1) = if ld.x.abs() < 1e-9 {
                if lo.x.abs() > h.x {
                    return None;
                }
                (f32::NEG_INFINITY, f32::INFINITY)
            } else {
                let inv = 1.0 / ld.x;
                let a = self.slab_lo.x * inv;
                let b = self.slab_hi.x * inv;
                (a.min(b), a.max(b))
            };
            let (ty0, ty1) = if ld.y.abs() < 1e-9 {
                if lo.y.abs() > h.y {
                    return None;
                }
                (f32::NEG_INFINITY, f32::INFINITY)
            } else {
                let inv = 1.0 / ld.y;
                let a = self.slab_lo.y * inv;
                let b = self.slab_hi.y * inv;
                (a.min(b), a.max(b))
            };
            let t_in = tx0.max(ty0);
            let t_out = tx1.min(ty1);
            if t_out <= t_in || t_out <= 0.0 {
                return None;
            }
            let (nl, u, width) = if tx0 > ty0 {
                (
                    Vec2::new(-ld.x.signum(), 0.0),
                    lo.y + t_in * ld.y + h.y,
                    2.0 * h.y,
                )
            } else {
                (
                    Vec2::new(0.0, -ld.y.signum()),
                    lo.x + t_in * ld.x + h.x,
                    2.0 * h.x,
                )
            };
            let n = Vec2::new(ax.x * nl.x - ax.y * nl.y, ax.y * nl.x + ax.x * nl.y);
            Some((t_in, t_out, n, u, width))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::{NavConfig, OccupancyGrid};
    use crate::render::{Camera, CameraConfig, Renderer};
    use crate::scene::{scene_seeds, Pose, Scene, SceneSplit, SimRng};

    /// Every prism tested against the ray: the hits the culled trace must find.
    fn brute(r: &Renderer, o: Vec2, d: Vec2) -> Vec<(f32, u32)> {
        let mut all = Vec::new();
        let mut t_term = f32::INFINITY;
        if !r.area.contains(o) {
            return all;
        }
        for (i, p) in r.prisms.iter().enumerate() {
            let fp = FramePrism::new(p, i as u32, o);
            if let Some((t_in, ..)) = fp.intersect(d) {
                all.push((t_in, i as u32));
                if p.terminator {
                    t_term = t_term.min(t_in);
                }
            }
        }
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // Up to the first terminator in (distance, scene order).
        if let Some(k) = all.iter().position(|h| r.prisms[h.1 as usize].terminator) {
            all.truncate(k + 1);
        }
        all
    }

    /// Poses sampled in generated houses (navigable, random heading) and at odd spots
    /// (inside furniture, off-axis headings, outside the house).
    #[test]
    fn culled_and_block_traces_find_the_same_hits_as_testing_every_prism() {
        let mut rng = SimRng::new(99);
        let mut view = ViewPrisms::default();
        let mut hits = [Hit::default(); MAX_HITS];
        let mut block_hits = [[Hit::default(); MAX_HITS]; BLOCK];
        let mut traced = [(0usize, 0f32); BLOCK];
        for (seed, (w, h)) in
            scene_seeds(SceneSplit::Val)
                .take(3)
                .zip([(128, 128), (97, 61), (64, 64)])
        {
            let scene = Scene::generate(seed);
            let grid = OccupancyGrid::from_scene(&scene, &NavConfig::default());
            let r = Renderer::new(&scene);
            let cam = Camera::new(CameraConfig::with_size(w, h)).unwrap();
            let mut poses: Vec<Pose> = (0..48)
                .map(|_| {
                    let p = grid.sample_navigable(&mut rng).unwrap();
                    Pose::new(p.x, p.y, rng.uniform(-3.2, 3.2))
                })
                .collect();
            for o in scene.objects().iter().take(8) {
                poses.push(Pose::new(
                    o.position.x,
                    o.position.y,
                    rng.uniform(-3.2, 3.2),
                ));
            }
            poses.push(Pose::new(-3.0, -3.0, 0.8));
            poses.push(Pose::new(1.0, 1.0, 0.0));
            poses.push(Pose::new(1.0, 1.0, std::f32::consts::FRAC_PI_2));
            for pose in &poses {
                let (s, c) = pose.heading.sin_cos();
                let (fwd, right) = (Vec2::new(c, s), Vec2::new(s, -c));
                view.prepare(&r.prisms, &r.area, pose.position, fwd, right, cam.tan_h, w);
                for col in 0..w {
                    let d = fwd + right * cam.col_u[col];
                    let (n, t_term) = view.trace(col, d, &mut hits);
                    let got: Vec<(f32, u32)> =
                        hits[..n].iter().map(|h| (h.t_in, h.prism)).collect();
                    // The block trace gives this column the same hits, bit for bit.
                    let (c0, lc) = (col - col % BLOCK, col % BLOCK);
                    let bw = BLOCK.min(w - c0);
                    let ds = std::array::from_fn(|l| fwd + right * cam.col_u[c0 + l.min(bw - 1)]);
                    view.trace_block(c0, bw, &ds, &mut block_hits, &mut traced);
                    let (bn, bt) = traced[lc];
                    let bits = |h: &Hit| {
                        (
                            h.t_in.to_bits(),
                            h.t_out.to_bits(),
                            h.prism,
                            h.normal.x.to_bits(),
                            h.normal.y.to_bits(),
                            h.u.to_bits(),
                            h.width.to_bits(),
                            h.grounded,
                        )
                    };
                    assert!(
                        bn == n
                            && bt.to_bits() == t_term.to_bits()
                            && block_hits[lc][..n]
                                .iter()
                                .map(bits)
                                .eq(hits[..n].iter().map(bits)),
                        "block trace: seed {seed} pose {pose:?} column {col}"
                    );
                    let all = brute(&r, pose.position, d);
                    let want = &all[..all.len().min(MAX_HITS)];
                    assert_eq!(got, want, "seed {seed} pose {pose:?} column {col}");
                    let want_term = want
                        .last()
                        .filter(|h| r.prisms[h.1 as usize].terminator)
                        .map_or(f32::INFINITY, |h| h.0);
                    if all.len() <= MAX_HITS {
                        assert_eq!(t_term, want_term, "seed {seed} pose {pose:?} column {col}");
                    }
                }
            }
        }
    }
}
