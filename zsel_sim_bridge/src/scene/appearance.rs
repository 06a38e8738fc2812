//! Surface appearance: a material is a procedural pattern over two colours, evaluated from
//! surface coordinates in metres. Each room type has its own family of floors and walls and
//! every house varies the colours and pattern scales, so rooms can be told apart by look.

use super::rng::{mix64, SimRng};
use serde::{Deserialize, Serialize};
use zsel_msgs::vocab::RoomType;

/// A procedural pattern; `scale` of the material sets its period in metres.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pattern {
    /// One flat colour.
    Plain,
    /// Fine brightness noise (carpet, plaster, fabric).
    Speckle,
    /// Vertical stripes (wallpaper) alternating base and accent.
    Stripes,
    /// Accent below height `scale`, base above, with a trim line (wall panelling).
    Wainscot,
    /// Square tiles of side `scale` with accent-coloured grout.
    Tiles,
    /// Checkerboard of side `scale`.
    Checker,
    /// Wooden boards of width `scale`, staggered joints.
    Planks,
    /// Blotchy mix of base and accent (foliage).
    Leaves,
    /// A dark screen inside a black bezel.
    Screen,
    /// Cabinet doors: panels separated by dark seams.
    Panels,
    /// Bookshelf: wooden boards every `scale` metres with coloured book spines between.
    Books,
    /// A window: sky-coloured panes (base, lighter toward the top) in an accent frame.
    Window,
}

/// A surface material: pattern, two colours and the pattern's scale.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// The pattern.
    pub pattern: Pattern,
    /// Main colour (sRGB).
    pub base: [u8; 3],
    /// Second colour (grout, stripes, lower panel, screen glow).
    pub accent: [u8; 3],
    /// Pattern period in metres.
    pub scale: f32,
}

/// Where on a surface a colour is asked for: `u` runs along the surface, `v` up it (or along
/// the second floor axis), in metres; `width` and `v_min..v_max` bound the face (objects).
#[derive(Clone, Copy, Debug)]
pub struct TexCoord {
    /// Coordinate along the face (0 at its left edge for object faces, world-aligned otherwise).
    pub u: f32,
    /// Height (walls, objects) or the second floor axis.
    pub v: f32,
    /// Face width for object faces (metres); infinite for walls and floors.
    pub width: f32,
    /// Lowest `v` of the face.
    pub v_min: f32,
    /// Highest `v` of the face.
    pub v_max: f32,
}

/// Floor as an integer without a libm call (the baseline x86-64 target has no SSE4.1 round).
#[inline(always)]
fn ifloor(x: f32) -> i32 {
    let i = x as i32;
    i - (x < i as f32) as i32
}

/// Fractional part in [0, 1).
#[inline(always)]
fn fract(x: f32) -> f32 {
    x - ifloor(x) as f32
}

#[inline(always)]
fn hash2(i: i32, j: i32, salt: u32) -> f32 {
    let h = mix64(
        ((i as u32 as u64) << 32 | j as u32 as u64)
            ^ ((salt as u64) << 17).wrapping_mul(0x9E37_79B9),
    );
    (h >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
}

#[inline(always)]
fn scaled(c: [f32; 3], k: f32) -> [f32; 3] {
    [c[0] * k, c[1] * k, c[2] * k]
}

#[inline(always)]
fn lerp3(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// Book spine colours (muted reds, blues, greens, ochres).
const BOOK_COLOURS: [[f32; 3]; 6] = [
    [140.0, 40.0, 35.0],
    [40.0, 60.0, 120.0],
    [50.0, 100.0, 60.0],
    [190.0, 150.0, 60.0],
    [220.0, 210.0, 190.0],
    [90.0, 50.0, 90.0],
];

impl Material {
    /// A material from parts.
    pub const fn new(pattern: Pattern, base: [u8; 3], accent: [u8; 3], scale: f32) -> Material {
        Material {
            pattern,
            base,
            accent,
            scale,
        }
    }

    /// One flat colour.
    pub const fn plain(base: [u8; 3]) -> Material {
        Material {
            pattern: Pattern::Plain,
            base,
            accent: base,
            scale: 1.0,
        }
    }

    /// The material with colours as floats and the inverse scale precomputed, for per-pixel use.
    pub fn shader(&self) -> Shader {
        let f = |c: [u8; 3]| [c[0] as f32, c[1] as f32, c[2] as f32];
        Shader {
            pattern: self.pattern,
            base: f(self.base),
            accent: f(self.accent),
            scale: self.scale,
            inv_scale: 1.0 / self.scale,
        }
    }

    /// The unlit colour at `tc`, channels in 0..=255 as floats.
    pub fn texel(&self, tc: TexCoord) -> [f32; 3] {
        self.shader().texel(tc)
    }
}

/// A [`Material`] prepared for per-pixel evaluation (float colours, inverse scale).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shader {
    /// The pattern.
    pub pattern: Pattern,
    /// Main colour, 0..=255.
    pub base: [f32; 3],
    /// Second colour, 0..=255.
    pub accent: [f32; 3],
    /// Pattern period, metres.
    pub scale: f32,
    /// 1 / scale.
    pub inv_scale: f32,
}

impl Shader {
    /// The unlit colour at `tc`, channels in 0..=255 as floats.
    #[inline(always)]
    pub fn texel(&self, tc: TexCoord) -> [f32; 3] {
        let base = self.base;
        let accent = self.accent;
        let s = self.scale;
        let inv = self.inv_scale;
        match self.pattern {
            Pattern::Plain => base,
            Pattern::Speckle => {
                let h = hash2(ifloor(tc.u * (1.0 / 0.03)), ifloor(tc.v * (1.0 / 0.03)), 1);
                scaled(base, 0.9 + 0.2 * h)
            }
            Pattern::Stripes => {
                let f = fract(tc.u * inv);
                if f < 0.5 {
                    base
                } else {
                    accent
                }
            }
            Pattern::Wainscot => {
                if tc.v < s {
                    let f = fract(tc.u * (1.0 / 0.15));
                    if f < 0.08 {
                        scaled(accent, 0.8)
                    } else {
                        accent
                    }
                } else if tc.v < s + 0.05 {
                    scaled(accent, 0.7)
                } else {
                    base
                }
            }
            Pattern::Tiles => {
                let fu = fract(tc.u * inv);
                let fv = fract(tc.v * inv);
                if fu < 0.06 || fv < 0.06 {
                    accent
                } else {
                    let h = hash2(ifloor(tc.u * inv), ifloor(tc.v * inv), 2);
                    scaled(base, 0.94 + 0.12 * h)
                }
            }
            Pattern::Checker => {
                let p = (ifloor(tc.u * inv) + ifloor(tc.v * inv)) & 1;
                if p == 0 {
                    base
                } else {
                    accent
                }
            }
            Pattern::Planks => {
                let row = ifloor(tc.v * inv) as f32;
                let fv = tc.v * inv - row;
                let len = s * 7.0;
                let inv_len = inv * (1.0 / 7.0);
                let shift = hash2(row as i32, 0, 3) * len;
                let col = ifloor((tc.u + shift) * inv_len) as f32;
                let fu = (tc.u + shift) * inv_len - col;
                if fv < 0.05 || fu < 0.008 {
                    scaled(base, 0.55)
                } else {
                    let h = hash2(col as i32, row as i32, 4);
                    let grain = hash2(ifloor(tc.u * 40.0), row as i32, 5);
                    lerp3(scaled(base, 0.82 + 0.3 * h), accent, 0.15 * grain)
                }
            }
            Pattern::Leaves => {
                let h = hash2(ifloor(tc.u * inv), ifloor(tc.v * inv), 6);
                let h2 = hash2(ifloor(tc.u * (inv * 2.0)), ifloor(tc.v * (inv * 2.0)), 7);
                scaled(lerp3(base, accent, h), 0.75 + 0.45 * h2)
            }
            Pattern::Window => {
                let frame = 0.06;
                let mid = (tc.u - tc.width * 0.5).abs() < 0.025;
                if tc.u < frame
                    || tc.u > tc.width - frame
                    || tc.v < tc.v_min + frame
                    || tc.v > tc.v_max - frame
                    || mid
                {
                    accent
                } else {
                    let t = (tc.v - tc.v_min) / (tc.v_max - tc.v_min).max(1e-3);
                    scaled(base, 0.85 + 0.25 * t)
                }
            }
            Pattern::Screen => {
                let bezel = 0.035;
                if tc.u < bezel
                    || tc.u > tc.width - bezel
                    || tc.v < tc.v_min + bezel
                    || tc.v > tc.v_max - bezel
                {
                    [18.0, 18.0, 20.0]
                } else {
                    let t = (tc.v - tc.v_min) / (tc.v_max - tc.v_min).max(1e-3);
                    let glare = if (tc.u / tc.width.max(1e-3) + t * 0.6 - 0.55).abs() < 0.06 {
                        1.35
                    } else {
                        1.0
                    };
                    scaled(lerp3(accent, base, t), glare)
                }
            }
            Pattern::Panels => {
                let n = ((tc.width * 2.0 + 0.5) as i32).max(1) as f32;
                let fu = fract(tc.u * n / tc.width.max(1e-3));
                let dv = tc.v - tc.v_min;
                if !(0.03..=0.97).contains(&fu) || dv < 0.04 || tc.v_max - tc.v < 0.03 {
                    scaled(base, 0.55)
                } else if (fu - 0.85).abs() < 0.03
                    && (tc.v - (tc.v_min + tc.v_max) * 0.5).abs() < 0.06
                {
                    accent
                } else {
                    base
                }
            }
            Pattern::Books => {
                let shelf = ifloor((tc.v - tc.v_min) * inv) as f32;
                let fv = (tc.v - tc.v_min) * inv - shelf;
                if fv < 0.08 || tc.u < 0.03 || tc.u > tc.width - 0.03 || tc.v > tc.v_max - 0.04 {
                    base
                } else {
                    let book = ifloor(tc.u * (1.0 / 0.045));
                    let h = hash2(book, shelf as i32, 8);
                    let top = 0.55 + 0.35 * hash2(book, shelf as i32, 9);
                    if fv > top || h > 0.9 {
                        scaled(base, 0.35)
                    } else {
                        BOOK_COLOURS[(h * 6.0) as usize % 6]
                    }
                }
            }
        }
    }
}

impl Shader {
    /// The unlit colour of a horizontal face (object tops and undersides, floors) at world
    /// point (x, y); face-shaped patterns (screens, panels, books, panelling) show their base.
    #[inline(always)]
    pub fn top_texel(&self, x: f32, y: f32) -> [f32; 3] {
        match self.pattern {
            Pattern::Screen | Pattern::Panels | Pattern::Books | Pattern::Wainscot => self.base,
            Pattern::Window => self.accent,
            _ => self.texel(TexCoord {
                u: x,
                v: y,
                width: f32::INFINITY,
                v_min: f32::NEG_INFINITY,
                v_max: f32::INFINITY,
            }),
        }
    }
}

/// The colour of a face pattern along one vertical line of an object face (fixed `u`,
/// width and height range), for patterns taking a few colours there: what depends only on
/// `u` is computed once, and each row picks a palette entry. Gives exactly
/// [`Shader::texel`]'s colours (the same operations), so renderers can use it per row.
#[derive(Clone, Copy, Debug)]
pub struct FaceColumn {
    /// The colours a row can take.
    pub palette: [[f32; 3]; 8],
    kind: ColumnKind,
    v_min: f32,
    v_max: f32,
}

#[derive(Clone, Copy, Debug)]
enum ColumnKind {
    /// Palette: base, seam (base·0.55), handle (accent).
    Panels {
        seam_u: bool,
        handle_u: bool,
        mid: f32,
    },
    /// Palette: the six spine colours, board (base), gap (base·0.35). Caches what the last
    /// shelf seen hashes to: its book's top, and its spine colour (or the gap, 7).
    Books {
        board_u: bool,
        book: i32,
        inv: f32,
        shelf: i32,
        top: f32,
        spine: usize,
    },
}

impl Shader {
    /// The pattern along the vertical line at `tc.u` of a face (`tc.v` is ignored), if it
    /// is one with few colours there (panels, books).
    #[inline(always)]
    pub fn face_column(&self, tc: TexCoord) -> Option<FaceColumn> {
        let base = self.base;
        let mut palette = [base; 8];
        let kind = match self.pattern {
            Pattern::Panels => {
                let n = ((tc.width * 2.0 + 0.5) as i32).max(1) as f32;
                let fu = fract(tc.u * n / tc.width.max(1e-3));
                palette[1] = scaled(base, 0.55);
                palette[2] = self.accent;
                ColumnKind::Panels {
                    seam_u: !(0.03..=0.97).contains(&fu),
                    handle_u: (fu - 0.85).abs() < 0.03,
                    mid: (tc.v_min + tc.v_max) * 0.5,
                }
            }
            Pattern::Books => {
                palette[..6].copy_from_slice(&BOOK_COLOURS);
                palette[6] = base;
                palette[7] = scaled(base, 0.35);
                ColumnKind::Books {
                    board_u: tc.u < 0.03 || tc.u > tc.width - 0.03,
                    book: ifloor(tc.u * (1.0 / 0.045)),
                    inv: self.inv_scale,
                    shelf: i32::MIN,
                    top: 0.0,
                    spine: 7,
                }
            }
            _ => return None,
        };
        Some(FaceColumn {
            palette,
            kind,
            v_min: tc.v_min,
            v_max: tc.v_max,
        })
    }
}

impl FaceColumn {
    /// For a panels column, what [`FaceColumn::index`] decides each row by, for lane-wise
    /// kernels: `[seam_u, handle_u]` and `[mid, v_min, v_max]`. A row at height `v` is
    /// entry 1 if `seam_u || v − v_min < 0.04 || v_max − v < 0.03`, else entry 2 if
    /// `handle_u && |v − mid| < 0.06`, else entry 0.
    pub fn panels(&self) -> Option<([bool; 2], [f32; 3])> {
        match self.kind {
            ColumnKind::Panels {
                seam_u,
                handle_u,
                mid,
            } => Some(([seam_u, handle_u], [mid, self.v_min, self.v_max])),
            _ => None,
        }
    }
}

impl FaceColumn {
    /// For a books column, what [`FaceColumn::index`] decides each row by, for lane-wise
    /// kernels: `board_u` and `[inv, v_min, v_max]`. A row at height `v`, with
    /// `x = (v − v_min)·inv` and `fv = x − floor(x)`, is entry 6 (board) if
    /// `fv < 0.08 || board_u || v > v_max − 0.04`, else entry 7 (gap) if `fv` is above its
    /// shelf `floor(x)`'s top, else that shelf's spine ([`FaceColumn::shelf`]).
    pub fn books(&self) -> Option<(bool, [f32; 3])> {
        match self.kind {
            ColumnKind::Books { board_u, inv, .. } => {
                Some((board_u, [inv, self.v_min, self.v_max]))
            }
            _ => None,
        }
    }

    /// The top (height fraction above which the gap shows) and spine palette entry of
    /// shelf `row` of a books column (cached for the last shelf asked); `(0, 7)` for other
    /// columns.
    #[inline(always)]
    pub fn shelf(&mut self, row: i32) -> (f32, usize) {
        let ColumnKind::Books {
            book,
            shelf,
            top,
            spine,
            ..
        } = &mut self.kind
        else {
            return (0.0, 7);
        };
        if row != *shelf {
            *shelf = row;
            let h = hash2(*book, row, 8);
            *top = 0.55 + 0.35 * hash2(*book, row, 9);
            *spine = if h > 0.9 { 7 } else { (h * 6.0) as usize % 6 };
        }
        (*top, *spine)
    }
}

impl FaceColumn {
    /// The palette index of the row at height `v`.
    #[inline(always)]
    pub fn index(&mut self, v: f32) -> usize {
        match &mut self.kind {
            ColumnKind::Panels {
                seam_u,
                handle_u,
                mid,
            } => {
                let dv = v - self.v_min;
                if *seam_u || dv < 0.04 || self.v_max - v < 0.03 {
                    1
                } else if *handle_u && (v - *mid).abs() < 0.06 {
                    2
                } else {
                    0
                }
            }
            ColumnKind::Books { board_u, inv, .. } => {
                let (board_u, inv) = (*board_u, *inv);
                let row = ifloor((v - self.v_min) * inv) as f32;
                let fv = (v - self.v_min) * inv - row;
                if fv < 0.08 || board_u || v > self.v_max - 0.04 {
                    return 6;
                }
                let (top, spine) = self.shelf(row as i32);
                if fv > top {
                    7
                } else {
                    spine
                }
            }
        }
    }
}

impl Material {
    /// The unlit colour of a horizontal face at world point (x, y) (see [`Shader::top_texel`]).
    pub fn top_texel(&self, x: f32, y: f32) -> [f32; 3] {
        self.shader().top_texel(x, y)
    }
}

/// Scales each channel of a colour by a random factor in [1-j, 1+j] (clamped to 0..=255).
pub fn jitter_colour(rng: &mut SimRng, c: [u8; 3], j: f32) -> [u8; 3] {
    let k = rng.uniform(1.0 - j, 1.0 + j);
    let mut out = [0u8; 3];
    for i in 0..3 {
        let kc = k * rng.uniform(1.0 - j * 0.4, 1.0 + j * 0.4);
        out[i] = (c[i] as f32 * kc).clamp(0.0, 255.0) as u8;
    }
    out
}

fn pick_colour(rng: &mut SimRng, palette: &[[u8; 3]]) -> [u8; 3] {
    let c = *rng.pick(palette);
    jitter_colour(rng, c, 0.08)
}

/// A floor and a wall material for a room of this type, drawn from its family.
pub fn room_materials(room_type: RoomType, rng: &mut SimRng) -> (Material, Material) {
    use Pattern::*;
    let woods: &[[u8; 3]] = &[[150, 100, 60], [120, 80, 50], [175, 130, 85], [100, 65, 40]];
    match room_type {
        RoomType::LivingRoom => {
            let floor = Material::new(
                Planks,
                pick_colour(rng, woods),
                [90, 60, 35],
                rng.uniform(0.14, 0.2),
            );
            let paint = pick_colour(
                rng,
                &[
                    [225, 205, 170],
                    [205, 170, 140],
                    [190, 200, 165],
                    [230, 215, 190],
                ],
            );
            let wall = if rng.chance(0.5) {
                Material::new(
                    Wainscot,
                    paint,
                    pick_colour(rng, &[[245, 245, 240], [150, 110, 80]]),
                    rng.uniform(0.8, 1.0),
                )
            } else {
                Material::new(Speckle, paint, paint, 1.0)
            };
            (floor, wall)
        }
        RoomType::Kitchen => {
            let floor = Material::new(
                Checker,
                pick_colour(rng, &[[235, 235, 230], [200, 120, 80], [215, 200, 160]]),
                pick_colour(rng, &[[40, 40, 45], [120, 60, 40], [150, 140, 120]]),
                rng.uniform(0.3, 0.45),
            );
            let wall = Material::new(
                Tiles,
                pick_colour(rng, &[[240, 240, 225], [220, 235, 210], [245, 225, 195]]),
                [170, 170, 165],
                rng.uniform(0.12, 0.2),
            );
            (floor, wall)
        }
        RoomType::Bedroom => {
            let floor = Material::new(
                Speckle,
                pick_colour(
                    rng,
                    &[
                        [190, 175, 150],
                        [130, 140, 170],
                        [170, 160, 160],
                        [150, 120, 110],
                    ],
                ),
                [0, 0, 0],
                1.0,
            );
            let a = pick_colour(
                rng,
                &[
                    [200, 190, 225],
                    [185, 210, 230],
                    [235, 200, 205],
                    [215, 230, 200],
                ],
            );
            let b = jitter_colour(rng, a, 0.0).map(|x| (x as f32 * 0.85) as u8);
            let wall = Material::new(Stripes, a, b, rng.uniform(0.12, 0.3));
            (floor, wall)
        }
        RoomType::Office => {
            let floor = if rng.chance(0.6) {
                Material::new(
                    Speckle,
                    pick_colour(rng, &[[95, 100, 110], [80, 95, 120], [110, 105, 95]]),
                    [0, 0, 0],
                    1.0,
                )
            } else {
                Material::new(
                    Planks,
                    pick_colour(rng, &[[90, 60, 40], [70, 50, 35]]),
                    [60, 40, 25],
                    0.12,
                )
            };
            let wall = Material::new(
                Plain,
                pick_colour(rng, &[[170, 185, 195], [200, 200, 195], [150, 170, 165]]),
                [0, 0, 0],
                1.0,
            );
            (floor, wall)
        }
        RoomType::Bathroom => {
            let floor = Material::new(
                Tiles,
                pick_colour(rng, &[[225, 225, 225], [170, 175, 180], [200, 225, 225]]),
                [110, 110, 115],
                rng.uniform(0.15, 0.25),
            );
            let wall = Material::new(
                Tiles,
                pick_colour(
                    rng,
                    &[
                        [150, 205, 220],
                        [120, 190, 180],
                        [235, 240, 245],
                        [175, 200, 235],
                    ],
                ),
                [235, 235, 235],
                rng.uniform(0.25, 0.35),
            );
            (floor, wall)
        }
        RoomType::DiningRoom => {
            let floor = if rng.chance(0.5) {
                Material::new(
                    Planks,
                    pick_colour(rng, woods),
                    [200, 160, 110],
                    rng.uniform(0.08, 0.12),
                )
            } else {
                Material::new(
                    Checker,
                    pick_colour(rng, &[[160, 110, 70]]),
                    pick_colour(rng, &[[110, 70, 40]]),
                    0.25,
                )
            };
            let upper = pick_colour(
                rng,
                &[
                    [150, 50, 50],
                    [110, 120, 70],
                    [200, 170, 110],
                    [70, 90, 120],
                ],
            );
            let lower = pick_colour(rng, &[[90, 60, 40], [235, 230, 220]]);
            (
                floor,
                Material::new(Wainscot, upper, lower, rng.uniform(0.9, 1.1)),
            )
        }
    }
}

#[cfg(test)]
mod face_column_tests {
    use super::*;

    #[test]
    fn face_columns_give_the_texel_colours() {
        for (pattern, scale) in [
            (Pattern::Panels, 1.0),
            (Pattern::Books, 0.31),
            (Pattern::Books, 0.27),
        ] {
            let s = Material::new(pattern, [150, 110, 70], [30, 40, 200], scale).shader();
            for (width, v_min, v_max) in
                [(0.9f32, 0.1f32, 1.9f32), (0.45, 0.0, 0.8), (2.3, 0.4, 2.2)]
            {
                for iu in 0..97 {
                    let u = width * iu as f32 / 96.0;
                    let tc = TexCoord {
                        u,
                        v: 0.0,
                        width,
                        v_min,
                        v_max,
                    };
                    let mut col = s.face_column(tc).expect("a face column");
                    // Rows bottom to top and back down (the shelf cache must follow).
                    let rows: Vec<f32> = (0..400)
                        .chain((0..400).rev())
                        .map(|k| v_min + (v_max - v_min) * k as f32 / 399.0)
                        .collect();
                    for v in rows {
                        let want = s.texel(TexCoord { v, ..tc });
                        let got = col.palette[col.index(v)];
                        assert_eq!(
                            got.map(f32::to_bits),
                            want.map(f32::to_bits),
                            "{pattern:?} u {u} v {v}"
                        );
                    }
                }
            }
        }
        let plain = Material::plain([1, 2, 3]).shader();
        assert!(plain
            .face_column(TexCoord {
                u: 0.0,
                v: 0.0,
                width: 1.0,
                v_min: 0.0,
                v_max: 1.0
            })
            .is_none());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn room_families_differ_by_pattern() {
        let mut rng = SimRng::new(1);
        let walls: Vec<Pattern> = RoomType::ALL
            .iter()
            .map(|&t| room_materials(t, &mut rng).1.pattern)
            .collect();
        // Bedroom (stripes), office (plain) and bathroom/kitchen (tiles) walls are recognisable.
        assert_eq!(walls[RoomType::Bedroom.index()], Pattern::Stripes);
        assert_eq!(walls[RoomType::Office.index()], Pattern::Plain);
        assert_eq!(walls[RoomType::Bathroom.index()], Pattern::Tiles);
    }

    #[test]
    fn texels_stay_in_range() {
        let m = Material::new(Pattern::Planks, [250, 250, 250], [255, 255, 255], 0.15);
        for i in 0..100 {
            let t = m.texel(TexCoord {
                u: i as f32 * 0.37,
                v: i as f32 * 0.11,
                width: 1.0,
                v_min: 0.0,
                v_max: 1.0,
            });
            assert!(t.iter().all(|c| c.is_finite() && *c >= 0.0));
        }
    }
}
