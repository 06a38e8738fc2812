//! What each ray hit covers in its column — the rows of its front face, the rows of its top
//! (seen from above) or underside (from below), and its light — worked out for a whole block
//! of columns at once, before the in-order coverage pass. Per hit this is eight divisions and
//! four float-to-row roundings; with the block's hits flattened into lanes the lane kernel
//! `lanes::hit_rows` does eight hits per vector instruction, with the same float operations
//! as [`HitBatch::scalar`] (the reference, also used for the hits the kernel leaves).

use super::lanes::run_lanes;
use super::trace::{Hit, RenderPrism, MAX_HITS};
use super::transpose::BLOCK;

/// Light direction on the floor plane for side faces.
pub(super) const LIGHT: [f32; 2] = [0.6, 0.8];

/// Most hits a block can hold.
pub(super) const HIT_CAP: usize = BLOCK * MAX_HITS;

/// The camera numbers the rows of a hit depend on: eye height, tangent of half the vertical
/// FoV, half the image height, and the image height.
#[derive(Clone, Copy)]
pub(super) struct RowCamera {
    pub eye: f32,
    pub tan_v: f32,
    pub half_h: f32,
    pub h: i32,
}

/// A block's hits, its columns' one after the other (inputs), and what each covers (outputs):
/// light `k0` and front-face rows `face_ra..face_rb` (when the camera is not inside the
/// prism), and rows `top_ra..=top_rb` of the top or underside at height `z_face` with
/// brightness `k_face` (`0..=-1`, none, if the prism spans the eye height).
pub(super) struct HitBatch {
    pub n: usize,
    pub t_in: [f32; HIT_CAP],
    pub t_out: [f32; HIT_CAP],
    pub nx: [f32; HIT_CAP],
    pub ny: [f32; HIT_CAP],
    pub z0: [f32; HIT_CAP],
    pub z1: [f32; HIT_CAP],
    pub k0: [f32; HIT_CAP],
    pub face_ra: [i32; HIT_CAP],
    pub face_rb: [i32; HIT_CAP],
    pub top_ra: [i32; HIT_CAP],
    pub top_rb: [i32; HIT_CAP],
    pub z_face: [f32; HIT_CAP],
    pub k_face: [f32; HIT_CAP],
}

impl Default for HitBatch {
    fn default() -> Self {
        HitBatch {
            n: 0,
            t_in: [0.0; HIT_CAP],
            t_out: [0.0; HIT_CAP],
            nx: [0.0; HIT_CAP],
            ny: [0.0; HIT_CAP],
            z0: [0.0; HIT_CAP],
            z1: [0.0; HIT_CAP],
            k0: [0.0; HIT_CAP],
            face_ra: [0; HIT_CAP],
            face_rb: [0; HIT_CAP],
            top_ra: [0; HIT_CAP],
            top_rb: [0; HIT_CAP],
            z_face: [0.0; HIT_CAP],
            k_face: [0.0; HIT_CAP],
        }
    }
}

impl HitBatch {
    /// Lists the first `n[l]` hits of each of the block's `bw` columns, column after column
    /// (column `l`'s start in the list is `start[l]`), and works out what each covers.
    pub fn compute<const AVX2: bool>(
        &mut self,
        prisms: &[RenderPrism],
        hits: &[[Hit; MAX_HITS]; BLOCK],
        n: &[usize; BLOCK],
        bw: usize,
        start: &mut [usize; BLOCK],
        cam: RowCamera,
    ) {
        let mut j = 0;
        for l in 0..bw {
            start[l] = j;
            for hit in &hits[l][..n[l].min(MAX_HITS)] {
                let p = &prisms[hit.prism as usize];
                self.t_in[j] = hit.t_in;
                self.t_out[j] = hit.t_out;
                self.nx[j] = hit.normal.x;
                self.ny[j] = hit.normal.y;
                self.z0[j] = p.z0;
                self.z1[j] = p.z1;
                j += 1;
            }
        }
        self.n = j;
        let done = run_lanes!(AVX2, hit_rows(self, cam));
        for j in done..self.n {
            self.scalar(j, cam);
        }
    }

    /// Hit `j`'s light and rows, one at a time.
    #[inline(always)]
    pub fn scalar(&mut self, j: usize, cam: RowCamera) {
        let RowCamera {
            eye,
            tan_v,
            half_h,
            h,
        } = cam;
        let last_row = h - 1;
        let (t_in, t_out, z0, z1) = (self.t_in[j], self.t_out[j], self.z0[j], self.z1[j]);
        let inside = t_in <= 1e-4;
        if !inside {
            let light = 0.72 + 0.28 * (self.nx[j] * LIGHT[0] + self.ny[j] * LIGHT[1]);
            self.k0[j] = light * falloff(t_in);
            let inv_t = 1.0 / t_in;
            self.face_ra[j] = ceil_clamped(row_of((z1 - eye) * inv_t, tan_v, half_h), 0, h);
            self.face_rb[j] =
                floor_clamped(row_of((z0 - eye) * inv_t, tan_v, half_h), -1, last_row) + 1;
        }
        let (z_face, k_face, ra, rb) = if z1 < eye {
            let ra = ceil_clamped(row_of((z1 - eye) / t_out, tan_v, half_h), 0, h);
            let rb = if inside {
                last_row
            } else {
                floor_clamped(row_of((z1 - eye) / t_in, tan_v, half_h), -1, last_row)
            };
            (z1, 0.97, ra, rb)
        } else if z0 > eye {
            let ra = if inside {
                0
            } else {
                ceil_clamped(row_of((z0 - eye) / t_in, tan_v, half_h), 0, h)
            };
            let rb = floor_clamped(row_of((z0 - eye) / t_out, tan_v, half_h), -1, last_row);
            (z0, 0.5, ra, rb)
        } else {
            (0.0, 0.0, 0, -1)
        };
        self.z_face[j] = z_face;
        self.k_face[j] = k_face;
        self.top_ra[j] = ra;
        self.top_rb[j] = rb;
    }
}

/// Distance falloff of light.
#[inline(always)]
pub(super) fn falloff(t: f32) -> f32 {
    1.0 / (1.0 + 0.012 * t * t)
}

/// The (fractional) image row of image-plane height `v`.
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
