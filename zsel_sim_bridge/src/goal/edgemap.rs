//! Edgemap goals (ViewNav): Canny edges of the goal view's luminance, joined with depth
//! discontinuities where a depth buffer is given; white (255) edges on black (0), mono8.

use image::{GrayImage, Luma, RgbImage};
use zsel_msgs::edgemap::luma;
pub use zsel_msgs::edgemap::{canny, EdgeParams};

/// The edgemap of a view: Canny on the RGB luminance, OR depth jumps if `depth` (row-major, metres,
/// same size) is given.
pub fn edgemap(rgb: &RgbImage, depth: Option<&[f32]>, params: &EdgeParams) -> GrayImage {
    let (w, h) = rgb.dimensions();
    let luma: Vec<f32> = rgb
        .pixels()
        .map(|p| luma(p.0[0] as f32, p.0[1] as f32, p.0[2] as f32))
        .collect();
    let mut edges = canny(&luma, w as usize, h as usize, params);
    if let Some(d) = depth.filter(|d| d.len() == (w * h) as usize) {
        let (w, h) = (w as usize, h as usize);
        for y in 0..h {
            for x in 0..w {
                let a = d[y * w + x];
                let right = if x + 1 < w { d[y * w + x + 1] } else { a };
                let down = if y + 1 < h { d[(y + 1) * w + x] } else { a };
                let near = a.min(right).min(down).max(1e-3);
                if (a - right).abs().max((a - down).abs()) / near > params.depth_jump {
                    edges[y * w + x] = true;
                }
            }
        }
    }
    GrayImage::from_fn(w, h, |x, y| {
        Luma([if edges[(y * w + x) as usize] { 255 } else { 0 }])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    #[test]
    fn a_square_gives_a_thin_closed_outline() {
        let img = RgbImage::from_fn(64, 64, |x, y| {
            if (16..48).contains(&x) && (16..48).contains(&y) {
                Rgb([200, 180, 160])
            } else {
                Rgb([30, 30, 40])
            }
        });
        let e = edgemap(&img, None, &EdgeParams::default());
        assert_eq!(e.dimensions(), (64, 64));
        assert!(e.pixels().all(|p| p.0[0] == 0 || p.0[0] == 255));
        let on = e.pixels().filter(|p| p.0[0] == 255).count();
        // Perimeter 4·32 = 128 pixels; thin edges give about one or two pixels per boundary pixel.
        assert!((100..=300).contains(&on), "{on} edge pixels");
        // Edges sit on the boundary, the interior and the far background stay dark.
        assert_eq!(e.get_pixel(32, 32).0[0], 0);
        assert_eq!(e.get_pixel(4, 4).0[0], 0);
        for (x, y) in [(32, 15), (32, 16), (15, 32), (16, 32), (47, 32), (48, 32)] {
            let near = (-1i32..=1).any(|d| {
                e.get_pixel((x as i32 + d) as u32, y).0[0] == 255
                    || e.get_pixel(x, (y as i32 + d) as u32).0[0] == 255
            });
            assert!(near, "no edge near ({x},{y})");
        }
    }

    #[test]
    fn flat_image_has_no_edges_and_depth_jumps_add_them() {
        let img = RgbImage::from_pixel(32, 32, Rgb([120, 120, 120]));
        assert!(edgemap(&img, None, &EdgeParams::default())
            .pixels()
            .all(|p| p.0[0] == 0));
        let depth: Vec<f32> = (0..32 * 32)
            .map(|i| if i % 32 < 10 { 1.0 } else { 3.0 })
            .collect();
        let e = edgemap(&img, Some(&depth), &EdgeParams::default());
        assert!((0..32).all(|y| e.get_pixel(9, y).0[0] == 255));
        assert_eq!(e.pixels().filter(|p| p.0[0] == 255).count(), 32);
    }
}
