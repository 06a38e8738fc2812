//! The edgemap-goal convention (ViewNav): an edgemap goal is the Canny edges of a view's
//! luminance, white (255) on black (0). The simulator makes goals this way and the node sees
//! its own view this way, so both sides share one detector.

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

/// Luminance (ITU-R BT.601 weights) of an RGB pixel, in 0..255 units.
pub fn luma(r: f32, g: f32, b: f32) -> f32 {
    0.299 * r + 0.587 * g + 0.114 * b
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

    #[test]
    fn a_bright_square_gives_edges_on_its_boundary_only() {
        let (w, h) = (32, 32);
        let img: Vec<f32> = (0..w * h)
            .map(|i| {
                if (8..24).contains(&(i % w)) && (8..24).contains(&(i / w)) {
                    200.0
                } else {
                    30.0
                }
            })
            .collect();
        let e = canny(&img, w, h, &EdgeParams::default());
        assert!(!e[16 * w + 16] && !e[2 * w + 2]);
        assert!((6..=9).any(|x| e[16 * w + x]), "no edge near the left side");
        assert!(canny(&vec![90.0; w * h], w, h, &EdgeParams::default())
            .iter()
            .all(|v| !v));
    }
}
