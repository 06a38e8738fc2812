//! PNG exports for people to look at: camera frames (RGB, depth colour map, semantic colour
//! map) and top-down maps of a house with the navigable area, the agent's path and the goal.

mod colour;
mod map;

pub use colour::{depth_to_rgb, semantic_to_rgb, SemanticColouring};
pub use map::TopDownMap;

use anyhow::Context;
use std::path::Path;

/// Writes RGB bytes (row-major, 3 per pixel) as a PNG; the error names the file.
pub fn write_rgb_png(
    path: impl AsRef<Path>,
    width: usize,
    height: usize,
    rgb: &[u8],
) -> anyhow::Result<()> {
    let path = path.as_ref();
    anyhow::ensure!(
        rgb.len() == width * height * 3,
        "{}: {} bytes for a {width}x{height} RGB image",
        path.display(),
        rgb.len()
    );
    image::save_buffer(
        path,
        rgb,
        width as u32,
        height as u32,
        image::ExtendedColorType::Rgb8,
    )
    .with_context(|| format!("writing {}", path.display()))
}

/// Places images side by side (all the same height) with a gap, for panels like RGB | depth | semantics.
pub fn side_by_side(images: &[(&[u8], usize)], height: usize, gap: usize) -> (Vec<u8>, usize) {
    let width: usize =
        images.iter().map(|(_, w)| *w).sum::<usize>() + gap * images.len().saturating_sub(1);
    let mut out = vec![255u8; width * height * 3];
    let mut x0 = 0;
    for (img, w) in images {
        for y in 0..height {
            let src = &img[y * w * 3..(y + 1) * w * 3];
            out[(y * width + x0) * 3..(y * width + x0 + w) * 3].copy_from_slice(src);
        }
        x0 += w + gap;
    }
    (out, width)
}
