//! The F(2×2, 3×3) transform matrices applied to one tile, 16 channels at a time (`Lanes`), so
//! each line compiles to one 16-lane vector operation. The matrices (Lavin & Gray 2016) hold only
//! 0, ±1 and ±½, so every transform is exact up to one f32 rounding per add. Weights are
//! transformed 16 output channels at a time the same way.
//!
//! The tile transforms here are the reference for the vector ones in `avx512` (which run);
//! the weight transforms run as they are. Tiles are row-major 4×4 (`[i·4 + j]`), output tiles row-major 2×2, weights row-major 3×3.

/// One value per channel of a 16-channel block.
pub type Lanes = [f32; 16];

/// Input tile `d` (4×4) → `Bᵀ d B`, with `Bᵀ = [1 0 −1 0; 0 1 1 0; 0 −1 1 0; 0 1 0 −1]`.
#[cfg(test)]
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
#[cfg(test)]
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
#[cfg(test)]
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

/// 3×3 weights `g` → `G g Gᵀ` (4×4), with `G = [1 0 0; ½ ½ ½; ½ −½ ½; 0 0 1]`.
#[inline(always)]
pub fn weight(g: &[Lanes; 9]) -> [Lanes; 16] {
    let mut t = [[0f32; 16]; 12];
    for j in 0..3 {
        for l in 0..16 {
            let (a, b, c) = (g[j][l], g[3 + j][l], g[6 + j][l]);
            t[j][l] = a;
            t[3 + j][l] = 0.5 * (a + b + c);
            t[6 + j][l] = 0.5 * (a - b + c);
            t[9 + j][l] = c;
        }
    }
    let mut u = [[0f32; 16]; 16];
    for i in 0..4 {
        for l in 0..16 {
            let (a, b, c) = (t[3 * i][l], t[3 * i + 1][l], t[3 * i + 2][l]);
            u[4 * i][l] = a;
            u[4 * i + 1][l] = 0.5 * (a + b + c);
            u[4 * i + 2][l] = 0.5 * (a - b + c);
            u[4 * i + 3][l] = c;
        }
    }
    u
}

/// 3×3 weights `g` → `G g Gᵀ` (6×6) of F(4×4, 3×3), with
/// `G = [¼ 0 0; −⅙ −⅙ −⅙; −⅙ ⅙ −⅙; 1/24 1/12 ⅙; 1/24 −1/12 ⅙; 0 0 1]`.
#[inline(always)]
pub fn weight_f4(g: &[Lanes; 9]) -> [Lanes; 36] {
    #[inline(always)]
    fn g6(a: f32, b: f32, c: f32) -> [f32; 6] {
        // Multiplications by the rounded reciprocals (a division per value would dominate the
        // packing); each transformed weight is off by a few ulps at most.
        const SIXTH: f32 = 1.0 / 6.0;
        let (s, e) = (SIXTH * (a + c), (1.0 / 24.0) * a + SIXTH * c);
        let (bs, bt) = (SIXTH * b, (1.0 / 12.0) * b);
        [0.25 * a, -(s + bs), bs - s, e + bt, e - bt, c]
    }
    let mut t = [[0f32; 16]; 18];
    for j in 0..3 {
        for l in 0..16 {
            let r = g6(g[j][l], g[3 + j][l], g[6 + j][l]);
            for (i, v) in r.iter().enumerate() {
                t[3 * i + j][l] = *v;
            }
        }
    }
    let mut u = [[0f32; 16]; 36];
    for i in 0..6 {
        for l in 0..16 {
            let r = g6(t[3 * i][l], t[3 * i + 1][l], t[3 * i + 2][l]);
            for (k, v) in r.iter().enumerate() {
                u[6 * i + k][l] = *v;
            }
        }
    }
    u
}

/// Gradient of the F(4×4, 3×3) transformed weights `du` (6×6) → gradient of the 3×3 weights
/// `Gᵀ du G` (the adjoint of [`weight_f4`]).
#[inline(always)]
pub fn weight_grad_f4(du: &[Lanes; 36]) -> [Lanes; 9] {
    #[inline(always)]
    fn gt6(u: [f32; 6]) -> [f32; 3] {
        const SIXTH: f32 = 1.0 / 6.0;
        let (s12, d21) = (u[1] + u[2], u[2] - u[1]);
        let (s34, d34) = (u[3] + u[4], u[3] - u[4]);
        [
            0.25 * u[0] - SIXTH * s12 + (1.0 / 24.0) * s34,
            SIXTH * d21 + (1.0 / 12.0) * d34,
            SIXTH * (s34 - s12) + u[5],
        ]
    }
    let mut t = [[0f32; 16]; 18];
    for j in 0..6 {
        for l in 0..16 {
            let mut c = [0f32; 6];
            for (i, ci) in c.iter_mut().enumerate() {
                *ci = du[6 * i + j][l];
            }
            let r = gt6(c);
            for (i, v) in r.iter().enumerate() {
                t[6 * i + j][l] = *v;
            }
        }
    }
    let mut g = [[0f32; 16]; 9];
    for i in 0..3 {
        for l in 0..16 {
            let mut c = [0f32; 6];
            for (j, cj) in c.iter_mut().enumerate() {
                *cj = t[6 * i + j][l];
            }
            let r = gt6(c);
            for (k, v) in r.iter().enumerate() {
                g[3 * i + k][l] = *v;
            }
        }
    }
    g
}

/// Gradient of the transformed weights `du` (4×4) → gradient of the 3×3 weights `Gᵀ du G`.
#[inline(always)]
pub fn weight_grad(du: &[Lanes; 16]) -> [Lanes; 9] {
    let mut t = [[0f32; 16]; 12];
    for j in 0..4 {
        for l in 0..16 {
            let (a, b, c, d) = (du[j][l], du[4 + j][l], du[8 + j][l], du[12 + j][l]);
            t[j][l] = a + 0.5 * (b + c);
            t[4 + j][l] = 0.5 * (b - c);
            t[8 + j][l] = 0.5 * (b + c) + d;
        }
    }
    let mut g = [[0f32; 16]; 9];
    for i in 0..3 {
        for l in 0..16 {
            let (a, b, c, d) = (
                t[4 * i][l],
                t[4 * i + 1][l],
                t[4 * i + 2][l],
                t[4 * i + 3][l],
            );
            g[3 * i][l] = a + 0.5 * (b + c);
            g[3 * i + 1][l] = 0.5 * (b - c);
            g[3 * i + 2][l] = 0.5 * (b + c) + d;
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::microkernel::tests::data;

    /// Lane l of every transform sees channel l's values; the direct 3×3 correlation of a 4×4
    /// tile gives the reference 2×2 outputs.
    #[test]
    fn transforms_compose_to_a_direct_3x3_correlation() {
        let (d, g) = (data(16 * 16, 1), data(16 * 9, 2));
        let tile: [Lanes; 16] = std::array::from_fn(|k| std::array::from_fn(|l| d[l * 16 + k]));
        let taps: [Lanes; 9] = std::array::from_fn(|k| std::array::from_fn(|l| g[l * 9 + k]));
        let (v, u) = (input(&tile), weight(&taps));
        let mut m = [[0f32; 16]; 16];
        for k in 0..16 {
            for l in 0..16 {
                m[k][l] = u[k][l] * v[k][l];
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

    /// `output_grad` and `weight_grad` (also `weight_grad_f4`) are the adjoints of `output` and
    /// `weight` (`weight_f4`): ⟨output(m), dy⟩ = ⟨m, output_grad(dy)⟩ and
    /// ⟨weight(g), du⟩ = ⟨g, weight_grad(du)⟩.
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
        let (gd, dud) = (data(9 * 16, 5), data(36 * 16, 6));
        let g: [Lanes; 9] = std::array::from_fn(|k| std::array::from_fn(|l| gd[k * 16 + l]));
        let du: [Lanes; 36] = std::array::from_fn(|k| std::array::from_fn(|l| dud[k * 16 + l]));
        let (u, gg) = (weight_f4(&g), weight_grad_f4(&du));
        for l in 0..16 {
            let lhs: f32 = (0..36).map(|k| u[k][l] * du[k][l]).sum();
            let rhs: f32 = (0..9).map(|k| g[k][l] * gg[k][l]).sum();
            assert!((lhs - rhs).abs() < 1e-5, "F4 lane {l}: {lhs} vs {rhs}");
        }
        let g: [Lanes; 9] = std::array::from_fn(|k| std::array::from_fn(|l| gd[k * 16 + l]));
        let du: [Lanes; 16] = std::array::from_fn(|k| std::array::from_fn(|l| dud[k * 16 + l]));
        let (u, gg) = (weight(&g), weight_grad(&du));
        for l in 0..16 {
            let lhs: f32 = (0..16).map(|k| u[k][l] * du[k][l]).sum();
            let rhs: f32 = (0..9).map(|k| g[k][l] * gg[k][l]).sum();
            assert!((lhs - rhs).abs() < 1e-5, "lane {l}: {lhs} vs {rhs}");
        }
    }
}
