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
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let blurred = gaussian_blur(img, w, h, p.sigma);
    // The blurred image with a one-pixel border repeating its edge, so Sobel needs no clamping.
    let pw = w + 2;
    let padded: Vec<f32> = (0..h + 2)
        .flat_map(|y| {
            let row = &blurred[y.saturating_sub(1).min(h - 1) * w..][..w];
            std::iter::once(row[0])
                .chain(row.iter().copied())
                .chain(std::iter::once(row[w - 1]))
        })
        .collect();
    let mut mag = vec![0f32; w * h];
    let mut grad = vec![(0f32, 0f32); w * h];
    for y in 0..h {
        let (up, mid, down) = (
            &padded[y * pw..],
            &padded[(y + 1) * pw..],
            &padded[(y + 2) * pw..],
        );
        for x in 0..w {
            // Column x of the padded rows is x − 1 of the image.
            let gx = up[x + 2] + 2.0 * mid[x + 2] + down[x + 2] - up[x] - 2.0 * mid[x] - down[x];
            let gy =
                down[x] + 2.0 * down[x + 1] + down[x + 2] - up[x] - 2.0 * up[x + 1] - up[x + 2];
            let i = y * w + x;
            // The Sobel kernel sums 4 per side; divide so thresholds are in luminance units.
            mag[i] = (gx * gx + gy * gy).sqrt() / 4.0;
            grad[i] = (gx, gy);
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
            // Below the low threshold a pixel is never an edge: skip its direction (the atan2
            // was most of this loop's time).
            if v < p.low {
                continue;
            }
            let (dx, dy) = [(1, 0), (1, 1), (0, 1), (-1, 1)][direction(grad[i])];
            if v < m(x + dx, y + dy) || v < m(x - dx, y - dy) {
                continue;
            }
            strong[i] = if v >= p.high { 2 } else { 1 };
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

/// The gradient's direction, quantised to the four neighbour axes non-maximum suppression
/// compares along: 0 horizontal, 1 and 3 the diagonals, 2 vertical.
fn direction((gx, gy): (f32, f32)) -> usize {
    match gy.atan2(gx).to_degrees().rem_euclid(180.0) {
        a if !(22.5..157.5).contains(&a) => 0,
        a if a < 67.5 => 1,
        a if a < 112.5 => 2,
        _ => 3,
    }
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
    // Each pass reads a line padded with its edge values, so the inner loop has no clamping;
    // the sums are the same, in the same order.
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut dst = vec![0f32; w * h];
        let mut line = Vec::with_capacity(w.max(h) + 2 * r as usize);
        let mut acc: Vec<f32> = Vec::with_capacity(w.max(h));
        let (lines, len) = if horizontal { (h, w) } else { (w, h) };
        let stride = if horizontal { 1 } else { w };
        for l in 0..lines {
            let start = if horizontal { l * w } else { l };
            line.clear();
            line.extend(std::iter::repeat_n(src[start], r as usize));
            line.extend((0..len).map(|i| src[start + i * stride]));
            line.extend(std::iter::repeat_n(
                src[start + (len - 1) * stride],
                r as usize,
            ));
            // Tap by tap over the whole line (the same sums in the same order, but vectorised).
            acc.clear();
            acc.resize(len, 0.0);
            for (k, kv) in kernel.iter().enumerate() {
                for (a, v) in acc.iter_mut().zip(&line[k..k + len]) {
                    *a += kv * v;
                }
            }
            for (i, a) in acc.iter().enumerate() {
                dst[start + i * stride] = *a;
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
