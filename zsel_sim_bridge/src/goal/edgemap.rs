//! Edgemap goals (ViewNav): Canny edges of the goal view's luminance, joined with depth
//! discontinuities where a depth buffer is given; white (255) edges on black (0), mono8.

use image::{GrayImage, Luma, RgbImage};

/// Thresholds of the edge detector, in Sobel-magnitude units of 0–255 luminance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeParams {
    /// Gaussian blur sigma (pixels) before the gradient.
    pub sigma: f32,
    /// Hysteresis low threshold.
    pub low: f32,
    /// Hysteresis high threshold.
    pub high: f32,
    /// Relative depth jump (|Δd| / d) between neighbours that counts as an edge.
    pub depth_jump: f32,
}

impl Default for EdgeParams {
    fn default() -> Self {
        EdgeParams {
            sigma: 1.0,
            low: 20.0,
            high: 50.0,
            depth_jump: 0.1,
        }
    }
}

/// The edgemap of a view: Canny on the RGB luminance, OR depth jumps if `depth` (row-major, metres,
/// same size) is given.
pub fn edgemap(rgb: &RgbImage, depth: Option<&[f32]>, params: &EdgeParams) -> GrayImage {
    let (w, h) = rgb.dimensions();
    let luma: Vec<f32> = rgb
        .pixels()
        .map(|p| 0.299 * p.0[0] as f32 + 0.587 * p.0[1] as f32 + 0.114 * p.0[2] as f32)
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

/// Canny edge detection on a single-channel image: blur, Sobel, non-maximum suppression, hysteresis.
pub fn canny(img: &[f32], w: usize, h: usize, p: &EdgeParams) -> Vec<bool> {
    let blurred = gaussian_blur(img, w, h, p.sigma);
    let at = |x: isize, y: isize| {
        blurred[(y.clamp(0, h as isize - 1) as usize) * w + x.clamp(0, w as isize - 1) as usize]
    };
    let mut mag = vec![0f32; w * h];
    let mut dir = vec![0u8; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let gx = at(x + 1, y - 1) + 2.0 * at(x + 1, y) + at(x + 1, y + 1)
                - at(x - 1, y - 1)
                - 2.0 * at(x - 1, y)
                - at(x - 1, y + 1);
            let gy = at(x - 1, y + 1) + 2.0 * at(x, y + 1) + at(x + 1, y + 1)
                - at(x - 1, y - 1)
                - 2.0 * at(x, y - 1)
                - at(x + 1, y - 1);
            let i = y as usize * w + x as usize;
            // The Sobel kernel sums 4 per side; divide so thresholds are in luminance units.
            mag[i] = (gx * gx + gy * gy).sqrt() / 4.0;
            let angle = gy.atan2(gx).to_degrees().rem_euclid(180.0);
            dir[i] = match angle {
                a if !(22.5..157.5).contains(&a) => 0, // horizontal gradient: compare left/right
                a if a < 67.5 => 1,
                a if a < 112.5 => 2, // vertical gradient: compare up/down
                _ => 3,
            };
        }
    }
    let m = |x: isize, y: isize| {
        if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
            0.0
        } else {
            mag[y as usize * w + x as usize]
        }
    };
    let mut strong = vec![0u8; w * h]; // 0 none, 1 weak, 2 strong
    for y in 0..h as isize {
        for x in 0..w as isize {
            let i = y as usize * w + x as usize;
            let v = mag[i];
            let (dx, dy) = [(1, 0), (1, 1), (0, 1), (-1, 1)][dir[i] as usize];
            if v < m(x + dx, y + dy) || v < m(x - dx, y - dy) {
                continue;
            }
            strong[i] = if v >= p.high {
                2
            } else if v >= p.low {
                1
            } else {
                0
            };
        }
    }
    // Hysteresis: weak pixels survive when 8-connected to a strong one.
    let mut out = vec![false; w * h];
    let mut stack: Vec<usize> = (0..w * h).filter(|&i| strong[i] == 2).collect();
    for &i in &stack {
        out[i] = true;
    }
    while let Some(i) = stack.pop() {
        let (x, y) = ((i % w) as isize, (i / w) as isize);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                    continue;
                }
                let j = ny as usize * w + nx as usize;
                if !out[j] && strong[j] == 1 {
                    out[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    out
}

fn gaussian_blur(img: &[f32], w: usize, h: usize, sigma: f32) -> Vec<f32> {
    if sigma <= 0.0 {
        return img.to_vec();
    }
    let r = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f32 = kernel.iter().sum();
    let kernel: Vec<f32> = kernel.iter().map(|k| k / sum).collect();
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut dst = vec![0f32; w * h];
        for y in 0..h as isize {
            for x in 0..w as isize {
                let mut acc = 0.0;
                for (k, kv) in kernel.iter().enumerate() {
                    let o = k as isize - r;
                    let (sx, sy) = if horizontal { (x + o, y) } else { (x, y + o) };
                    let sx = sx.clamp(0, w as isize - 1) as usize;
                    let sy = sy.clamp(0, h as isize - 1) as usize;
                    acc += kv * src[sy * w + sx];
                }
                dst[y as usize * w + x as usize] = acc;
            }
        }
        dst
    };
    pass(&pass(img, true), false)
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
