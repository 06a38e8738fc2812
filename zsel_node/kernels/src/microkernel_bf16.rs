//! Register-blocked bf16 GEMM tile with f32 accumulation (`vdpbf16ps`), the compute core of the
//! bf16 inference convolutions; same addressing as the f32 [`crate::microkernel::RowTile`].
//!
//! B is packed in pairs of consecutive reduction rows: element `(k, j)` of a panel with `ldb`
//! columns sits at `((k / 2)·ldb + j)·2 + k % 2`, so one 512-bit load holds 16 columns × 2 rows
//! and one broadcast 32-bit pair of A feeds 16 two-term dot products.

use crate::bf16_convert::from_bf16;
use crate::microkernel::LANES;

/// One output tile: `C[r, j] = Σ_t Σ_i A[a_rows[r] + taps[t] + i] · B[t·kc + i, j]` for
/// `r < rows`, `j < 16·nv`, A and B bf16 bits, C f32. `kc` is even; every `a_rows[r] + taps[t]`
/// is even. `a_rows`/`c_rows` have `mr` entries (unused rows may repeat a valid offset).
#[derive(Clone, Copy)]
pub struct RowTileBf16<'a> {
    pub a: &'a [u16],
    pub a_rows: &'a [usize],
    pub taps: &'a [usize],
    pub kc: usize,
    pub b: &'a [u16],
    /// Columns of the packed panel (a pair row is `2·ldb` values).
    pub ldb: usize,
    pub c_rows: &'a [usize],
    pub rows: usize,
    /// Implicit zero padding: taps outside the `h × w` input read `zero`.
    pub border: Option<BorderBf16<'a>>,
}

/// Where the taps of a tile's rows leave the `h × w` input (as [`crate::microkernel::Border`]).
#[derive(Clone, Copy)]
pub struct BorderBf16<'a> {
    pub h: usize,
    pub w: usize,
    pub row_yx: &'a [(isize, isize)],
    pub tap_yx: &'a [(isize, isize)],
    /// At least `kc` zeros.
    pub zero: &'a [u16],
}

impl RowTileBf16<'_> {
    /// Start of the `kc` A values of row `r`, tap `t` (offset `off = taps[t]`).
    #[inline(always)]
    fn a_ptr(&self, r: usize, t: usize, off: usize) -> *const u16 {
        if let Some(b) = &self.border {
            let ((y, x), (dy, dx)) = (b.row_yx[r], b.tap_yx[t]);
            if ((y + dy) as usize) >= b.h || ((x + dx) as usize) >= b.w {
                return b.zero.as_ptr();
            }
        }
        self.a
            .as_ptr()
            .wrapping_add(self.a_rows[r].wrapping_add(off))
    }
}

/// Runs one [`RowTileBf16`] writing into `c` (column block of `nv` vectors starting at `c[0]`).
///
/// # Safety
/// Every offset the tile describes must lie inside `a`, `b` and `c`; `c` may be shared between
/// threads only for disjoint tiles.
pub unsafe fn row_tile(t: &RowTileBf16<'_>, nv: usize, c: *mut f32) {
    #[cfg(target_arch = "x86_64")]
    if crate::precision::has_bf16() {
        // SAFETY: the CPU supports AVX-512F and AVX512-BF16; bounds are the caller's contract.
        unsafe {
            match (nv, t.a_rows.len()) {
                (4, 6) => return avx512::row_tile::<6, 4>(t, c),
                (2, 12) => return avx512::row_tile::<12, 2>(t, c),
                (1, 12) => return avx512::row_tile::<12, 1>(t, c),
                _ => {}
            }
        }
    }
    // SAFETY: forwarded contract.
    unsafe { row_tile_scalar(t, nv, c) }
}

/// Portable loop of the same tile (products of the bf16 values, f32 sums).
unsafe fn row_tile_scalar(t: &RowTileBf16<'_>, nv: usize, c: *mut f32) {
    let nb = nv * LANES;
    let mut acc = vec![0f32; nb];
    for r in 0..t.rows {
        acc.iter_mut().for_each(|v| *v = 0.0);
        for (ti, &off) in t.taps.iter().enumerate() {
            // SAFETY: a_ptr points at kc readable values (caller's contract).
            let arow = unsafe { std::slice::from_raw_parts(t.a_ptr(r, ti, off), t.kc) };
            for (i, &ab) in arow.iter().enumerate() {
                let (av, k) = (from_bf16(ab), ti * t.kc + i);
                let row = &t.b[(k / 2) * 2 * t.ldb..];
                for (j, s) in acc.iter_mut().enumerate() {
                    *s += av * from_bf16(row[j * 2 + k % 2]);
                }
            }
        }
        for (j, &s) in acc.iter().enumerate() {
            // SAFETY: caller guarantees the tile lies inside `c`.
            unsafe { *c.add(t.c_rows[r] + j) = s };
        }
    }
}

/// One output tile of the weight-gradient GEMM reducing over pixel pairs:
/// `C[r·ldc + j] (+)= Σ_q A[k_base[q] + a_off + r] · B[q·ldb + j]` for `r < rows`, `j < 16·nv`,
/// where every A and B element is a pair of bf16 values (low half first) and `·` is their
/// two-term dot product. `A` must have `mr` readable pairs past every `k_base[q] + a_off`.
#[derive(Clone, Copy)]
pub struct PixelTileBf16<'a> {
    pub a: &'a [u32],
    pub k_base: &'a [usize],
    pub a_off: usize,
    pub b: &'a [u32],
    pub ldb: usize,
    pub ldc: usize,
    pub rows: usize,
    pub accumulate: bool,
}

/// Runs one [`PixelTileBf16`] writing into `c` (tile origin).
///
/// # Safety
/// As for [`row_tile`].
pub unsafe fn pixel_tile(t: &PixelTileBf16<'_>, nv: usize, mr: usize, c: *mut f32) {
    #[cfg(target_arch = "x86_64")]
    if crate::precision::has_bf16() {
        // SAFETY: the CPU supports AVX-512F and AVX512-BF16; bounds are the caller's contract.
        unsafe {
            match (nv, mr) {
                (4, 6) => return avx512::pixel_tile::<6, 4>(t, c),
                (2, 12) => return avx512::pixel_tile::<12, 2>(t, c),
                (1, 12) => return avx512::pixel_tile::<12, 1>(t, c),
                _ => {}
            }
        }
    }
    // SAFETY: forwarded contract.
    unsafe { pixel_tile_scalar(t, nv, c) }
}

/// Two-term dot product of two bf16 pairs, in f32.
fn pair_dot(a: u32, b: u32) -> f32 {
    from_bf16(a as u16) * from_bf16(b as u16)
        + from_bf16((a >> 16) as u16) * from_bf16((b >> 16) as u16)
}

unsafe fn pixel_tile_scalar(t: &PixelTileBf16<'_>, nv: usize, c: *mut f32) {
    let nb = nv * LANES;
    let mut acc = vec![0f32; nb];
    for r in 0..t.rows {
        acc.iter_mut().for_each(|v| *v = 0.0);
        for (q, &kb) in t.k_base.iter().enumerate() {
            let av = t.a[kb + t.a_off + r];
            for (j, s) in acc.iter_mut().enumerate() {
                *s += pair_dot(av, t.b[q * t.ldb + j]);
            }
        }
        for (j, &s) in acc.iter().enumerate() {
            // SAFETY: caller guarantees the tile lies inside `c`.
            unsafe {
                let p = c.add(r * t.ldc + j);
                *p = if t.accumulate { *p + s } else { s };
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
// Indexed loops over the register-block arrays are the point here (they unroll into registers).
#[allow(clippy::needless_range_loop)]
mod avx512 {
    use super::{PixelTileBf16, RowTileBf16};
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx512f,avx512bf16")]
    pub unsafe fn pixel_tile<const MR: usize, const NV: usize>(t: &PixelTileBf16<'_>, c: *mut f32) {
        let mut acc = [[_mm512_setzero_ps(); NV]; MR];
        // SAFETY (all reads below): a_off + k_base[q] + r (r < MR) is inside `a`, B row q
        // inside `b` (caller's contract).
        let a = unsafe { t.a.as_ptr().add(t.a_off) };
        let mut bp = t.b.as_ptr();
        for &kb in t.k_base {
            let mut bv: [__m512bh; NV] = unsafe { std::mem::zeroed() };
            for v in 0..NV {
                bv[v] = unsafe {
                    std::mem::transmute::<__m512i, __m512bh>(_mm512_loadu_si512(
                        bp.add(v * 16) as *const _
                    ))
                };
            }
            let ap = unsafe { a.add(kb) };
            for r in 0..MR {
                let av =
                    std::mem::transmute::<__m512i, __m512bh>(_mm512_set1_epi32(
                        unsafe { *ap.add(r) } as i32,
                    ));
                for v in 0..NV {
                    acc[r][v] = _mm512_dpbf16_ps(acc[r][v], av, bv[v]);
                }
            }
            bp = bp.wrapping_add(t.ldb);
        }
        for r in 0..MR {
            if r < t.rows {
                for v in 0..NV {
                    // SAFETY: the tile's outputs lie inside `c`.
                    unsafe {
                        let p = c.add(r * t.ldc + v * 16);
                        let s = if t.accumulate {
                            _mm512_add_ps(_mm512_loadu_ps(p), acc[r][v])
                        } else {
                            acc[r][v]
                        };
                        _mm512_storeu_ps(p, s);
                    }
                }
            }
        }
    }

    #[target_feature(enable = "avx512f,avx512bf16")]
    pub unsafe fn row_tile<const MR: usize, const NV: usize>(t: &RowTileBf16<'_>, c: *mut f32) {
        let mut acc = [[_mm512_setzero_ps(); NV]; MR];
        let b = t.b.as_ptr();
        let (pairs, row) = (t.kc / 2, 2 * t.ldb);
        for (ti, &off) in t.taps.iter().enumerate() {
            let mut ap = [std::ptr::null::<u32>(); MR];
            for r in 0..MR {
                // Inside `a` (or the zero row) and 4-byte aligned pairs by the caller's contract.
                ap[r] = t.a_ptr(r, ti, off) as *const u32;
            }
            let mut bp = b.wrapping_add(ti * pairs * row);
            for i in 0..pairs {
                // SAFETY (all reads below): 16 column pairs at bp + 32v are inside `b`, and the
                // pair at ap[r] + i is inside `a`.
                let mut bv: [__m512bh; NV] = unsafe { std::mem::zeroed() };
                for v in 0..NV {
                    bv[v] = unsafe {
                        std::mem::transmute::<__m512i, __m512bh>(_mm512_loadu_si512(
                            bp.add(v * 32) as *const _
                        ))
                    };
                }
                for r in 0..MR {
                    let pair = unsafe { ap[r].add(i).read_unaligned() };
                    let av =
                        std::mem::transmute::<__m512i, __m512bh>(_mm512_set1_epi32(pair as i32));
                    for v in 0..NV {
                        acc[r][v] = _mm512_dpbf16_ps(acc[r][v], av, bv[v]);
                    }
                }
                bp = bp.wrapping_add(row);
            }
        }
        for r in 0..MR {
            if r < t.rows {
                for v in 0..NV {
                    // SAFETY: the tile's outputs lie inside `c`.
                    unsafe { _mm512_storeu_ps(c.add(t.c_rows[r] + v * 16), acc[r][v]) };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bf16_convert::to_bf16;

    fn data(n: usize, seed: u32) -> Vec<u16> {
        (0..n)
            .map(|i| {
                let v = ((i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) >> 20) as f32
                    / 4096.0
                    - 0.5;
                to_bf16(v)
            })
            .collect()
    }

    /// The dispatched pixel tile agrees with the portable loop for every tile shape, partial
    /// row counts and accumulation.
    #[test]
    fn dispatched_pixel_tiles_match_portable_loop() {
        let pairs = |n: usize, seed: u32| -> Vec<u32> {
            let h = data(2 * n, seed);
            (0..n)
                .map(|i| h[2 * i] as u32 | (h[2 * i + 1] as u32) << 16)
                .collect()
        };
        for (nv, mr) in [(4, 6), (2, 12), (1, 12)] {
            let nb = nv * LANES;
            let a = pairs(600, 3);
            let k_base: Vec<usize> = (0..45).map(|q| q * 11).collect();
            let b = pairs(45 * (nb + 5), 4);
            for rows in [mr, mr - 2] {
                for accumulate in [false, true] {
                    let t = PixelTileBf16 {
                        a: &a,
                        k_base: &k_base,
                        a_off: 7,
                        b: &b,
                        ldb: nb + 5,
                        ldc: nb + 3,
                        rows,
                        accumulate,
                    };
                    let (mut c1, mut c2) =
                        (vec![0.5f32; mr * (nb + 3)], vec![0.5f32; mr * (nb + 3)]);
                    // SAFETY: every offset above lies inside a, b and c.
                    unsafe {
                        pixel_tile(&t, nv, mr, c1.as_mut_ptr());
                        pixel_tile_scalar(&t, nv, c2.as_mut_ptr());
                    }
                    for (x, y) in c1.iter().zip(&c2) {
                        assert!(
                            (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
                            "bf16 pixel tile {nv}x{mr}: {x} vs {y}"
                        );
                    }
                }
            }
        }
    }

    /// The dispatched tile (vdpbf16ps on this CPU when present) agrees with the portable loop
    /// for every tile shape, partial row counts and border taps that read the zero row.
    #[test]
    fn dispatched_tiles_match_portable_loop() {
        for (nv, mr) in [(4, 6), (2, 12), (1, 12)] {
            let nb = nv * LANES;
            let (kc, taps) = (38, [0usize, 6, 92]);
            let a = data(900, 1);
            let b = data(taps.len() * kc * nb, 2);
            let zero = vec![0u16; kc];
            let a_rows: Vec<usize> = (0..mr).map(|r| r * 10).collect();
            let c_rows: Vec<usize> = (0..mr).map(|r| r * (nb + 3)).collect();
            let row_yx: Vec<(isize, isize)> = (0..mr as isize).map(|r| (r % 3 - 1, 0)).collect();
            let tap_yx = [(0isize, 0isize), (1, 0), (0, 1)];
            for rows in [mr, mr - 1] {
                for border in [false, true] {
                    let t = RowTileBf16 {
                        a: &a,
                        a_rows: &a_rows,
                        taps: &taps,
                        kc,
                        b: &b,
                        ldb: nb,
                        c_rows: &c_rows,
                        rows,
                        border: border.then_some(BorderBf16 {
                            h: 1,
                            w: 1,
                            row_yx: &row_yx,
                            tap_yx: &tap_yx,
                            zero: &zero,
                        }),
                    };
                    let (mut c1, mut c2) = (vec![7f32; mr * (nb + 3)], vec![7f32; mr * (nb + 3)]);
                    // SAFETY: every offset above lies inside a, b and c.
                    unsafe {
                        row_tile(&t, nv, c1.as_mut_ptr());
                        row_tile_scalar(&t, nv, c2.as_mut_ptr());
                    }
                    for (x, y) in c1.iter().zip(&c2) {
                        assert!(
                            (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
                            "bf16 tile {nv}x{mr}: {x} vs {y}"
                        );
                    }
                    if border {
                        // Row 2 (y = 1) is outside the 1×1 input on every tap: zeros.
                        assert!(c1[c_rows[2]..c_rows[2] + nb].iter().all(|&v| v == 0.0));
                        assert!(c1[..nb].iter().any(|&v| v != 0.0));
                    }
                }
            }
        }
    }
}
