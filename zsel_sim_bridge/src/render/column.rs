//! The column renderer. With no pitch and a fixed eye height every image column is one ray
//! on the floor plane: walk the prism grid along it, collect prism hits sorted by distance
//! (up to the first full-height wall), then fill each hit's rows front to back — its front
//! face, and its top (below eye height) or underside (above) — and the rows left over with
//! floor or ceiling. Shading: fixed directional light per face, distance falloff, and
//! ambient-occlusion-like darkening where floor and walls meet.

use super::{Camera, Renderer, SemanticPixel, NO_ROOM, ROOM_WALL};
use crate::scene::{
    Footprint, Pose, Rect, Shader, TexCoord, CLASS_CEILING, CLASS_FLOOR, CLASS_WALL,
};
use glam::Vec2;

/// Most prism hits kept per column (nearest first).
const MAX_HITS: usize = 48;
/// Light direction on the floor plane for side faces.
const LIGHT: Vec2 = Vec2::new(0.6, 0.8);
const FALLBACK: Shader = Shader {
    pattern: crate::scene::Pattern::Plain,
    base: [128.0, 128.0, 128.0],
    accent: [128.0, 128.0, 128.0],
    scale: 1.0,
    inv_scale: 1.0,
};

/// A prism in render form.
#[derive(Clone, Copy, Debug)]
pub(super) struct RenderPrism {
    is_cylinder: bool,
    center: Vec2,
    /// (cos yaw, sin yaw) for boxes.
    axis: Vec2,
    /// Half-extents for boxes; x is the radius for cylinders.
    half: Vec2,
    pub bounds: Rect,
    z0: f32,
    z1: f32,
    material: u16,
    instance: u16,
    class: u8,
    room: u8,
    terminator: bool,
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
        let bounds = footprint.bounds();
        match footprint {
            Footprint::Box { center, half, yaw } => {
                let (s, c) = yaw.sin_cos();
                RenderPrism {
                    is_cylinder: false,
                    center,
                    axis: Vec2::new(c, s),
                    half,
                    bounds,
                    z0,
                    z1,
                    material,
                    instance,
                    class,
                    room,
                    terminator,
                }
            }
            Footprint::Cylinder { center, radius } => RenderPrism {
                is_cylinder: true,
                center,
                axis: Vec2::X,
                half: Vec2::new(radius, radius),
                bounds,
                z0,
                z1,
                material,
                instance,
                class,
                room,
                terminator,
            },
        }
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Hit {
    t_in: f32,
    t_out: f32,
    prism: u32,
    normal: Vec2,
    /// Coordinate along the entry face, 0..width.
    u: f32,
    width: f32,
}

#[inline(always)]
fn intersect(p: &RenderPrism, o: Vec2, d: Vec2) -> Option<(f32, f32, Vec2, f32, f32)> {
    if p.is_cylinder {
        let r = p.half.x;
        let oc = o - p.center;
        let a = d.dot(d);
        let b = oc.dot(d);
        let c = oc.dot(oc) - r * r;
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
        let ax = p.axis;
        let rel = o - p.center;
        let lo = Vec2::new(rel.x * ax.x + rel.y * ax.y, -rel.x * ax.y + rel.y * ax.x);
        let ld = Vec2::new(d.x * ax.x + d.y * ax.y, -d.x * ax.y + d.y * ax.x);
        let h = p.half;
        let (tx0, tx1) = if ld.x.abs() < 1e-9 {
            if lo.x.abs() > h.x {
                return None;
            }
            (f32::NEG_INFINITY, f32::INFINITY)
        } else {
            let inv = 1.0 / ld.x;
            let a = (-h.x - lo.x) * inv;
            let b = (h.x - lo.x) * inv;
            (a.min(b), a.max(b))
        };
        let (ty0, ty1) = if ld.y.abs() < 1e-9 {
            if lo.y.abs() > h.y {
                return None;
            }
            (f32::NEG_INFINITY, f32::INFINITY)
        } else {
            let inv = 1.0 / ld.y;
            let a = (-h.y - lo.y) * inv;
            let b = (h.y - lo.y) * inv;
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

/// Walks the grid along one ray; fills `hits` sorted by entry distance and returns how many
/// there are and the distance of the first full-height wall.
#[inline(always)]
fn trace(r: &Renderer, o: Vec2, d: Vec2, hits: &mut [Hit; MAX_HITS]) -> (usize, f32) {
    let g = &r.grid;
    let gx = (o.x - g.origin.x) * g.inv_cell;
    let gy = (o.y - g.origin.y) * g.inv_cell;
    let mut n = 0usize;
    let mut t_term = f32::INFINITY;
    if !(gx >= 0.0 && gy >= 0.0 && gx < g.nx as f32 && gy < g.ny as f32) {
        return (0, t_term);
    }
    let (mut ix, mut iy) = (gx as i32, gy as i32);
    let step_x = if d.x > 0.0 { 1 } else { -1 };
    let step_y = if d.y > 0.0 { 1 } else { -1 };
    let dt_x = if d.x != 0.0 {
        g.cell / d.x.abs()
    } else {
        f32::INFINITY
    };
    let dt_y = if d.y != 0.0 {
        g.cell / d.y.abs()
    } else {
        f32::INFINITY
    };
    let mut tmax_x = if d.x > 0.0 {
        ((ix + 1) as f32 - gx) * dt_x
    } else if d.x < 0.0 {
        (gx - ix as f32) * dt_x
    } else {
        f32::INFINITY
    };
    let mut tmax_y = if d.y > 0.0 {
        ((iy + 1) as f32 - gy) * dt_y
    } else if d.y < 0.0 {
        (gy - iy as f32) * dt_y
    } else {
        f32::INFINITY
    };
    let mut t_enter = 0.0f32;
    let mut first = true;
    loop {
        let t_exit = tmax_x.min(tmax_y);
        for &pi in g.cell_items(ix, iy) {
            let p = &r.prisms[pi as usize];
            let Some((t_in, t_out, normal, u, width)) = intersect(p, o, d) else {
                continue;
            };
            // Each hit is kept only in the cell holding its entry point, so prisms spanning
            // several cells are recorded once.
            let own = (t_in >= t_enter && t_in < t_exit) || (first && t_in < t_enter);
            if !own || t_in >= t_term {
                continue;
            }
            if p.terminator {
                t_term = t_in;
            }
            let hit = Hit {
                t_in,
                t_out,
                prism: pi,
                normal,
                u,
                width,
            };
            // Sorted insert, keeping the nearest MAX_HITS.
            let mut k = n;
            if n == MAX_HITS {
                if hits[n - 1].t_in <= t_in {
                    continue;
                }
                k = n - 1;
            } else {
                n += 1;
            }
            while k > 0 && hits[k - 1].t_in > t_in {
                hits[k] = hits[k - 1];
                k -= 1;
            }
            hits[k] = hit;
        }
        if t_term <= t_exit {
            break;
        }
        if tmax_x < tmax_y {
            ix += step_x;
            t_enter = tmax_x;
            tmax_x += dt_x;
        } else {
            iy += step_y;
            t_enter = tmax_y;
            tmax_y += dt_y;
        }
        if ix < 0 || iy < 0 || ix >= g.nx || iy >= g.ny {
            break;
        }
        first = false;
    }
    while n > 0 && hits[n - 1].t_in > t_term {
        n -= 1;
    }
    (n, t_term)
}

#[inline(always)]
fn falloff(t: f32) -> f32 {
    1.0 / (1.0 + 0.012 * t * t)
}

/// Block scratch views: packed RGB (0x00BBGGRR) per pixel, depth, semantics.
struct Out<'a, const DEPTH: bool, const SEM: bool> {
    rgb: &'a mut [u32],
    depth: &'a mut [f32],
    sem: &'a mut [SemanticPixel],
}

/// Scales the three 8-bit channels of a packed texel by `kf / 256` (kf ≤ 256) with two
/// multiplies (red and blue together, then green).
#[inline(always)]
fn shade_packed(texel: u32, kf: u32) -> u32 {
    let rb = ((texel & 0x00FF_00FF) * kf >> 8) & 0x00FF_00FF;
    let g = ((texel & 0x0000_FF00) * kf >> 8) & 0x0000_FF00;
    rb | g
}

/// Packs float channels in 0..=255 (clamped).
#[inline(always)]
fn pack_rgb(c: [f32; 3], k: f32) -> u32 {
    (c[0] * k) as u8 as u32 | ((c[1] * k) as u8 as u32) << 8 | ((c[2] * k) as u8 as u32) << 16
}

impl<const DEPTH: bool, const SEM: bool> Out<'_, DEPTH, SEM> {
    /// Writes a packed texel scaled by `k` ∈ [0, 1].
    #[inline(always)]
    fn put_packed(&mut self, idx: usize, texel: u32, k: f32, depth: f32, sp: SemanticPixel) {
        self.put_shaded(idx, texel, (k * 256.0) as u32, depth, sp);
    }

    /// Writes a packed texel scaled by `kf / 256` (kf ≤ 256).
    #[inline(always)]
    fn put_shaded(&mut self, idx: usize, texel: u32, kf: u32, depth: f32, sp: SemanticPixel) {
        self.rgb[idx] = shade_packed(texel, kf.min(256));
        if DEPTH {
            self.depth[idx] = depth;
        }
        if SEM {
            self.sem[idx] = sp;
        }
    }

    /// Writes a float colour scaled by `k`.
    #[inline(always)]
    fn put(&mut self, idx: usize, c: [f32; 3], k: f32, depth: f32, sp: SemanticPixel) {
        self.rgb[idx] = pack_rgb(c, k);
        if DEPTH {
            self.depth[idx] = depth;
        }
        if SEM {
            self.sem[idx] = sp;
        }
    }
}

#[inline(always)]
fn row_of(v: f32, tan_v: f32, half_h: f32) -> f32 {
    (1.0 - v / tan_v) * half_h - 0.5
}

/// Smallest integer ≥ x, clamped to [lo, hi] (no libm call; saturates on huge values).
#[inline(always)]
fn ceil_clamped(x: f32, lo: i32, hi: i32) -> i32 {
    let i = x as i32;
    (i + (x > i as f32) as i32).clamp(lo, hi)
}

/// Largest integer ≤ x, clamped to [lo, hi].
#[inline(always)]
fn floor_clamped(x: f32, lo: i32, hi: i32) -> i32 {
    let i = x as i32;
    (i - (x < i as f32) as i32).clamp(lo, hi)
}

/// Per-column coverage: which rows already hold the nearest surface.
struct Coverage {
    mask: [u64; super::MAX_HEIGHT / 64],
    filled: usize,
}

impl Coverage {
    /// Claims `row` if still free.
    #[inline(always)]
    fn claim(&mut self, row: usize) -> bool {
        let bit = 1u64 << (row & 63);
        let w = &mut self.mask[row >> 6];
        if *w & bit != 0 {
            return false;
        }
        *w |= bit;
        self.filled += 1;
        true
    }

    #[inline(always)]
    fn is_free(&self, row: usize) -> bool {
        self.mask[row >> 6] & (1u64 << (row & 63)) == 0
    }
}

/// Renders every column of the frame.
pub(super) fn render_columns<const DEPTH: bool, const SEM: bool>(
    r: &Renderer,
    cam: &Camera,
    pose: &Pose,
    rgb: &mut [u8],
    depth: &mut [f32],
    sem: &mut [SemanticPixel],
) {
    let h = cam.height();
    SCRATCH.with(|cell| {
        let mut scratch = cell.borrow_mut();
        scratch.ensure(h);
        let Scratch {
            rgb: s_rgb,
            depth: s_depth,
            sem: s_sem,
        } = &mut *scratch;
        let mut out = Out::<DEPTH, SEM> {
            rgb: s_rgb,
            depth: s_depth,
            sem: s_sem,
        };
        render_blocks::<DEPTH, SEM>(r, cam, pose, &mut out, rgb, depth, sem);
    });
}

/// Columns are rendered in blocks of this many into a small row-major scratch that stays in
/// L1 cache, then copied out row by row (writing the frame column by column directly
/// thrashes the cache with strided stores).
const BLOCK: usize = 8;

/// Per-thread scratch for one block of columns.
#[derive(Default)]
struct Scratch {
    rgb: Vec<u32>,
    depth: Vec<f32>,
    sem: Vec<SemanticPixel>,
}

impl Scratch {
    fn ensure(&mut self, h: usize) {
        if self.depth.len() < h * BLOCK {
            self.rgb.resize(h * BLOCK, 0);
            self.depth.resize(h * BLOCK, 0.0);
            self.sem.resize(h * BLOCK, SemanticPixel::default());
        }
    }
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

#[allow(clippy::too_many_arguments)]
fn render_blocks<const DEPTH: bool, const SEM: bool>(
    r: &Renderer,
    cam: &Camera,
    pose: &Pose,
    out: &mut Out<'_, DEPTH, SEM>,
    rgb: &mut [u8],
    depth: &mut [f32],
    sem: &mut [SemanticPixel],
) {
    let w = cam.width();
    let h = cam.height();
    let half_h = h as f32 * 0.5;
    let eye = cam.config.eye_height;
    let ceil = r.ceiling_height;
    let o = pose.position;
    let (s, c) = pose.heading.sin_cos();
    let fwd = Vec2::new(c, s);
    let right = Vec2::new(s, -c);
    let mut hits = [Hit::default(); MAX_HITS];
    let last_row = h as i32 - 1;
    // Rows below the horizon are floor candidates, above are ceiling; their distance and
    // brightness depend on the row only.
    let first_floor_row = cam.row_v.iter().position(|&v| v < 0.0).unwrap_or(h);
    let mut row_t = [0f32; super::MAX_HEIGHT];
    let mut row_k = [0f32; super::MAX_HEIGHT];
    for row in 0..h {
        let t = if row < first_floor_row {
            (ceil - eye) * cam.inv_v[row]
        } else {
            -eye * cam.inv_v[row]
        }
        .min(1e3);
        row_t[row] = t;
        row_k[row] = if row < first_floor_row { 0.95 } else { 0.92 } * falloff(t);
    }
    let ceiling_plain = r.ceiling.pattern == crate::scene::Pattern::Plain;
    let ceiling_packed = pack_rgb(r.ceiling.base, 1.0);
    for c0 in (0..w).step_by(BLOCK) {
        let bw = BLOCK.min(w - c0);
        for lc in 0..bw {
            let col = c0 + lc;
            let d = fwd + right * cam.col_u[col];
            let (n, t_term) = trace(r, o, d, &mut hits);
            let mut cov = Coverage {
                mask: [0u64; super::MAX_HEIGHT / 64],
                filled: 0,
            };
            for hit in &hits[..n] {
                if cov.filled >= h {
                    break;
                }
                let p = &r.prisms[hit.prism as usize];
                let t_in = hit.t_in;
                let inside = t_in <= 1e-4;
                let is_wall = p.class == CLASS_WALL;
                let room = if is_wall {
                    let q = o + d * (t_in - 0.02).max(0.0);
                    r.rooms.at(q.x, q.y)
                } else {
                    p.room
                };
                let material = if p.material == ROOM_WALL {
                    r.room_wall.get(room as usize).unwrap_or(&FALLBACK)
                } else {
                    &r.materials[p.material as usize]
                };
                let sp = SemanticPixel {
                    instance: p.instance,
                    class: p.class,
                    room,
                };
                if !inside {
                    let light = 0.72 + 0.28 * hit.normal.dot(LIGHT);
                    let k0 = light * falloff(t_in);
                    let inv_t = 1.0 / t_in;
                    let ra =
                        ceil_clamped(row_of((p.z1 - eye) * inv_t, cam.tan_v, half_h), 0, h as i32);
                    let rb = floor_clamped(
                        row_of((p.z0 - eye) * inv_t, cam.tan_v, half_h),
                        -1,
                        last_row,
                    );
                    let u = if p.material == ROOM_WALL {
                        let q = o + d * t_in;
                        if hit.normal.x.abs() > hit.normal.y.abs() {
                            q.y
                        } else {
                            q.x
                        }
                    } else {
                        hit.u
                    };
                    let mut tc = TexCoord {
                        u,
                        v: 0.0,
                        width: hit.width,
                        v_min: p.z0,
                        v_max: p.z1,
                    };
                    if p.material == ROOM_WALL && (room as usize) < r.wall_tex.len() {
                        // Room walls: one baked texture column, height → texel linear in the row.
                        let (texels, per_m) = r.wall_tex[room as usize].wall_column(u);
                        let top = texels.len() as i32 - 1;
                        let j0 = eye * per_m;
                        let dj = t_in * per_m;
                        let kf = (k0 * 256.0) as u32;
                        for row in ra..=rb {
                            let row = row as usize;
                            if !cov.claim(row) {
                                continue;
                            }
                            let j = super::texture::floor_bounded(j0 + cam.row_v[row] * dj)
                                .clamp(0, top);
                            out.put_shaded(row * BLOCK + lc, texels[j as usize], kf, t_in, sp);
                        }
                    } else {
                        for row in ra..=rb {
                            let row = row as usize;
                            if !cov.claim(row) {
                                continue;
                            }
                            let z = eye + cam.row_v[row] * t_in;
                            tc.v = z;
                            let texel = material.texel(tc);
                            let ao = if is_wall {
                                (0.72 + z * 1.1).min(1.0) * (0.8 + (ceil - z) * 1.0).min(1.0)
                            } else {
                                (0.78 + z * 0.9).min(1.0)
                            };
                            out.put(row * BLOCK + lc, texel, k0 * ao, t_in, sp);
                        }
                    }
                }
                if p.z1 < eye {
                    // Top face, seen from above between the back and front edges.
                    let ra = ceil_clamped(
                        row_of((p.z1 - eye) / hit.t_out, cam.tan_v, half_h),
                        0,
                        h as i32,
                    );
                    let rb = if inside {
                        last_row
                    } else {
                        floor_clamped(row_of((p.z1 - eye) / t_in, cam.tan_v, half_h), -1, last_row)
                    };
                    for row in ra..=rb {
                        let row = row as usize;
                        if !cov.claim(row) {
                            continue;
                        }
                        let t = (p.z1 - eye) * cam.inv_v[row];
                        let q = o + d * t;
                        out.put(
                            row * BLOCK + lc,
                            material.top_texel(q.x, q.y),
                            0.97 * falloff(t),
                            t,
                            sp,
                        );
                    }
                } else if p.z0 > eye {
                    // Underside, seen from below.
                    let ra = if inside {
                        0
                    } else {
                        ceil_clamped(row_of((p.z0 - eye) / t_in, cam.tan_v, half_h), 0, h as i32)
                    };
                    let rb = floor_clamped(
                        row_of((p.z0 - eye) / hit.t_out, cam.tan_v, half_h),
                        -1,
                        last_row,
                    );
                    for row in ra..=rb {
                        let row = row as usize;
                        if !cov.claim(row) {
                            continue;
                        }
                        let t = (p.z0 - eye) * cam.inv_v[row];
                        let q = o + d * t;
                        out.put(
                            row * BLOCK + lc,
                            material.top_texel(q.x, q.y),
                            0.5 * falloff(t),
                            t,
                            sp,
                        );
                    }
                }
            }
            if cov.filled >= h {
                continue;
            }
            // Ceiling rows, darkened near the wall ahead.
            for row in 0..first_floor_row {
                if !cov.is_free(row) {
                    continue;
                }
                let t = row_t[row];
                let ao = (0.72 + (t_term - t) * 0.9).min(1.0);
                let (texel, room) = if ceiling_plain && !SEM {
                    (ceiling_packed, NO_ROOM)
                } else {
                    let q = o + d * t;
                    let c = r.ceiling.top_texel(q.x, q.y);
                    (pack_rgb(c, 1.0), r.rooms.at(q.x, q.y))
                };
                let sp = SemanticPixel {
                    instance: 0,
                    class: CLASS_CEILING,
                    room,
                };
                out.put_packed(row * BLOCK + lc, texel, row_k[row] * ao, t, sp);
            }
            // Floor rows from the bottom up, darkened just in front of whatever stands on the floor.
            let mut contact = 0usize;
            for row in (first_floor_row..h).rev() {
                if !cov.is_free(row) {
                    continue;
                }
                let t = row_t[row];
                while contact < n
                    && (hits[contact].t_in < t || r.prisms[hits[contact].prism as usize].z0 > 0.02)
                {
                    contact += 1;
                }
                let ct = if contact < n {
                    hits[contact].t_in
                } else {
                    t_term
                };
                let ao = (0.6 + (ct - t) * 1.2).min(1.0);
                let q = o + d * t;
                let room = r.rooms.at(q.x, q.y);
                let texel = match r.floor_tex.get(room as usize) {
                    Some(tex) => tex.at(q.x, q.y),
                    None => 0x0080_8080,
                };
                out.put_packed(
                    row * BLOCK + lc,
                    texel,
                    row_k[row] * ao,
                    t,
                    SemanticPixel {
                        instance: 0,
                        class: CLASS_FLOOR,
                        room,
                    },
                );
            }
        }
        // Copy the block out, one row segment at a time.
        for row in 0..h {
            let dst = row * w + c0;
            let src = &out.rgb[row * BLOCK..row * BLOCK + bw];
            for (px, &packed) in rgb[dst * 3..(dst + bw) * 3].chunks_exact_mut(3).zip(src) {
                px.copy_from_slice(&packed.to_le_bytes()[..3]);
            }
            if DEPTH {
                depth[dst..dst + bw].copy_from_slice(&out.depth[row * BLOCK..row * BLOCK + bw]);
            }
            if SEM {
                sem[dst..dst + bw].copy_from_slice(&out.sem[row * BLOCK..row * BLOCK + bw]);
            }
        }
    }
}
