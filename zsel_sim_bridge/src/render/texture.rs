//! Floor and wall looks baked into small tiling textures, so the per-pixel work for the
//! largest surfaces is a table lookup instead of a procedural pattern. Each texture covers a
//! whole number of its pattern's periods, so tiling is seamless; wall textures span the wall
//! height in their second axis (panelling changes with height).

use super::lanes::TileLookup;
use crate::scene::{Pattern, Shader, TexCoord};

/// A baked texture: `1 << log2_w` texels along u (tiling), `h` along v (tiling when `tile_v`,
/// else clamped), texels packed as 0x00BBGGRR.
#[derive(Clone, Debug)]
pub(super) struct Texture {
    log2_w: u32,
    h: i32,
    tile_v: bool,
    texels_per_m_u: f32,
    texels_per_m_v: f32,
    texels: Vec<u32>,
}

/// Floor of a texel coordinate. Callers pass coordinates bounded by the validated pose
/// (|x|, |y| ≤ `MAX_POSE_COORD`), floor distances ≤ 1 km and ≤ 200 texels a metre, so
/// `x + 2^20` lies in [0, 2^31) and truncation is the floor.
#[inline(always)]
pub(super) fn floor_bounded(x: f32) -> i32 {
    let shifted = x + 1_048_576.0;
    debug_assert!(
        shifted.is_finite() && (0.0..2.0e9).contains(&shifted),
        "texel coordinate {x}"
    );
    // SAFETY: `shifted` is finite and in [0, 2^31) per the bound above, so the conversion
    // is exact truncation (the checked `as` costs several instructions per pixel).
    let i = unsafe { shifted.to_int_unchecked::<i32>() };
    i - 1_048_576
}

fn ifloor(x: f32) -> i32 {
    floor_bounded(x)
}

fn pack(c: [f32; 3]) -> u32 {
    let q = |x: f32| x.clamp(0.0, 255.0) as u32;
    q(c[0]) | q(c[1]) << 8 | q(c[2]) << 16
}

impl Texture {
    /// Bakes a floor look (u = x, v = y, both tiling).
    pub fn floor(shader: &Shader) -> Texture {
        let s = shader.scale;
        // (period along u, texels along u as log2, period along v, texels along v)
        let (pu, lw, pv, h) = match shader.pattern {
            Pattern::Plain => (1.0, 0, 1.0, 1),
            Pattern::Speckle | Pattern::Leaves => (1.92, 6, 1.92, 64),
            Pattern::Stripes => (s, 5, 1.0, 1),
            Pattern::Tiles => (4.0 * s, 6, 4.0 * s, 64),
            Pattern::Checker => (2.0 * s, 5, 2.0 * s, 32),
            Pattern::Planks => (14.0 * s, 7, 8.0 * s, 64),
            // Face-shaped patterns have no meaning on a floor: their base colour.
            Pattern::Wainscot
            | Pattern::Screen
            | Pattern::Panels
            | Pattern::Books
            | Pattern::Window => (1.0, 0, 1.0, 1),
        };
        Texture::bake(pu, lw, pv, h, true, |u, v| shader.top_texel(u, v))
    }

    /// Bakes a wall look: u along the wall (tiling), v = height from 0 to `ceiling` at 1.5 cm
    /// (not tiling), with the darkening near floor and ceiling baked in; stored column-major
    /// so a wall column's texels are contiguous.
    pub fn wall(shader: &Shader, ceiling: f32) -> Texture {
        let s = shader.scale;
        let (pu, log2_w) = match shader.pattern {
            Pattern::Plain => (1.0, 0),
            Pattern::Speckle | Pattern::Leaves => (1.92, 6),
            Pattern::Stripes => (s, 5),
            Pattern::Tiles => (4.0 * s, 6),
            Pattern::Checker => (2.0 * s, 5),
            Pattern::Planks => (14.0 * s, 7),
            Pattern::Wainscot => (0.15, 4),
            Pattern::Screen | Pattern::Panels | Pattern::Books | Pattern::Window => (1.0, 0),
        };
        let h = (ceiling / 0.015).ceil() as i32;
        let w = 1i32 << log2_w;
        let (tu, tv) = (w as f32 / pu, h as f32 / ceiling);
        let mut texels = Vec::with_capacity((w * h) as usize);
        for i in 0..w {
            for j in 0..h {
                let (u, z) = ((i as f32 + 0.5) / tu, (j as f32 + 0.5) / tv);
                let c = shader.texel(TexCoord {
                    u,
                    v: z,
                    width: f32::INFINITY,
                    v_min: 0.0,
                    v_max: ceiling,
                });
                let ao = (0.72 + z * 1.1).min(1.0) * (0.8 + (ceiling - z) * 1.0).min(1.0);
                texels.push(pack([c[0] * ao, c[1] * ao, c[2] * ao]));
            }
        }
        Texture {
            log2_w,
            h,
            tile_v: false,
            texels_per_m_u: tu,
            texels_per_m_v: tv,
            texels,
        }
    }

    /// The texels of the wall column at `u` (bottom to top) and texels per metre of height.
    #[inline(always)]
    pub fn wall_column(&self, u: f32) -> (&[u32], f32) {
        let i = (ifloor(u * self.texels_per_m_u) & ((1 << self.log2_w) - 1)) as usize;
        let h = self.h as usize;
        (&self.texels[i * h..(i + 1) * h], self.texels_per_m_v)
    }

    fn bake(
        pu: f32,
        log2_w: u32,
        pv: f32,
        h: i32,
        tile_v: bool,
        sample: impl Fn(f32, f32) -> [f32; 3],
    ) -> Texture {
        let w = 1i32 << log2_w;
        let (tu, tv) = (w as f32 / pu, h as f32 / pv);
        let mut texels = Vec::with_capacity((w * h) as usize);
        for j in 0..h {
            for i in 0..w {
                texels.push(pack(sample((i as f32 + 0.5) / tu, (j as f32 + 0.5) / tv)));
            }
        }
        Texture {
            log2_w,
            h,
            tile_v,
            texels_per_m_u: tu,
            texels_per_m_v: tv,
            texels,
        }
    }

    /// One texel everywhere (floors of rooms without a baked texture).
    pub fn solid(texel: u32) -> Texture {
        Texture {
            log2_w: 0,
            h: 1,
            tile_v: true,
            texels_per_m_u: 1.0,
            texels_per_m_v: 1.0,
            texels: vec![texel],
        }
    }

    /// The texture as the lane-wise floor kernel reads it (same texel as [`Texture::at`]).
    #[inline(always)]
    pub fn tile_lookup(&self) -> TileLookup<'_> {
        debug_assert!(self.tile_v && (self.h as u32).is_power_of_two());
        TileLookup {
            per_m_u: self.texels_per_m_u,
            per_m_v: self.texels_per_m_v,
            mask_u: (1 << self.log2_w) - 1,
            mask_v: self.h - 1,
            log2_w: self.log2_w,
            texels: &self.texels,
        }
    }

    /// The packed texel at (u, v) metres.
    #[inline(always)]
    pub fn at(&self, u: f32, v: f32) -> u32 {
        let i = ifloor(u * self.texels_per_m_u) & ((1 << self.log2_w) - 1);
        let mut j = ifloor(v * self.texels_per_m_v);
        j = if self.tile_v {
            j & (self.h - 1)
        } else {
            j.clamp(0, self.h - 1)
        };
        self.texels[((j << self.log2_w) | i) as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Material;

    #[test]
    fn baked_textures_tile_seamlessly_and_match_the_pattern_inside_a_period() {
        let m = Material::new(Pattern::Checker, [200, 200, 200], [20, 20, 20], 0.3).shader();
        let t = Texture::floor(&m);
        for k in 0..50 {
            let (u, v) = (k as f32 * 0.137 + 0.01, k as f32 * 0.071 + 0.02);
            let want = pack(m.top_texel(u, v));
            // Away from checker edges the baked texel equals the procedural one.
            let fu = (u / 0.3).fract();
            let fv = (v / 0.3).fract();
            if fu > 0.05 && fu < 0.95 && fv > 0.05 && fv < 0.95 {
                assert_eq!(t.at(u, v), want, "at ({u}, {v})");
            }
            assert_eq!(t.at(u, v), t.at(u + 0.6, v - 1.2), "tiling at ({u}, {v})");
        }
    }
}
