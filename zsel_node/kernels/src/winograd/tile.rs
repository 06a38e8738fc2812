//! The F(2×2, 3×3) transform matrices applied to one tile, 16 channels at a time (`Lanes`), so
//! each line compiles to one 16-lane vector operation. The matrices (Lavin & Gray 2016) hold only
//! 0, ±1 and ±½, so every transform is exact up to one f32 rounding per add.
//!
//! Tiles are row-major 4×4 (`[i·4 + j]`), output tiles row-major 2×2, weights row-major 3×3.

/// One value per channel of a 16-channel block.
pub type Lanes = [f32; 16];

/// Input tile `d` (4×4) → `Bᵀ d B`, with `Bᵀ = [1 0 −1 0; 0 1 1 0; 0 −1 1 0; 0 1 0 −1]`.
#[inline(always)]
pub fn input(d: &[Lanes; 16]) -> [Lanes; 16] {
    let mut t = [[0f32; 16]; 16];
    for j in 0..4 {
        for l in 0..16 {
            t[j][l] = d[j][l] - d[8 + j][l];
            t[4 + j][l] = d[4 + j][l] + d[8 + j][l];
            t[8 + j][l] = d[8 + j][l] - d[4 + j][l];
            t[12 + j][l] = d[4 + j][l] - d[12 + j][l];
        }
    }
    let mut v = [[0f32; 16]; 16];
    for i in 0..4 {
        let r = 4 * i;
        for l in 0..16 {
            v[r][l] = t[r][l] - t[r + 2][l];
            v[r + 1][l] = t[r + 1][l] + t[r + 2][l];
            v[r + 2][l] = t[r + 2][l] - t[r + 1][l];
            v[r + 3][l] = t[r + 1][l] - t[r + 3][l];
        }
    }
    v
}

/// Product tile `m` (4×4) → output tile `Aᵀ m A` (2×2), with `Aᵀ = [1 1 1 0; 0 1 −1 −1]`.
#[inline(always)]
pub fn output(m: &[Lanes; 16]) -> [Lanes; 4] {
    let mut t = [[0f32; 16]; 8];
    for j in 0..4 {
        for l in 0..16 {
            t[j][l] = m[j][l] + m[4 + j][l] + m[8 + j][l];
            t[4 + j][l] = m[4 + j][l] - m[8 + j][l] - m[12 + j][l];
        }
    }
    let mut y = [[0f32; 16]; 4];
    for i in 0..2 {
        let r = 4 * i;
        for l in 0..16 {
            y[2 * i][l] = t[r][l] + t[r + 1][l] + t[r + 2][l];
            y[2 * i + 1][l] = t[r + 1][l] - t[r + 2][l] - t[r + 3][l];
        }
    }
    y
}

/// Output-gradient tile `dy` (2×2) → `A dy Aᵀ` (4×4), the gradient of the product tile.
#[inline(always)]
pub fn output_grad(dy: &[Lanes; 4]) -> [Lanes; 16] {
    let mut t = [[0f32; 16]; 8];
    for j in 0..2 {
        for l in 0..16 {
            let (a, b) = (dy[j][l], dy[2 + j][l]);
            t[j][l] = a;
            t[2 + j][l] = a + b;
            t[4 + j][l] = a - b;
            t[6 + j][l] = -b;
        }
    }
    let mut g = [[0f32; 16]; 16];
    for i in 0..4 {
        for l in 0..16 {
            let (a, b) = (t[2 * i][l], t[2 * i + 1][l]);
            g[4 * i][l] = a;
            g[4 * i + 1][l] = a + b;
            g[4 * i + 2][l] = a - b;
            g[4 * i + 3][l] = -b;
        }
    }
    g
}

/// 3×3 weights `g` → `G g Gᵀ` (4×4), with `G = [1 0 0; ½ ½ ½; ½ −½ ½; 0 0 1]`, in f64 so the
/// transformed weights are the exact values rounded once.
#[inline]
pub fn weight(g: &[f32]) -> [f32; 16] {
    let g: [f64; 9] = std::array::from_fn(|i| g[i] as f64);
    let mut t = [0f64; 12];
    for j in 0..3 {
        let (a, b, c) = (g[j], g[3 + j], g[6 + j]);
        t[j] = a;
        t[3 + j] = 0.5 * (a + b + c);
        t[6 + j] = 0.5 * (a - b + c);
        t[9 + j] = c;
    }
    let mut u = [0f32; 16];
    for i in 0..4 {
        let (a, b, c) = (t[3 * i], t[3 * i + 1], t[3 * i + 2]);
        u[4 * i] = a as f32;
        u[4 * i + 1] = (0.5 * (a + b + c)) as f32;
        u[4 * i + 2] = (0.5 * (a - b + c)) as f32;
        u[4 * i + 3] = c as f32;
    }
    u
}

/// Gradient of the transformed weights `du` (4×4) → gradient of the 3×3 weights `Gᵀ du G`.
#[inline]
pub fn weight_grad(du: &[f32]) -> [f32; 9] {
    let du: [f64; 16] = std::array::from_fn(|i| du[i] as f64);
    let mut t = [0f64; 12];
    for j in 0..4 {
        let (a, b, c, d) = (du[j], du[4 + j], du[8 + j], du[12 + j]);
        t[j] = a + 0.5 * (b + c);
        t[4 + j] = 0.5 * (b - c);
        t[8 + j] = 0.5 * (b + c) + d;
    }
    let mut g = [0f32; 9];
    for i in 0..3 {
        let (a, b, c, d) = (t[4 * i], t[4 * i + 1], t[4 * i + 2], t[4 * i + 3]);
        g[3 * i] = (a + 0.5 * (b + c)) as f32;
        g[3 * i + 1] = (0.5 * (b - c)) as f32;
        g[3 * i + 2] = (0.5 * (b + c) + d) as f32;
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                ((i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) >> 20) as f32 / 4096.0
                    - 0.5
            })
            .collect()
    }

    /// Lane l of every transform sees channel l's values; the direct 3×3 correlation of a 4×4
    /// tile gives the reference 2×2 outputs.
    #[test]
    fn transforms_compose_to_a_direct_3x3_correlation() {
        let (d, g) = (data(16 * 16, 1), data(16 * 9, 2));
        let tile: [Lanes; 16] = std::array::from_fn(|k| std::array::from_fn(|l| d[l * 16 + k]));
        let v = input(&tile);
        let mut m = [[0f32; 16]; 16];
        for l in 0..16 {
            let u = weight(&g[l * 9..l * 9 + 9]);
            for k in 0..16 {
                m[k][l] = u[k] * v[k][l];
            }
        }
        let y = output(&m);
        for l in 0..16 {
            for (o, yo) in y.iter().enumerate() {
                let (oy, ox) = (o / 2, o % 2);
                let mut r = 0f32;
                for ky in 0..3 {
                    for kx in 0..3 {
                        r += d[l * 16 + (oy + ky) * 4 + ox + kx] * g[l * 9 + ky * 3 + kx];
                    }
                }
                assert!(
                    (yo[l] - r).abs() < 1e-5,
                    "lane {l} output {o}: {} vs {r}",
                    yo[l]
                );
            }
        }
    }

    /// `output_grad` and `weight_grad` are the adjoints of `output` and `weight`:
    /// ⟨output(m), dy⟩ = ⟨m, output_grad(dy)⟩ and ⟨weight(g), du⟩ = ⟨g, weight_grad(du)⟩.
    #[test]
    fn gradient_transforms_are_adjoints() {
        let (md, dyd) = (data(16 * 16, 3), data(4 * 16, 4));
        let m: [Lanes; 16] = std::array::from_fn(|k| std::array::from_fn(|l| md[k * 16 + l]));
        let dy: [Lanes; 4] = std::array::from_fn(|k| std::array::from_fn(|l| dyd[k * 16 + l]));
        let (y, gm) = (output(&m), output_grad(&dy));
        for l in 0..16 {
            let lhs: f32 = (0..4).map(|k| y[k][l] * dy[k][l]).sum();
            let rhs: f32 = (0..16).map(|k| m[k][l] * gm[k][l]).sum();
            assert!((lhs - rhs).abs() < 1e-5, "lane {l}: {lhs} vs {rhs}");
        }
        let (g, du) = (data(9, 5), data(16, 6));
        let (u, gg) = (weight(&g), weight_grad(&du));
        let lhs: f32 = u.iter().zip(&du).map(|(a, b)| a * b).sum();
        let rhs: f32 = g.iter().zip(&gg).map(|(a, b)| a * b).sum();
        assert!((lhs - rhs).abs() < 1e-5, "{lhs} vs {rhs}");
    }
}
