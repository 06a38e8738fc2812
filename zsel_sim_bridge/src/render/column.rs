//! The column renderer. With no pitch and a fixed eye height every image column is one ray
//! on the floor plane. Columns go in blocks of eight: the block's rays are cast together
//! through the frame's view lists ([`super::trace`]), giving each column its prism hits
//! sorted by distance (up to the first full-height wall). The rows and light of every hit of
//! the block are worked out first, lane-wise over the block's hits ([`super::hit_rows`]),
//! and per column the hits' rooms (independent per hit, so the room-grid loads overlap);
//! then each hit's rows are filled front to back — its front face,
//! and its top (below eye height) or underside (above) — and the rows left over with floor or
//! ceiling. Shading: fixed directional light per face, distance falloff, and
//! ambient-occlusion-like darkening where floor and walls meet. Spans go through the lane
//! kernels of [`super::lanes`] (room walls, floor, plain ceiling, horizontal faces, panel
//! faces, shading of other object faces from per-row texels, depth and semantic fills), which
//! do each pixel's float operations exactly as the scalar code here, so every build writes
//! the same bytes.

use super::hit_rows::{falloff, HitBatch, RowCamera};
use super::lanes::{run_lanes, FACE_CHUNK};
use super::texture::Texture;
use super::trace::{Hit, ViewPrisms, MAX_HITS};
use super::{Camera, CameraConfig, Renderer, SemanticPixel, NO_ROOM, ROOM_WALL};
use crate::scene::{Pose, Shader, TexCoord, CLASS_CEILING, CLASS_FLOOR, CLASS_WALL};
use glam::Vec2;

const FALLBACK: Shader = Shader {
    pattern: crate::scene::Pattern::Plain,
    base: [128.0, 128.0, 128.0],
    accent: [128.0, 128.0, 128.0],
    scale: 1.0,
    inv_scale: 1.0,
};

/// Rooms along one ray: `ends[k]` is where the k-th stretch ends and `rooms[k]` the room
/// over it (rooms tile the house, so stretches follow each other); replaces a grid lookup
/// per floor and ceiling pixel by a pointer walk.
struct RoomSpans {
    ends: [f32; MAX_ROOM_SPANS],
    rooms: [u8; MAX_ROOM_SPANS],
    n: usize,
}

/// Most room stretches a ray keeps (later ones fall back to the room grid).
const MAX_ROOM_SPANS: usize = 16;

/// A room that may be in view: its id and its rectangle's corners relative to the camera.
#[derive(Clone, Copy)]
struct RoomInView {
    id: u8,
    min: Vec2,
    max: Vec2,
}

/// The rooms whose rectangles meet the view wedge (camera at `o`, looking along `fwd`,
/// `tan_h` the half-FoV tangent), in id order; rays miss every other room.
fn rooms_in_view(
    r: &Renderer,
    o: Vec2,
    fwd: Vec2,
    right: Vec2,
    tan_h: f32,
    out: &mut Vec<RoomInView>,
) {
    out.clear();
    let side = (1.0 + tan_h * tan_h).sqrt() * (1.0 + 1e-5);
    for (id, rect) in r.room_rects.iter().enumerate() {
        let rel = rect.center() - o;
        let radius = (rect.max - rect.min).length() * 0.5 * (1.0 + 1e-5) + 1e-3;
        let (depth, lateral) = (rel.dot(fwd), rel.dot(right));
        if depth + radius < 0.0 || lateral.abs() - tan_h * depth > radius * side {
            continue;
        }
        out.push(RoomInView {
            id: id as u8,
            min: rect.min - o,
            max: rect.max - o,
        });
    }
}

impl RoomSpans {
    fn along(rooms: &[RoomInView], d: Vec2) -> RoomSpans {
        let mut spans = RoomSpans {
            ends: [0.0; MAX_ROOM_SPANS],
            rooms: [NO_ROOM; MAX_ROOM_SPANS],
            n: 0,
        };
        let mut starts = [0f32; MAX_ROOM_SPANS];
        let inv = Vec2::new(1.0 / d.x, 1.0 / d.y);
        for room in rooms {
            let a = room.min * inv;
            let b = room.max * inv;
            let t0 = a.min(b).max_element().max(0.0);
            let t1 = a.max(b).min_element();
            if t1.is_nan() || t1 <= t0 || spans.n == MAX_ROOM_SPANS {
                continue;
            }
            // Insert sorted by start.
            let mut k = spans.n;
            while k > 0 && starts[k - 1] > t0 {
                starts[k] = starts[k - 1];
                spans.ends[k] = spans.ends[k - 1];
                spans.rooms[k] = spans.rooms[k - 1];
                k -= 1;
            }
            starts[k] = t0;
            spans.ends[k] = t1;
            spans.rooms[k] = room.id;
            spans.n += 1;
        }
        spans
    }
}

/// The room along a ray at increasing distances: caches the current stretch of
/// [`RoomSpans`] so a lookup is one comparison until the distance passes its end; past the
/// listed stretches every lookup goes to the room grid.
struct RoomCursor<'a> {
    spans: &'a RoomSpans,
    k: usize,
    /// Distance where the cached room stops applying (-inf: look up every time).
    end: f32,
    room: u8,
}

impl<'a> RoomCursor<'a> {
    fn new(spans: &'a RoomSpans) -> Self {
        RoomCursor {
            spans,
            k: 0,
            end: f32::NEG_INFINITY,
            room: NO_ROOM,
        }
    }

    /// The room at distance `t` (not less than the previous call's); `grid` looks a distance
    /// up in the room grid.
    #[inline(always)]
    fn at(&mut self, t: f32, grid: impl Fn(f32) -> u8) -> u8 {
        // Written so that NaN also takes the lookup.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !(t < self.end) {
            let s = self.spans;
            while self.k < s.n && s.ends[self.k] <= t {
                self.k += 1;
            }
            if self.k < s.n {
                self.room = s.rooms[self.k];
                self.end = s.ends[self.k];
            } else {
                self.room = grid(t);
                self.end = f32::NEG_INFINITY;
            }
        }
        self.room
    }
}

/// Scales the three 8-bit channels of a packed texel by `kf / 256` (kf ≤ 256) with two
/// multiplies (red and blue together, then green).
#[inline(always)]
fn shade_packed(texel: u32, kf: u32) -> u32 {
    let rb = (((texel & 0x00FF_00FF) * kf) >> 8) & 0x00FF_00FF;
    let g = (((texel & 0x0000_FF00) * kf) >> 8) & 0x0000_FF00;
    rb | g
}

/// One run of room-wall pixels: texel row `floor(j0 + v·dj)` of the baked wall column,
/// clamped to it, shaded by `kf / 256`. The floor is `floor_bounded`'s (coordinate offset by
/// 2^20 before truncation), so the texel chosen is the same as a per-pixel `floor_bounded`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn wall_run<const AVX2: bool>(
    out: &mut [u32],
    depth: &mut [f32],
    sem: &mut [SemanticPixel],
    v: &[f32],
    texels: &[u32],
    (j0, dj, kf): (f32, f32, u32),
    t: f32,
    sp: SemanticPixel,
) {
    const OFF: f32 = 1_048_576.0;
    let Some(top) = texels.len().checked_sub(1) else {
        return;
    };
    let hi = OFF + top as f32;
    let n = out.len().min(depth.len()).min(sem.len()).min(v.len());
    let done = run_lanes!(
        AVX2,
        wall(out, depth, sem, v, texels, (j0, dj, kf), (t, sp.to_bits()))
    );
    for i in done..n {
        // Clamping the shifted value to [2^20, 2^20 + top] before truncating equals
        // clamping the truncated integer to [0, top] (both bounds are integers).
        let y = (j0 + v[i] * dj + OFF).max(OFF).min(hi);
        // SAFETY: `y` is in [2^20, 2^20 + top] (max/min return a bound for NaN), so the
        // truncation is exact and j is in 0..=top, inside `texels`.
        let texel = unsafe {
            let j = y.to_int_unchecked::<i32>() as usize - OFF as usize;
            *texels.get_unchecked(j)
        };
        out[i] = shade_packed(texel, kf);
        depth[i] = t;
        sem[i] = sp;
    }
}

/// Plain-ceiling rows at distances `t` with brightness `k`: `packed` shaded by `(k·ao)·256`,
/// `ao` darkening toward the wall ahead at `t_term`.
#[inline(always)]
fn ceiling_span<const AVX2: bool>(out: &mut [u32], t: &[f32], k: &[f32], t_term: f32, packed: u32) {
    let n = out.len().min(t.len()).min(k.len());
    let done = run_lanes!(AVX2, ceiling(out, t, k, t_term, packed));
    for i in done..n {
        let ao = (0.72 + (t_term - t[i]) * 0.9).min(1.0);
        out[i] = shade_packed(packed, ((k[i] * ao) * 256.0) as u32);
    }
}

/// Floor rows at distances `t` with brightness `k` over one floor texture: the texel at
/// `o + d·t`, darkened in front of the contact distance `ct`, shaded by `(k·ao)·256`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn floor_span<const AVX2: bool>(
    out: &mut [u32],
    t: &[f32],
    k: &[f32],
    o: Vec2,
    d: Vec2,
    ct: f32,
    tex: &Texture,
) {
    let n = out.len().min(t.len()).min(k.len());
    let lookup = tex.tile_lookup();
    let done = run_lanes!(AVX2, floor(out, t, k, o, d, ct, &lookup));
    for i in done..n {
        let ao = (0.6 + (ct - t[i]) * 1.2).min(1.0);
        let q = o + d * t[i];
        out[i] = shade_packed(tex.at(q.x, q.y), ((k[i] * ao) * 256.0) as u32);
    }
}

/// Rows of a horizontal face `dz` above (or below) the eye, rows' `1/v` in `inv_v`: depth
/// `t = dz/v`, colour the material's top texel at `o + d·t` shaded by `k_face·falloff(t)`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn top_span<const AVX2: bool>(
    rgb: &mut [u32],
    depth: &mut [f32],
    inv_v: &[f32],
    dz: f32,
    o: Vec2,
    d: Vec2,
    material: &Shader,
    k_face: f32,
    buf: &mut FaceTexels,
) {
    use crate::scene::Pattern as P;
    let n = rgb.len().min(depth.len()).min(inv_v.len());
    let (rgb, depth, inv_v) = (&mut rgb[..n], &mut depth[..n], &inv_v[..n]);
    let flat = match material.pattern {
        P::Plain | P::Screen | P::Panels | P::Books | P::Wainscot | P::Window => {
            Some(material.top_texel(0.0, 0.0))
        }
        _ => None,
    };
    if let Some(c) = flat {
        let done = run_lanes!(AVX2, flat_top(rgb, depth, inv_v, dz, k_face, c));
        for i in done..n {
            let t = dz * inv_v[i];
            rgb[i] = pack_rgb(c, k_face * falloff(t));
            depth[i] = t;
        }
        return;
    }
    // One loop per pattern (the copy is a local whose pattern each arm pins): each row's
    // texel at `o + d·t` into `buf`, then shaded lane-wise.
    let m = *material;
    macro_rules! rows {
        () => {
            for ((rgb, depth), inv_v) in rgb
                .chunks_mut(FACE_CHUNK)
                .zip(depth.chunks_mut(FACE_CHUNK))
                .zip(inv_v.chunks(FACE_CHUNK))
            {
                for (j, &iv) in inv_v.iter().enumerate() {
                    let t = dz * iv;
                    let q = o + d * t;
                    buf.put(j, t, m.top_texel(q.x, q.y));
                }
                let ch = &buf.ch;
                let done = run_lanes!(AVX2, patterned_top(rgb, depth, inv_v, ch, dz, k_face));
                for i in done..rgb.len().min(FACE_CHUNK) {
                    let t = buf.z[i];
                    rgb[i] = pack_rgb([ch[0][i], ch[1][i], ch[2][i]], k_face * falloff(t));
                    depth[i] = t;
                }
            }
        };
    }
    match m.pattern {
        P::Speckle => rows!(),
        P::Stripes => rows!(),
        P::Tiles => rows!(),
        P::Checker => rows!(),
        P::Planks => rows!(),
        P::Leaves => rows!(),
        _ => rows!(),
    }
}

/// Per-row unlit texels (channels split) and heights or distances of up to [`FACE_CHUNK`]
/// rows of a face, for the lane-wise shading kernels.
struct FaceTexels {
    z: [f32; FACE_CHUNK],
    ch: [[f32; FACE_CHUNK]; 3],
}

impl FaceTexels {
    fn new() -> Self {
        FaceTexels {
            z: [0.0; FACE_CHUNK],
            ch: [[0.0; FACE_CHUNK]; 3],
        }
    }

    #[inline(always)]
    fn put(&mut self, j: usize, z: f32, c: [f32; 3]) {
        self.z[j] = z;
        self.ch[0][j] = c[0];
        self.ch[1][j] = c[1];
        self.ch[2][j] = c[2];
    }
}

/// One run of an object face or a material wall: height `z = eye + v·t_in` per row, the
/// material's texel there, darkened near the floor (and, for walls, the ceiling) and lit by
/// `k0`.
struct FaceRun {
    eye: f32,
    t_in: f32,
    ceil: f32,
    k0: f32,
}

impl FaceRun {
    /// The contact darkening at height `z`.
    #[inline(always)]
    fn ao<const WALL: bool>(&self, z: f32) -> f32 {
        if WALL {
            (0.72 + z * 1.1).min(1.0) * (0.8 + (self.ceil - z) * 1.0).min(1.0)
        } else {
            (0.78 + z * 0.9).min(1.0)
        }
    }

    /// Fills `out` (rows with image-plane heights `v`): plain, panel, bookshelf, window and
    /// screen materials are coloured and lit in one lane kernel each; the others gather
    /// each row's unlit texel into `buf` and shade them lane-wise.
    #[inline(always)]
    fn fill<const WALL: bool, const AVX2: bool>(
        &self,
        out: &mut [u32],
        v: &[f32],
        material: &Shader,
        mut tc: TexCoord,
        buf: &mut FaceTexels,
    ) {
        let n = out.len().min(v.len());
        let (out, v) = (&mut out[..n], &v[..n]);
        // What the lane kernels take: a row's height and light, and its darkening.
        let (row, shade) = ((self.eye, self.t_in, self.k0), (WALL, self.ceil));
        if material.pattern == crate::scene::Pattern::Plain {
            let done = run_lanes!(AVX2, plain_face(out, v, row, shade, material.base));
            self.finish::<WALL>(&mut out[done..], &v[done..], |_| material.base);
            return;
        }
        if let Some(mut column) = material.face_column(tc) {
            if let Some(rule) = column.panels() {
                // Panels: three colours picked by comparisons, lane-wise.
                let palette = [column.palette[0], column.palette[1], column.palette[2]];
                let done = run_lanes!(AVX2, panels(out, v, row, shade, rule, &palette));
                let (out, v) = (&mut out[done..], &v[done..]);
                self.finish::<WALL>(out, v, |z| column.palette[column.index(z) & 7]);
                return;
            }
            if let Some(rule) = column.books() {
                // Bookshelves: board, gap or the shelf's spine colour, lane-wise.
                let palette = column.palette;
                let mut shelf = |shelf_row| column.shelf(shelf_row);
                let done = run_lanes!(AVX2, books(out, v, row, shade, rule, &palette, &mut shelf));
                let (out, v) = (&mut out[done..], &v[done..]);
                self.finish::<WALL>(out, v, |z| palette[column.index(z) & 7]);
                return;
            }
            // Any other few-colour line: a palette entry per row.
            self.finish::<WALL>(out, v, |z| column.palette[column.index(z) & 7]);
            return;
        }
        let m = *material;
        use crate::scene::Pattern as P;
        if let P::Window | P::Screen = m.pattern {
            // Windows and screens: frame, pane or glass colour by comparisons, lane-wise.
            let screen = m.pattern == P::Screen;
            let margin = if screen { 0.035 } else { 0.06 };
            let rim_u = tc.u < margin
                || tc.u > tc.width - margin
                || (!screen && (tc.u - tc.width * 0.5).abs() < 0.025);
            let span = (tc.v_max - tc.v_min).max(1e-3);
            let rim = if screen { [18.0, 18.0, 20.0] } else { m.accent };
            let done = run_lanes!(
                AVX2,
                glass(
                    out,
                    v,
                    row,
                    shade,
                    (screen, rim_u, tc.u / tc.width.max(1e-3)),
                    [margin, tc.v_min, tc.v_max, span],
                    [m.base, m.accent, rim]
                )
            );
            self.finish::<WALL>(&mut out[done..], &v[done..], |z| {
                m.texel(TexCoord { v: z, ..tc })
            });
            return;
        }
        // One loop per pattern, so the pattern's branch and colour loads leave the loop
        // (the copy is a local whose pattern each arm pins).
        macro_rules! rows {
            () => {
                for (out, v) in out.chunks_mut(FACE_CHUNK).zip(v.chunks(FACE_CHUNK)) {
                    for (j, &v) in v.iter().enumerate() {
                        let z = self.eye + v * self.t_in;
                        tc.v = z;
                        buf.put(j, z, m.texel(tc));
                    }
                    self.shade::<WALL, AVX2>(out, buf);
                }
            };
        }
        match m.pattern {
            P::Plain => rows!(),
            P::Speckle => rows!(),
            P::Stripes => rows!(),
            P::Wainscot => rows!(),
            P::Tiles => rows!(),
            P::Checker => rows!(),
            P::Planks => rows!(),
            P::Leaves => rows!(),
            P::Screen => rows!(),
            P::Panels => rows!(),
            P::Books => rows!(),
            P::Window => rows!(),
        }
    }

    /// The rows a lane kernel left (`out`, image heights `v`) one at a time:
    /// `pack_rgb(texel(z), k0·ao(z))` at height `z = eye + v·t_in`.
    #[inline(always)]
    fn finish<const WALL: bool>(
        &self,
        out: &mut [u32],
        v: &[f32],
        mut texel: impl FnMut(f32) -> [f32; 3],
    ) {
        for (px, &v) in out.iter_mut().zip(v) {
            let z = self.eye + v * self.t_in;
            *px = pack_rgb(texel(z), self.k0 * self.ao::<WALL>(z));
        }
    }

    /// Shades the first `out.len()` (≤ [`FACE_CHUNK`]) texels of `buf` into `out`:
    /// `pack_rgb(texel, k0·ao(z))`, lane-wise then per pixel for the tail.
    #[inline(always)]
    fn shade<const WALL: bool, const AVX2: bool>(&self, out: &mut [u32], buf: &FaceTexels) {
        let n = out.len().min(FACE_CHUNK);
        let z = &buf.z[..n];
        let done = run_lanes!(AVX2, face(out, z, &buf.ch, self.k0, (WALL, self.ceil)));
        for i in done..n {
            let c = [buf.ch[0][i], buf.ch[1][i], buf.ch[2][i]];
            out[i] = pack_rgb(c, self.k0 * self.ao::<WALL>(z[i]));
        }
    }
}

/// Packs float channels times `k` as bytes 0x00BBGGRR, each `(c·k) as u8` (truncated,
/// saturating at 0 and 255, NaN to 0).
#[inline(always)]
fn pack_rgb(c: [f32; 3], k: f32) -> u32 {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86-64.
    unsafe {
        use std::arch::x86_64::*;
        // The three channels in one vector: the same multiply, then `max` with 0 second
        // (NaN gives 0) and `min` with 255, so truncation is `as u8`'s.
        let x = _mm_mul_ps(_mm_setr_ps(c[0], c[1], c[2], 0.0), _mm_set1_ps(k));
        let x = _mm_min_ps(_mm_max_ps(x, _mm_setzero_ps()), _mm_set1_ps(255.0));
        let i = _mm_cvttps_epi32(x);
        let bytes = _mm_packus_epi16(_mm_packs_epi32(i, i), _mm_setzero_si128());
        _mm_cvtsi128_si32(bytes) as u32 & 0x00FF_FFFF
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        (c[0] * k) as u8 as u32 | ((c[1] * k) as u8 as u32) << 8 | ((c[2] * k) as u8 as u32) << 16
    }
}

/// Per-column coverage: which rows already hold the nearest surface.
struct Coverage {
    mask: [u64; super::MAX_HEIGHT / 64],
    filled: usize,
}

/// Most row runs one span can be split into (spans in front cut it; word boundaries too).
const MAX_RUNS: usize = 96;

impl Coverage {
    /// Claims the still-free rows of `lo..hi` and lists them as runs `(start, end)`; returns
    /// how many runs there are.
    #[inline(always)]
    fn take_runs(&mut self, lo: usize, hi: usize, runs: &mut [(usize, usize); MAX_RUNS]) -> usize {
        let mut n = 0;
        if lo >= hi {
            return 0;
        }
        let (w0, w1) = (lo >> 6, (hi - 1) >> 6);
        if w1 <= w0 + 1 {
            // One or two words (every span of a frame up to 128 rows high): all of the
            // range free is one run, none of it free no run; else the loop below.
            let b = ((hi - 1) & 63) + 1;
            let (r0, r1) = if w0 == w1 {
                ((u64::MAX >> (64 - (b - (lo & 63)))) << (lo & 63), 0)
            } else {
                (u64::MAX << (lo & 63), u64::MAX >> (64 - b))
            };
            let (m0, m1) = (self.mask[w0], self.mask[w1]);
            let (m1, r1) = if w0 == w1 { (0, 0) } else { (m1, r1) };
            if (m0 & r0) | (m1 & r1) == 0 {
                self.mask[w0] = m0 | r0;
                if w1 != w0 {
                    self.mask[w1] = m1 | r1;
                }
                self.filled += hi - lo;
                runs[0] = (lo, hi);
                return 1;
            }
            if (r0 & !m0) | (r1 & !m1) == 0 {
                return 0;
            }
        }
        for wi in w0..=w1 {
            // This word's rows of lo..hi that are still free.
            let a = if wi == w0 { lo & 63 } else { 0 };
            let b = if wi == w1 { ((hi - 1) & 63) + 1 } else { 64 };
            let range = (u64::MAX >> (64 - (b - a))) << a;
            let mut free = range & !self.mask[wi];
            while free != 0 {
                if n == MAX_RUNS {
                    return n;
                }
                let s = free.trailing_zeros() as usize;
                let len = (!(free >> s)).trailing_zeros() as usize;
                let bits = (u64::MAX >> (64 - len)) << s;
                free &= !bits;
                self.mask[wi] |= bits;
                self.filled += len;
                let (start, end) = (wi * 64 + s, wi * 64 + s + len);
                if n > 0 && runs[n - 1].1 == start {
                    // Continues the previous run across a word boundary.
                    runs[n - 1].1 = end;
                } else {
                    runs[n] = (start, end);
                    n += 1;
                }
            }
        }
        n
    }
}

/// Sets a span's depths to `t` (lane kernels, scalar under 4).
#[inline(always)]
fn fill_depth<const AVX2: bool>(depth: &mut [f32], t: f32) {
    let (p, n) = (depth.as_mut_ptr() as *mut u32, depth.len());
    let done = run_lanes!(AVX2, fill_words(p, n, t.to_bits()));
    depth[done..].fill(t);
}

/// Sets a span's semantic pixels to `sp` (lane kernels, scalar under 4).
#[inline(always)]
fn fill_sem<const AVX2: bool>(sem: &mut [SemanticPixel], sp: SemanticPixel) {
    let (p, n) = (sem.as_mut_ptr() as *mut u32, sem.len());
    let done = run_lanes!(AVX2, fill_words(p, n, sp.to_bits()));
    sem[done..].fill(sp);
}

/// Copies a span's depths from `src` (lane kernels, scalar under 4).
#[inline(always)]
fn copy_depth<const AVX2: bool>(depth: &mut [f32], src: &[f32]) {
    let n = depth.len().min(src.len());
    let (p, q) = (depth.as_mut_ptr() as *mut u32, src.as_ptr() as *const u32);
    let done = run_lanes!(AVX2, copy_words(p, q, n));
    depth[done..n].copy_from_slice(&src[done..n]);
}

/// One column of the block scratch.
struct ColumnOut<'a> {
    rgb: &'a mut [u32],
    depth: &'a mut [f32],
    sem: &'a mut [SemanticPixel],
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
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe {
                render_blocks_avx2::<DEPTH, SEM>(r, cam, pose, &mut scratch, rgb, depth, sem)
            };
            return;
        }
        render_blocks::<DEPTH, SEM>(r, cam, pose, &mut scratch, rgb, depth, sem);
    });
}

/// Renders with the portable (SSE2) build of the frame loop whatever the CPU, so tests can
/// compare it with the AVX2 build that [`render_columns`] picks where available.
#[cfg(test)]
pub(super) fn render_columns_portable(
    r: &Renderer,
    cam: &Camera,
    pose: &Pose,
    rgb: &mut [u8],
    depth: &mut [f32],
    sem: &mut [SemanticPixel],
) {
    SCRATCH.with(|cell| {
        let mut scratch = cell.borrow_mut();
        scratch.ensure(cam.height());
        render_blocks::<true, true>(r, cam, pose, &mut scratch, rgb, depth, sem);
    });
}

/// Columns are rendered in blocks of [`BLOCK`] into a small column-major scratch that stays
/// in L1 cache, then transposed out (writing the frame column by column directly thrashes the
/// cache with strided stores).
use super::transpose::{self, BLOCK};

/// Per-thread scratch for one block of columns.
#[derive(Default)]
struct Scratch {
    rgb: Vec<u32>,
    depth: Vec<f32>,
    sem: Vec<SemanticPixel>,
    /// This frame's prisms per block of columns.
    view: ViewPrisms,
    /// Per-row distances and shading of floor and ceiling.
    rows: RowTables,
    /// This frame's rooms in view.
    rooms: Vec<RoomInView>,
    /// What the hits of the current block cover.
    hit_rows: Box<HitBatch>,
}

/// What floor and ceiling pixels share along a row (camera and heights only): distance and
/// brightness.
#[derive(Default)]
struct RowTables {
    /// Rows from here down are floor candidates, those above ceiling.
    first_floor_row: usize,
    /// Distance along the ray to the floor or ceiling.
    t: Vec<f32>,
    /// Light times distance falloff.
    k: Vec<f32>,
    /// The ceiling's base colour, packed.
    ceiling_packed: u32,
    /// What the tables were made for (camera, ceiling height, ceiling colour), so frames
    /// from the same camera in the same house reuse them.
    made_for: Option<(CameraConfig, u32, u32)>,
}

impl RowTables {
    fn prepare(&mut self, cam: &Camera, eye: f32, ceil: f32, ceiling: &Shader) -> &RowTables {
        let key = (cam.config, ceil.to_bits(), pack_rgb(ceiling.base, 1.0));
        if self.made_for == Some(key) {
            return self;
        }
        self.made_for = Some(key);
        let h = cam.height();
        let first_floor_row = cam.row_v.iter().position(|&v| v < 0.0).unwrap_or(h);
        self.first_floor_row = first_floor_row;
        self.t.clear();
        self.k.clear();
        self.ceiling_packed = pack_rgb(ceiling.base, 1.0);
        for row in 0..h {
            let t = if row < first_floor_row {
                (ceil - eye) * cam.inv_v[row]
            } else {
                -eye * cam.inv_v[row]
            }
            .min(1e3);
            let k = if row < first_floor_row { 0.95 } else { 0.92 } * falloff(t);
            self.t.push(t);
            self.k.push(k);
        }
        self
    }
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

/// [`render_blocks`] compiled for AVX2 (wider auto-vectorized loops, VEX encoding). Only
/// integer and IEEE float ops with the same rounding are used either way (no FMA
/// contraction), so the output is the same bytes.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn render_blocks_avx2<const DEPTH: bool, const SEM: bool>(
    r: &Renderer,
    cam: &Camera,
    pose: &Pose,
    scratch: &mut Scratch,
    rgb: &mut [u8],
    depth: &mut [f32],
    sem: &mut [SemanticPixel],
) {
    render_blocks_body::<DEPTH, SEM, true>(r, cam, pose, scratch, rgb, depth, sem)
}

/// The portable build of the frame loop.
#[allow(clippy::too_many_arguments)]
fn render_blocks<const DEPTH: bool, const SEM: bool>(
    r: &Renderer,
    cam: &Camera,
    pose: &Pose,
    scratch: &mut Scratch,
    rgb: &mut [u8],
    depth: &mut [f32],
    sem: &mut [SemanticPixel],
) {
    render_blocks_body::<DEPTH, SEM, false>(r, cam, pose, scratch, rgb, depth, sem)
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn render_blocks_body<const DEPTH: bool, const SEM: bool, const AVX2: bool>(
    r: &Renderer,
    cam: &Camera,
    pose: &Pose,
    scratch: &mut Scratch,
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
    let mut block_hits = [[Hit::default(); MAX_HITS]; BLOCK];
    let mut face_buf = FaceTexels::new();
    let mut rooms = [NO_ROOM; MAX_HITS];
    let mut start = [0usize; BLOCK];
    let row_cam = RowCamera {
        eye,
        tan_v: cam.tan_v,
        half_h,
        h: h as i32,
    };
    let mut traced = [(0usize, 0f32); BLOCK];
    let mut runs = [(0usize, 0usize); MAX_RUNS];
    let rows = scratch.rows.prepare(cam, eye, ceil, &r.ceiling);
    let first_floor_row = rows.first_floor_row;
    let (row_t, row_k) = (&rows.t[..h], &rows.k[..h]);
    let ceiling_plain = r.ceiling.pattern == crate::scene::Pattern::Plain;
    let ceiling_packed = rows.ceiling_packed;
    let sem_of = |instance: u16, class: u8, room: u8| SemanticPixel {
        instance,
        class,
        room,
    };
    scratch
        .view
        .prepare(&r.prisms, &r.area, o, fwd, right, cam.tan_h, w);
    rooms_in_view(r, o, fwd, right, cam.tan_h, &mut scratch.rooms);
    for c0 in (0..w).step_by(BLOCK) {
        let bw = BLOCK.min(w - c0);
        // Lanes past the image edge repeat the last column's ray (their results are unused).
        let ds: [Vec2; BLOCK] =
            std::array::from_fn(|lc| fwd + right * cam.col_u[c0 + lc.min(bw - 1)]);
        scratch
            .view
            .trace_block(c0, bw, &ds, &mut block_hits, &mut traced);
        // What every hit of the block covers, lane-wise over the block's hits.
        let n_hits = traced.map(|(n, _)| n);
        let batch = &mut *scratch.hit_rows;
        batch.compute::<AVX2>(&r.prisms, &block_hits, &n_hits, bw, &mut start, row_cam);
        for lc in 0..bw {
            let col = ColumnOut {
                rgb: &mut scratch.rgb[lc * h..(lc + 1) * h],
                depth: &mut scratch.depth[lc * h..(lc + 1) * h],
                sem: &mut scratch.sem[lc * h..(lc + 1) * h],
            };
            let d = ds[lc];
            let (n, t_term) = traced[lc];
            let hits = &block_hits[lc];
            let mut cov = Coverage {
                mask: [0u64; super::MAX_HEIGHT / 64],
                filled: 0,
            };
            // First each hit's room (independent per hit, so the room-grid loads overlap),
            // then the coverage pass in order.
            for (hit, room) in hits[..n].iter().zip(rooms.iter_mut()) {
                let p = &r.prisms[hit.prism as usize];
                *room = if p.class == CLASS_WALL {
                    let q = o + d * (hit.t_in - 0.02).max(0.0);
                    r.rooms.at(q.x, q.y)
                } else {
                    p.room
                };
            }
            for (k, (hit, &room)) in hits[..n].iter().zip(&rooms).enumerate() {
                if cov.filled >= h {
                    break;
                }
                let j = start[lc] + k;
                let p = &r.prisms[hit.prism as usize];
                let t_in = hit.t_in;
                let inside = t_in <= 1e-4;
                let is_wall = p.class == CLASS_WALL;
                let material = if p.material == ROOM_WALL {
                    r.room_wall.get(room as usize).unwrap_or(&FALLBACK)
                } else {
                    &r.materials[p.material as usize]
                };
                let sp = sem_of(p.instance, p.class, room);
                if !inside {
                    let k0 = batch.k0[j];
                    let kf0 = (k0 * 256.0) as u32;
                    let (ra, rb) = (batch.face_ra[j] as usize, batch.face_rb[j] as usize);
                    let nr = cov.take_runs(ra, rb, &mut runs);
                    let room_wall = p.material == ROOM_WALL && (room as usize) < r.wall_tex.len();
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
                    for &(r0, r1) in &runs[..nr] {
                        let rgb_run = &mut col.rgb[r0..r1];
                        let depth_run = &mut col.depth[r0..r1];
                        let sem_run = &mut col.sem[r0..r1];
                        let v_run = &cam.row_v[r0..r1];
                        if room_wall {
                            // Room walls: one baked texture column, height → texel linear in the row.
                            let (texels, per_m) = r.wall_tex[room as usize].wall_column(u);
                            wall_run::<AVX2>(
                                rgb_run,
                                depth_run,
                                sem_run,
                                v_run,
                                texels,
                                (eye * per_m, t_in * per_m, kf0.min(256)),
                                t_in,
                                sp,
                            );
                            continue;
                        } else {
                            let tc = TexCoord {
                                u,
                                v: 0.0,
                                width: hit.width,
                                v_min: p.z0,
                                v_max: p.z1,
                            };
                            let face = FaceRun {
                                eye,
                                t_in,
                                ceil,
                                k0,
                            };
                            if is_wall {
                                face.fill::<true, AVX2>(
                                    rgb_run,
                                    v_run,
                                    material,
                                    tc,
                                    &mut face_buf,
                                );
                            } else {
                                face.fill::<false, AVX2>(
                                    rgb_run,
                                    v_run,
                                    material,
                                    tc,
                                    &mut face_buf,
                                );
                            }
                        }
                        if DEPTH {
                            fill_depth::<AVX2>(depth_run, t_in);
                        }
                        if SEM {
                            fill_sem::<AVX2>(sem_run, sp);
                        }
                    }
                }
                let (z_face, k_face) = (batch.z_face[j], batch.k_face[j]);
                let (ra, rb) = (batch.top_ra[j], batch.top_rb[j]);
                if rb < ra {
                    continue;
                }
                let nr = cov.take_runs(ra as usize, (rb + 1).max(0) as usize, &mut runs);
                for &(r0, r1) in &runs[..nr] {
                    top_span::<AVX2>(
                        &mut col.rgb[r0..r1],
                        &mut col.depth[r0..r1],
                        &cam.inv_v[r0..r1],
                        z_face - eye,
                        o,
                        d,
                        material,
                        k_face,
                        &mut face_buf,
                    );
                    if SEM {
                        fill_sem::<AVX2>(&mut col.sem[r0..r1], sp);
                    }
                }
            }
            if cov.filled >= h {
                continue;
            }
            let spans = RoomSpans::along(&scratch.rooms, d);
            let grid_room = |t: f32| {
                let q = o + d * t;
                r.rooms.at(q.x, q.y)
            };
            // Ceiling rows, darkened near the wall ahead.
            let mut ceiling_rooms = RoomCursor::new(&spans);
            let nr = cov.take_runs(0, first_floor_row, &mut runs);
            for &(r0, r1) in &runs[..nr] {
                let (out, ts, ks) = (&mut col.rgb[r0..r1], &row_t[r0..r1], &row_k[r0..r1]);
                if ceiling_plain {
                    ceiling_span::<AVX2>(out, ts, ks, t_term, ceiling_packed);
                } else {
                    for ((px, &t), &k) in out.iter_mut().zip(ts).zip(ks) {
                        let ao = (0.72 + (t_term - t) * 0.9).min(1.0);
                        let q = o + d * t;
                        let texel = pack_rgb(r.ceiling.top_texel(q.x, q.y), 1.0);
                        *px = shade_packed(texel, ((k * ao) * 256.0) as u32);
                    }
                }
                if DEPTH {
                    copy_depth::<AVX2>(&mut col.depth[r0..r1], ts);
                }
                if SEM {
                    // Stretches of rows over one room.
                    let mut row = r0;
                    while row < r1 {
                        let room = ceiling_rooms.at(row_t[row], grid_room);
                        // Distances grow down the ceiling rows.
                        let room_end = ceiling_rooms.end;
                        let end = row + 1 + row_t[row + 1..r1].partition_point(|&t| t < room_end);
                        fill_sem::<AVX2>(&mut col.sem[row..end], sem_of(0, CLASS_CEILING, room));
                        row = end;
                    }
                }
            }
            // Floor rows from the bottom up, darkened just in front of whatever stands on the
            // floor: `ct` is the nearest grounded hit at or beyond the row's distance (else the
            // terminator), recomputed only when the distance passes it. Rows sharing `ct` and
            // the room are one span.
            let mut contact = 0usize;
            let mut ct = if n > 0 { f32::NEG_INFINITY } else { t_term };
            let mut floor_rooms = RoomCursor::new(&spans);
            let mut tex_room = u16::MAX;
            let mut tex = &r.floor_fallback;
            let nr = cov.take_runs(first_floor_row, h, &mut runs);
            for &(r0, r1) in runs[..nr].iter().rev() {
                let mut end = r1;
                while end > r0 {
                    let t = row_t[end - 1];
                    if contact < n && ct < t {
                        while contact < n && (hits[contact].t_in < t || !hits[contact].grounded) {
                            contact += 1;
                        }
                        ct = if contact < n {
                            hits[contact].t_in
                        } else {
                            t_term
                        };
                    }
                    let room = floor_rooms.at(t, grid_room);
                    if room as u16 != tex_room {
                        tex_room = room as u16;
                        tex = r.floor_tex.get(room as usize).unwrap_or(&r.floor_fallback);
                    }
                    // Distances grow up the floor rows: the span reaches up to the last row
                    // keeping `ct` (not passing it while it can move) and the room.
                    let (ct_moves, room_end) = (contact < n, floor_rooms.end);
                    // Written so that a NaN distance also ends the span (as the cursor does).
                    #[allow(clippy::neg_cmp_op_on_partial_ord)]
                    let start = r0
                        + row_t[r0..end - 1]
                            .partition_point(|&t| (ct_moves && ct < t) || !(t < room_end));
                    floor_span::<AVX2>(
                        &mut col.rgb[start..end],
                        &row_t[start..end],
                        &row_k[start..end],
                        o,
                        d,
                        ct,
                        tex,
                    );
                    if SEM {
                        fill_sem::<AVX2>(&mut col.sem[start..end], sem_of(0, CLASS_FLOOR, room));
                    }
                    end = start;
                }
                if DEPTH {
                    copy_depth::<AVX2>(&mut col.depth[r0..r1], &row_t[r0..r1]);
                }
            }
        }
        transpose::copy_out::<DEPTH, SEM, AVX2>(
            &scratch.rgb,
            &scratch.depth,
            &scratch.sem,
            h,
            w,
            c0,
            bw,
            rgb,
            depth,
            sem,
        );
    }
}
