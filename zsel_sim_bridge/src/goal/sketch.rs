//! Sketch goals: human Quick, Draw! drawings of a category (raw stroke ndjson under
//! `data/sketches/<category>/`), split by drawing id into train and test, rasterized as dark
//! strokes on white with jittered stroke width and placement.

use super::GoalSplit;
use anyhow::{bail, Context, Result};
use image::GrayImage;
use rand::Rng;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use zsel_msgs::vocab::ObjectCategory;

/// Side (pixels) of a sketch goal image.
pub const SKETCH_SIZE: u32 = 128;
/// Share of each category's drawings that go to the train split.
pub const SKETCH_TRAIN_SHARE: f32 = 0.8;

/// One human drawing: its id and strokes as polylines in the drawing's own pixel coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Sketch {
    /// The category drawn.
    pub category: ObjectCategory,
    /// Quick, Draw!'s unique drawing id, which decides the split.
    pub key_id: String,
    /// Strokes, each a polyline of (x, y) points.
    pub strokes: Vec<Vec<[f32; 2]>>,
    /// Which split the drawing belongs to (see [`assign_splits`]).
    pub split: GoalSplit,
}

/// Splits each category's drawings 80/20 by drawing id: ordered by a stable hash of `key_id`,
/// the first 80 % (rounded, leaving at least one) are train, the rest test. The same files
/// always give the same split.
pub fn assign_splits(sketches: &mut [Sketch]) {
    for category in ObjectCategory::ALL {
        let mut order: Vec<usize> = (0..sketches.len())
            .filter(|&i| sketches[i].category == category)
            .collect();
        order.sort_by_key(|&i| {
            (
                super::stable_hash(sketches[i].key_id.as_bytes()),
                sketches[i].key_id.clone(),
            )
        });
        let n = order.len();
        let train = ((n as f32 * SKETCH_TRAIN_SHARE).round() as usize)
            .min(n.saturating_sub(1))
            .max(1.min(n));
        for (rank, &i) in order.iter().enumerate() {
            sketches[i].split = if rank < train {
                GoalSplit::Train
            } else {
                GoalSplit::Test
            };
        }
    }
}

/// The folder name of a category under `data/sketches/` (`potted_plant`, `tv`, ...).
pub fn category_folder(category: ObjectCategory) -> String {
    category.name().replace(' ', "_")
}

/// The shipped drawings: `sketches/` of the data folder (see `data_dir`).
pub fn default_sketch_dir() -> PathBuf {
    crate::data_dir::data_dir().join("sketches")
}

#[derive(Deserialize)]
struct RawDrawing {
    key_id: String,
    drawing: Vec<Vec<Vec<f64>>>,
}

/// All drawings of all six categories, loaded once.
#[derive(Clone, Debug)]
pub struct SketchBank {
    sketches: Vec<Sketch>,
}

impl SketchBank {
    /// Loads `<dir>/<category>/*.ndjson` for every category; a missing folder, an empty category
    /// or a malformed line is an error naming the file, line and field.
    pub fn load(dir: &Path) -> Result<SketchBank> {
        let mut sketches = Vec::new();
        for category in ObjectCategory::ALL {
            let folder = dir.join(category_folder(category));
            let entries = std::fs::read_dir(&folder).with_context(|| {
                format!(
                    "sketch folder {} for category {category} (set {} to the data folder)",
                    folder.display(),
                    crate::data_dir::DATA_DIR_ENV
                )
            })?;
            let mut files: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "ndjson"))
                .collect();
            files.sort();
            let before = sketches.len();
            for file in files {
                sketches.extend(parse_ndjson(&file, category)?);
            }
            if sketches.len() == before {
                bail!(
                    "sketch folder {}: no drawings (*.ndjson) for category {category}",
                    folder.display()
                );
            }
        }
        assign_splits(&mut sketches);
        Ok(SketchBank { sketches })
    }

    /// Loads the drawings shipped with the crate.
    pub fn load_default() -> Result<SketchBank> {
        SketchBank::load(&default_sketch_dir())
    }

    /// All drawings of one category in one split, in file order.
    pub fn drawings(&self, category: ObjectCategory, split: GoalSplit) -> Vec<&Sketch> {
        self.sketches
            .iter()
            .filter(|s| s.category == category && s.split == split)
            .collect()
    }

    /// Every drawing loaded.
    pub fn all(&self) -> &[Sketch] {
        &self.sketches
    }

    /// A sketch goal: a random drawing of `category` from `split`, rasterized with jittered style.
    pub fn goal(
        &self,
        category: ObjectCategory,
        split: GoalSplit,
        rng: &mut impl Rng,
    ) -> Result<GrayImage> {
        let pool = self.drawings(category, split);
        if pool.is_empty() {
            bail!("no {split:?} sketches of category {category}");
        }
        let sketch = pool[rng.random_range(0..pool.len())];
        Ok(rasterize(sketch, &SketchStyle::jittered(SKETCH_SIZE, rng)))
    }
}

fn parse_ndjson(file: &Path, category: ObjectCategory) -> Result<Vec<Sketch>> {
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("reading sketch file {}", file.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let at = || format!("sketch file {} line {}", file.display(), i + 1);
        let raw: RawDrawing = serde_json::from_str(line).with_context(at)?;
        let mut strokes = Vec::with_capacity(raw.drawing.len());
        for (s, stroke) in raw.drawing.iter().enumerate() {
            if stroke.len() < 2 || stroke[0].len() != stroke[1].len() {
                bail!(
                    "{}: field drawing[{s}] needs x and y lists of equal length",
                    at()
                );
            }
            strokes.push(
                stroke[0]
                    .iter()
                    .zip(&stroke[1])
                    .map(|(&x, &y)| [x as f32, y as f32])
                    .collect(),
            );
        }
        if strokes.iter().all(|s: &Vec<[f32; 2]>| s.is_empty()) {
            bail!("{}: field drawing has no points", at());
        }
        out.push(Sketch {
            category,
            key_id: raw.key_id,
            strokes,
            split: GoalSplit::Train,
        });
    }
    Ok(out)
}

/// How one rasterization looks: image side, stroke width and where the drawing sits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SketchStyle {
    /// Image side in pixels.
    pub size: u32,
    /// Stroke width in pixels.
    pub stroke_width: f32,
    /// Fraction of the image side the drawing's longer side spans.
    pub scale: f32,
    /// Offset of the drawing's centre from the image centre, in pixels.
    pub offset: [f32; 2],
}

impl SketchStyle {
    /// The plain style: centred, 80 % of the image, 2.5 px strokes at 128 px.
    pub fn plain(size: u32) -> SketchStyle {
        SketchStyle {
            size,
            stroke_width: 2.5 * size as f32 / 128.0,
            scale: 0.8,
            offset: [0.0, 0.0],
        }
    }

    /// A randomly jittered style: width 1.5–4 px, scale 0.6–0.9, offset within the free margin.
    pub fn jittered(size: u32, rng: &mut impl Rng) -> SketchStyle {
        let unit = size as f32 / 128.0;
        let scale = rng.random_range(0.6..0.9);
        let margin = (1.0 - scale) * 0.5 * size as f32;
        SketchStyle {
            size,
            stroke_width: rng.random_range(1.5..4.0) * unit,
            scale,
            offset: [
                rng.random_range(-margin..=margin),
                rng.random_range(-margin..=margin),
            ],
        }
    }
}

/// Draws a sketch as anti-aliased dark strokes (0) on white (255), fitted into the style's box.
pub fn rasterize(sketch: &Sketch, style: &SketchStyle) -> GrayImage {
    let size = style.size.max(1);
    let mut ink = vec![0f32; (size * size) as usize];
    let points = sketch.strokes.iter().flatten();
    let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1.0);
    let k = style.scale * size as f32 / extent;
    let centre = [(lo[0] + hi[0]) * 0.5, (lo[1] + hi[1]) * 0.5];
    let half = size as f32 * 0.5;
    let map = |p: &[f32; 2]| {
        [
            (p[0] - centre[0]) * k + half + style.offset[0],
            (p[1] - centre[1]) * k + half + style.offset[1],
        ]
    };
    let radius = style.stroke_width * 0.5;
    for stroke in &sketch.strokes {
        let pts: Vec<[f32; 2]> = stroke.iter().map(map).collect();
        if pts.len() == 1 {
            draw_segment(&mut ink, size, pts[0], pts[0], radius);
        }
        for w in pts.windows(2) {
            draw_segment(&mut ink, size, w[0], w[1], radius);
        }
    }
    GrayImage::from_fn(size, size, |x, y| {
        let v = ink[(y * size + x) as usize].min(1.0);
        image::Luma([(255.0 * (1.0 - v)).round() as u8])
    })
}

/// Adds coverage of a capsule (segment a–b, radius r) with a one-pixel anti-aliased edge.
fn draw_segment(ink: &mut [f32], size: u32, a: [f32; 2], b: [f32; 2], radius: f32) {
    let reach = radius + 1.0;
    let x0 = (a[0].min(b[0]) - reach).floor().max(0.0) as i64;
    let x1 = (a[0].max(b[0]) + reach).ceil().min(size as f32 - 1.0) as i64;
    let y0 = (a[1].min(b[1]) - reach).floor().max(0.0) as i64;
    let y1 = (a[1].max(b[1]) + reach).ceil().min(size as f32 - 1.0) as i64;
    let d = [b[0] - a[0], b[1] - a[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    for y in y0..=y1 {
        for x in x0..=x1 {
            let p = [x as f32 + 0.5, y as f32 + 0.5];
            let t = if len2 > 0.0 {
                (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = [a[0] + t * d[0] - p[0], a[1] + t * d[1] - p[1]];
            let dist = (q[0] * q[0] + q[1] * q[1]).sqrt();
            let cover = (radius + 0.5 - dist).clamp(0.0, 1.0);
            let cell = &mut ink[(y as u32 * size + x as u32) as usize];
            *cell = cell.max(cover);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::collections::HashSet;

    #[test]
    fn every_category_has_train_and_test_drawings_disjoint() {
        let bank = SketchBank::load_default().unwrap();
        assert!(bank.all().len() >= 230, "{}", bank.all().len());
        for c in ObjectCategory::ALL {
            let train: HashSet<&str> = bank
                .drawings(c, GoalSplit::Train)
                .iter()
                .map(|s| s.key_id.as_str())
                .collect();
            let test: HashSet<&str> = bank
                .drawings(c, GoalSplit::Test)
                .iter()
                .map(|s| s.key_id.as_str())
                .collect();
            assert!(
                !train.is_empty() && !test.is_empty(),
                "{c}: {} train {} test",
                train.len(),
                test.len()
            );
            assert!(train.is_disjoint(&test), "{c}");
            let share = train.len() as f32 / (train.len() + test.len()) as f32;
            assert!((0.75..0.85).contains(&share), "{c}: train share {share}");
        }
    }

    #[test]
    fn split_is_80_20_by_id_whatever_the_file_order() {
        let make = |ids: &[u32]| -> Vec<Sketch> {
            ids.iter()
                .map(|i| Sketch {
                    category: ObjectCategory::Tv,
                    key_id: format!("{i}"),
                    strokes: vec![vec![[0.0, 0.0]]],
                    split: GoalSplit::Train,
                })
                .collect()
        };
        let mut a = make(&(0..10).collect::<Vec<_>>());
        let mut b = make(&(0..10).rev().collect::<Vec<_>>());
        assign_splits(&mut a);
        assign_splits(&mut b);
        let test_ids = |v: &[Sketch]| {
            let mut t: Vec<String> = v
                .iter()
                .filter(|s| s.split == GoalSplit::Test)
                .map(|s| s.key_id.clone())
                .collect();
            t.sort();
            t
        };
        assert_eq!(test_ids(&a).len(), 2);
        assert_eq!(test_ids(&a), test_ids(&b));
        let mut two = make(&[1, 2]);
        assign_splits(&mut two);
        assert_eq!(
            test_ids(&two).len(),
            1,
            "a category of two keeps one held out"
        );
    }

    #[test]
    fn goal_has_shape_range_and_ink() {
        let bank = SketchBank::load_default().unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for c in ObjectCategory::ALL {
            for split in [GoalSplit::Train, GoalSplit::Test] {
                let img = bank.goal(c, split, &mut rng).unwrap();
                assert_eq!(img.dimensions(), (SKETCH_SIZE, SKETCH_SIZE));
                let dark = img.pixels().filter(|p| p.0[0] < 128).count();
                let white = img.pixels().filter(|p| p.0[0] == 255).count();
                let n = (SKETCH_SIZE * SKETCH_SIZE) as usize;
                // Strokes cover a small part; the background stays white.
                assert!(
                    dark > 100 && dark < n / 3,
                    "{c} {split:?}: {dark} dark pixels"
                );
                assert!(white > n / 2, "{c}: {white} white pixels");
            }
        }
    }

    #[test]
    fn jitter_changes_the_image_and_plain_is_centred() {
        let bank = SketchBank::load_default().unwrap();
        let s = &bank.drawings(ObjectCategory::Bed, GoalSplit::Train)[0];
        let plain = rasterize(s, &SketchStyle::plain(128));
        // The drawing's bounding box is centred and spans 80 % of the side.
        let (mut x0, mut x1, mut y0, mut y1) = (128, 0, 128, 0);
        for (x, y, p) in plain.enumerate_pixels() {
            if p.0[0] < 128 {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
        }
        let span = (x1 - x0).max(y1 - y0) as f32;
        assert!((span - 102.0).abs() < 6.0, "span {span}");
        assert!(
            ((x0 + x1) as f32 / 2.0 - 64.0).abs() < 4.0
                && ((y0 + y1) as f32 / 2.0 - 64.0).abs() < 4.0
        );
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let a = rasterize(s, &SketchStyle::jittered(128, &mut rng));
        let b = rasterize(s, &SketchStyle::jittered(128, &mut rng));
        assert_ne!(a, b);
    }

    #[test]
    fn bad_files_name_file_and_field() {
        let dir = std::env::temp_dir().join(format!("zsel_sketch_bad_{}", std::process::id()));
        for c in ObjectCategory::ALL {
            std::fs::create_dir_all(dir.join(category_folder(c))).unwrap();
            std::fs::write(
                dir.join(category_folder(c)).join("a.ndjson"),
                "{\"key_id\":\"1\",\"drawing\":[[[0,1],[0,1]]]}\n",
            )
            .unwrap();
        }
        assert!(SketchBank::load(&dir).is_ok());
        let bad = dir.join("tv").join("a.ndjson");
        std::fs::write(
            &bad,
            "{\"key_id\":\"1\",\"drawing\":[[[0,1],[0,1]]]}\n{\"key_id\":\"2\"}\n",
        )
        .unwrap();
        let msg = format!("{:#}", SketchBank::load(&dir).unwrap_err());
        assert!(
            msg.contains("a.ndjson line 2") && msg.contains("drawing"),
            "{msg}"
        );
        std::fs::write(&bad, "{\"key_id\":\"1\",\"drawing\":[[[0,1],[0]]]}\n").unwrap();
        let msg = format!("{:#}", SketchBank::load(&dir).unwrap_err());
        assert!(
            msg.contains("line 1") && msg.contains("drawing[0]"),
            "{msg}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
        let msg = format!("{:#}", SketchBank::load(&dir).unwrap_err());
        assert!(msg.contains("sketch folder"), "{msg}");
    }
}
