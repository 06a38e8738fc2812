//! Register-blocked f32 GEMM tiles, the single compute core behind every convolution here.
//!
//! Two tile shapes cover forward, input-gradient and weight-gradient convolutions without an
//! im2col buffer: rows are addressed through per-row offsets into a (padded, channels-last)
//! source, so a convolution tap is just an extra offset. AVX-512 when the CPU has it, else
//! AVX2 with FMA (most cloud x86 CPUs without AVX-512: the tile is swept in bands of rows that
//! fit its 16 registers), else a portable scalar loop (same results up to summation order).

/// Lanes of one SIMD vector; column blocks are multiples of this.
pub const LANES: usize = 16;

/// One output tile of a "rows × taps × channels" GEMM:
/// `C[r, j] (+)= Σ_t Σ_i A[a_rows[r] + taps[t] + i] · B[(t·kc + i)·ldb + j]` for `r < rows`,
/// `j < 16·nv`. `a_rows`/`c_rows` have `mr` entries (unused rows may repeat a valid offset).
#[derive(Clone, Copy)]
pub struct RowTile<'a> {
    pub a: &'a [f32],
    pub a_rows: &'a [usize],
    pub taps: &'a [usize],
    pub kc: usize,
    pub b: &'a [f32],
    pub ldb: usize,
    pub c_rows: &'a [usize],
    pub rows: usize,
    pub accumulate: bool,
    /// For convolutions reading an unpadded input: taps that fall outside it read `zero`.
    pub border: Option<Border<'a>>,
}

/// Where the taps of a tile's rows leave the `h × w` input (implicit zero padding): tap `t` of
/// row `r` is inside when `row_yx[r] + tap_yx[t]` is in range; outside it reads `zero`
/// (at least `kc` zeros) instead of `a[a_rows[r] + taps[t] ..]` (offsets then wrap).
#[derive(Clone, Copy)]
pub struct Border<'a> {
    pub h: usize,
    pub w: usize,
    pub row_yx: &'a [(isize, isize)],
    pub tap_yx: &'a [(isize, isize)],
    pub zero: &'a [f32],
}

impl Border<'_> {
    /// Whether tap `t` of row `r` reads real input.
    #[inline(always)]
    pub fn inside(&self, r: usize, t: usize) -> bool {
        let (y, x) = self.row_yx[r];
        let (dy, dx) = self.tap_yx[t];
        ((y + dy) as usize) < self.h && ((x + dx) as usize) < self.w
    }
}

impl RowTile<'_> {
    /// Start of the `kc` A values of row `r`, tap `t` (offset `off = taps[t]`).
    #[inline(always)]
    fn a_ptr(&self, r: usize, t: usize, off: usize) -> *const f32 {
        match &self.border {
            Some(b) if !b.inside(r, t) => b.zero.as_ptr(),
            _ => self
                .a
                .as_ptr()
                .wrapping_add(self.a_rows[r].wrapping_add(off)),
        }
    }
}

/// One output tile of a GEMM reducing over pixels (weight gradients):
/// `C[r·ldc + j] (+)= Σ_k A[k_base[k] + a_off + r] · B[k·ldb + j]` for `r < rows`, `j < 16·nv`.
/// `A` must have `mr` readable floats past every `k_base[k] + a_off` (callers keep slack).
#[derive(Clone, Copy)]
pub struct PixelTile<'a> {
    pub a: &'a [f32],
    pub k_base: &'a [usize],
    pub a_off: usize,
    pub b: &'a [f32],
    pub ldb: usize,
    pub ldc: usize,
    pub rows: usize,
    pub accumulate: bool,
}

/// Whether the AVX-512 code paths run: the CPU has AVX-512F and `ZSEL_KERNELS_NO_AVX512` is
/// unset (set it to test or use the portable paths). Checked once.
pub fn has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static HAS: OnceLock<bool> = OnceLock::new();
        *HAS.get_or_init(|| {
            is_x86_feature_detected!("avx512f")
                && std::env::var_os("ZSEL_KERNELS_NO_AVX512").is_none()
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the AVX2 code paths run where AVX-512 does not: the CPU has AVX2 and FMA and
/// `ZSEL_KERNELS_NO_AVX2` is unset. Checked once.
pub fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static HAS: OnceLock<bool> = OnceLock::new();
        *HAS.get_or_init(|| {
            is_x86_feature_detected!("avx2")
                && is_x86_feature_detected!("fma")
                && std::env::var_os("ZSEL_KERNELS_NO_AVX2").is_none()
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Row-tile height for a column block of `nv` vectors (keeps ≤ 24 accumulators in registers).
pub fn row_tile_height(nv: usize) -> usize {
    match nv {
        4 => 6,
        2 => 12,
        _ => 12,
    }
}

/// Pixel-tile height (rows of consecutive channels) for a column block of `nv` vectors.
pub fn pixel_tile_height(nv: usize) -> usize {
    row_tile_height(nv)
}

/// Runs one [`RowTile`] writing into `c` (column block of `nv` vectors starting at `c[0]`).
///
/// # Safety
/// Every offset the tile describes must lie inside `a`, `b` and `c`; `c` may be shared between
/// threads only for disjoint tiles.
pub unsafe fn row_tile(t: &RowTile<'_>, nv: usize, c: *mut f32) {
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the CPU supports AVX-512F (checked above); bounds are the caller's contract.
        unsafe {
            match (nv, t.a_rows.len()) {
                (4, 6) => return avx512::row_tile::<6, 4>(t, c),
                (2, 12) => return avx512::row_tile::<12, 2>(t, c),
                (1, 12) => return avx512::row_tile::<12, 1>(t, c),
                _ => {}
            }
        }
    }
    #[cfg(target_arch = "x86_64")]
    if has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above); bounds are the caller's contract.
        unsafe {
            match nv {
                4 => return avx2::row_tile::<1, 4>(t, c),
                2 => return avx2::row_tile::<3, 2>(t, c),
                1 => return avx2::row_tile::<6, 1>(t, c),
                _ => {}
            }
        }
    }
    // SAFETY: forwarded contract.
    unsafe { row_tile_scalar(t, nv, c) }
}

/// Runs one [`PixelTile`] writing into `c` (tile origin).
///
/// # Safety
/// As for [`row_tile`].
pub unsafe fn pixel_tile(t: &PixelTile<'_>, nv: usize, mr: usize, c: *mut f32) {
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the CPU supports AVX-512F; bounds are the caller's contract.
        unsafe {
            match (nv, mr) {
                (4, 6) => return avx512::pixel_tile::<6, 4>(t, c),
                (2, 12) => return avx512::pixel_tile::<12, 2>(t, c),
                (1, 12) => return avx512::pixel_tile::<12, 1>(t, c),
                _ => {}
            }
        }
    }
    #[cfg(target_arch = "x86_64")]
    if has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA; bounds are the caller's contract.
        unsafe {
            match nv {
                4 => return avx2::pixel_tile::<1, 4>(t, mr, c),
                2 => return avx2::pixel_tile::<3, 2>(t, mr, c),
                1 => return avx2::pixel_tile::<6, 1>(t, mr, c),
                _ => {}
            }
        }
    }
    // SAFETY: forwarded contract.
    unsafe { pixel_tile_scalar(t, nv, c) }
}

unsafe fn row_tile_scalar(t: &RowTile<'_>, nv: usize, c: *mut f32) {
    let nb = nv * LANES;
    let mut acc = vec![0f32; nb];
    for r in 0..t.rows {
        acc.iter_mut().for_each(|v| *v = 0.0);
        for (ti, &off) in t.taps.iter().enumerate() {
            // SAFETY: a_ptr points at kc readable floats (caller's contract).
            let arow = unsafe { std::slice::from_raw_parts(t.a_ptr(r, ti, off), t.kc) };
            for (i, &av) in arow.iter().enumerate() {
                let brow = &t.b[(ti * t.kc + i) * t.ldb..(ti * t.kc + i) * t.ldb + nb];
                for (s, &bv) in acc.iter_mut().zip(brow) {
                    *s += av * bv;
                }
            }
        }
        for (j, &s) in acc.iter().enumerate() {
            // SAFETY: caller guarantees the tile lies inside `c`.
            unsafe {
                let p = c.add(t.c_rows[r] + j);
                *p = if t.accumulate { *p + s } else { s };
            }
        }
    }
}

unsafe fn pixel_tile_scalar(t: &PixelTile<'_>, nv: usize, c: *mut f32) {
    let nb = nv * LANES;
    let mut acc = vec![0f32; nb];
    for r in 0..t.rows {
        acc.iter_mut().for_each(|v| *v = 0.0);
        for (k, &kb) in t.k_base.iter().enumerate() {
            let av = t.a[kb + t.a_off + r];
            let brow = &t.b[k * t.ldb..k * t.ldb + nb];
            for (s, &bv) in acc.iter_mut().zip(brow) {
                *s += av * bv;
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
    use super::{PixelTile, RowTile, LANES};
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx512f")]
    pub unsafe fn row_tile<const MR: usize, const NV: usize>(t: &RowTile<'_>, c: *mut f32) {
        let mut acc = [[_mm512_setzero_ps(); NV]; MR];
        let a = t.a.as_ptr();
        let b = t.b.as_ptr();
        let kc = t.kc;
        for (ti, &off) in t.taps.iter().enumerate() {
            let mut ap = [a; MR];
            for r in 0..MR {
                // Inside `a` (or the zero row) by the caller's contract.
                ap[r] = t.a_ptr(r, ti, off);
            }
            let mut bp = b.wrapping_add(ti * kc * t.ldb);
            for i in 0..kc {
                let mut bv = [_mm512_setzero_ps(); NV];
                for v in 0..NV {
                    // SAFETY: 16 floats at bp + 16v are inside `b`.
                    bv[v] = unsafe { _mm512_loadu_ps(bp.add(v * LANES)) };
                }
                for r in 0..MR {
                    // SAFETY: ap[r] + i is inside `a`.
                    let av = _mm512_set1_ps(unsafe { *ap[r].add(i) });
                    for v in 0..NV {
                        acc[r][v] = _mm512_fmadd_ps(av, bv[v], acc[r][v]);
                    }
                }
                bp = bp.wrapping_add(t.ldb);
            }
        }
        for r in 0..MR {
            if r < t.rows {
                for v in 0..NV {
                    // SAFETY: the tile's outputs lie inside `c`.
                    unsafe {
                        let p = c.add(t.c_rows[r] + v * LANES);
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

    #[target_feature(enable = "avx512f")]
    pub unsafe fn pixel_tile<const MR: usize, const NV: usize>(t: &PixelTile<'_>, c: *mut f32) {
        let mut acc = [[_mm512_setzero_ps(); NV]; MR];
        // SAFETY: a_off is inside `a` by the caller's contract.
        let a = unsafe { t.a.as_ptr().add(t.a_off) };
        let mut bp = t.b.as_ptr();
        for &kb in t.k_base {
            let mut bv = [_mm512_setzero_ps(); NV];
            for v in 0..NV {
                // SAFETY: B row k lies inside `b`.
                bv[v] = unsafe { _mm512_loadu_ps(bp.add(v * LANES)) };
            }
            // SAFETY: MR floats past kb + a_off are readable (caller keeps slack).
            let ap = unsafe { a.add(kb) };
            for r in 0..MR {
                // SAFETY: see above.
                let av = _mm512_set1_ps(unsafe { *ap.add(r) });
                for v in 0..NV {
                    acc[r][v] = _mm512_fmadd_ps(av, bv[v], acc[r][v]);
                }
            }
            bp = bp.wrapping_add(t.ldb);
        }
        for r in 0..MR {
            if r < t.rows {
                for v in 0..NV {
                    // SAFETY: the tile's outputs lie inside `c`.
                    unsafe {
                        let p = c.add(r * t.ldc + v * LANES);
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
}

#[cfg(target_arch = "x86_64")]
// Indexed loops over the register-block arrays are the point here (they unroll into registers).
#[allow(clippy::needless_range_loop)]
mod avx2 {
    use super::{PixelTile, RowTile, LANES};
    use std::arch::x86_64::*;

    /// Lanes of one AVX2 vector: a 16-lane column vector of the tile is two of them.
    const HALF: usize = LANES / 2;

    /// A [`RowTile`] of `NV` 16-lane column vectors, swept in bands of `R` rows (R · 2NV ≤ 12
    /// accumulators, leaving registers for B), each band re-reading the tile's B rows.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn row_tile<const R: usize, const NV: usize>(t: &RowTile<'_>, c: *mut f32) {
        let b = t.b.as_ptr();
        let kc = t.kc;
        let mut r0 = 0;
        while r0 < t.rows {
            let mut acc = [[[_mm256_setzero_ps(); 2]; NV]; R];
            for (ti, &off) in t.taps.iter().enumerate() {
                let mut ap = [t.a.as_ptr(); R];
                for r in 0..R {
                    // Rows past the tile's repeat a valid offset (RowTile's contract); rows past
                    // `a_rows` read row r0's, and are never stored.
                    let row = if r0 + r < t.a_rows.len() { r0 + r } else { r0 };
                    ap[r] = t.a_ptr(row, ti, off);
                }
                let mut bp = b.wrapping_add(ti * kc * t.ldb);
                for i in 0..kc {
                    // SAFETY: 16·NV floats at bp are inside `b`.
                    let bv = unsafe { load_b::<NV>(bp) };
                    for r in 0..R {
                        // SAFETY: ap[r] + i is inside `a` (or the zero row).
                        fma_row(&mut acc[r], unsafe { *ap[r].add(i) }, &bv);
                    }
                    bp = bp.wrapping_add(t.ldb);
                }
            }
            for r in 0..R {
                if r0 + r < t.rows {
                    // SAFETY: the tile's outputs lie inside `c`.
                    unsafe { store(c.add(t.c_rows[r0 + r]), &acc[r], t.accumulate) };
                }
            }
            r0 += R;
        }
    }

    /// A [`PixelTile`] of `mr` rows and `NV` column vectors, in bands of `R` rows.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn pixel_tile<const R: usize, const NV: usize>(
        t: &PixelTile<'_>,
        mr: usize,
        c: *mut f32,
    ) {
        // SAFETY: a_off is inside `a` by the caller's contract.
        let a = unsafe { t.a.as_ptr().add(t.a_off) };
        let mut r0 = 0;
        while r0 < t.rows {
            let mut acc = [[[_mm256_setzero_ps(); 2]; NV]; R];
            let mut bp = t.b.as_ptr();
            for &kb in t.k_base {
                // SAFETY: B row k lies inside `b`.
                let bv = unsafe { load_b::<NV>(bp) };
                // SAFETY: `mr` floats past kb + a_off are readable (caller keeps slack); rows
                // of the band past `mr` read row r0 again and are never stored.
                let ap = unsafe { a.add(kb) };
                for r in 0..R {
                    let row = if r0 + r < mr { r0 + r } else { r0 };
                    // SAFETY: see above.
                    fma_row(&mut acc[r], unsafe { *ap.add(row) }, &bv);
                }
                bp = bp.wrapping_add(t.ldb);
            }
            for r in 0..R {
                if r0 + r < t.rows {
                    // SAFETY: the tile's outputs lie inside `c`.
                    unsafe { store(c.add((r0 + r) * t.ldc), &acc[r], t.accumulate) };
                }
            }
            r0 += R;
        }
    }

    /// One B row of the tile: `NV` 16-lane vectors from `bp`.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn load_b<const NV: usize>(bp: *const f32) -> [[__m256; 2]; NV] {
        let mut bv = [[_mm256_setzero_ps(); 2]; NV];
        for v in 0..NV {
            for h in 0..2 {
                // SAFETY: the caller's B row holds 16·NV floats.
                bv[v][h] = unsafe { _mm256_loadu_ps(bp.add(v * LANES + h * HALF)) };
            }
        }
        bv
    }

    /// `acc += a · bv` for one row of the band.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn fma_row<const NV: usize>(acc: &mut [[__m256; 2]; NV], a: f32, bv: &[[__m256; 2]; NV]) {
        let av = _mm256_set1_ps(a);
        for v in 0..NV {
            for h in 0..2 {
                acc[v][h] = _mm256_fmadd_ps(av, bv[v][h], acc[v][h]);
            }
        }
    }

    /// Writes (or adds) one row's accumulators at `p`.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn store<const NV: usize>(p: *mut f32, acc: &[[__m256; 2]; NV], accumulate: bool) {
        for v in 0..NV {
            for h in 0..2 {
                // SAFETY: the caller's row lies inside `c`.
                unsafe {
                    let q = p.add(v * LANES + h * HALF);
                    let s = if accumulate {
                        _mm256_add_ps(_mm256_loadu_ps(q), acc[v][h])
                    } else {
                        acc[v][h]
                    };
                    _mm256_storeu_ps(q, s);
                }
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Deterministic values in [−0.5, 0.5) for the crate's unit tests.
    pub(crate) fn data(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                ((i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) >> 20) as f32 / 4096.0
                    - 0.5
            })
            .collect()
    }

    /// With a `Border`, taps outside the input read the zero row: the dispatched tile and the
    /// portable loop both equal a tile whose A rows are zero-padded explicitly.
    #[test]
    fn border_taps_read_zeros() {
        let (h, w, kc) = (3usize, 4usize, 19usize);
        let a = data(h * w * kc, 5);
        let zero = vec![0f32; kc];
        // 3×3 taps around 12 output pixels of the 3×4 input (padding 1).
        let tap_yx: Vec<(isize, isize)> = (0..9).map(|t| (t / 3, t % 3)).collect();
        let taps: Vec<usize> = (0..9).map(|t| ((t / 3) * w + t % 3) * kc).collect();
        let row_yx: Vec<(isize, isize)> = (0..12).map(|r| (r / 4 - 1, r % 4 - 1)).collect();
        let a_rows: Vec<usize> = row_yx
            .iter()
            .map(|&(y, x)| ((y * w as isize + x) * kc as isize) as usize)
            .collect();
        // The same rows and taps on an explicitly padded (h+2)×(w+2) copy.
        let (hp, wp) = (h + 2, w + 2);
        let mut ap = vec![0f32; hp * wp * kc];
        for y in 0..h {
            for x in 0..w {
                let (s, d) = ((y * w + x) * kc, ((y + 1) * wp + x + 1) * kc);
                ap[d..d + kc].copy_from_slice(&a[s..s + kc]);
            }
        }
        let taps_p: Vec<usize> = (0..9).map(|t| ((t / 3) * wp + t % 3) * kc).collect();
        let a_rows_p: Vec<usize> = (0..12).map(|r| ((r / 4) * wp + r % 4) * kc).collect();
        for nv in [1usize, 2] {
            let nb = nv * LANES;
            let mr = 12;
            let b = data(9 * kc * nb, 6);
            let c_rows: Vec<usize> = (0..mr).map(|r| r * nb).collect();
            let implicit = RowTile {
                a: &a,
                a_rows: &a_rows,
                taps: &taps,
                kc,
                b: &b,
                ldb: nb,
                c_rows: &c_rows,
                rows: mr,
                accumulate: false,
                border: Some(Border {
                    h,
                    w,
                    row_yx: &row_yx,
                    tap_yx: &tap_yx,
                    zero: &zero,
                }),
            };
            let explicit = RowTile {
                a: &ap,
                a_rows: &a_rows_p,
                taps: &taps_p,
                border: None,
                ..implicit
            };
            let (mut c1, mut c2, mut c3) = (
                vec![0f32; mr * nb],
                vec![0f32; mr * nb],
                vec![0f32; mr * nb],
            );
            // SAFETY: every in-range tap lies inside `a`, the others read `zero`.
            unsafe {
                row_tile(&implicit, nv, c1.as_mut_ptr());
                row_tile_scalar(&implicit, nv, c2.as_mut_ptr());
                row_tile_scalar(&explicit, nv, c3.as_mut_ptr());
            }
            for ((x, y), z) in c1.iter().zip(&c2).zip(&c3) {
                assert!((x - z).abs() <= 1e-4 * (1.0 + z.abs()), "{x} vs {z}");
                assert!((y - z).abs() <= 1e-5 * (1.0 + z.abs()), "{y} vs {z}");
            }
        }
    }

    type RowFn = unsafe fn(&RowTile<'_>, usize, *mut f32);
    type PixelFn = unsafe fn(&PixelTile<'_>, usize, usize, *mut f32);

    /// The dispatching tiles (AVX-512 or AVX2 on this CPU when present) agree with the
    /// portable loops, for every tile shape, partial row counts and accumulation.
    #[test]
    fn dispatched_tiles_match_portable_loops() {
        tiles_match_portable_loops(row_tile, pixel_tile);
    }

    /// The AVX2 tiles agree with the portable loops too, also on a CPU that dispatches to
    /// AVX-512 (where the test above never reaches them).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_tiles_match_portable_loops() {
        if !has_avx2_fma() {
            return;
        }
        unsafe fn row(t: &RowTile<'_>, nv: usize, c: *mut f32) {
            // SAFETY: the CPU has AVX2 and FMA (checked by the caller); bounds are the test's.
            unsafe {
                match nv {
                    4 => avx2::row_tile::<1, 4>(t, c),
                    2 => avx2::row_tile::<3, 2>(t, c),
                    _ => avx2::row_tile::<6, 1>(t, c),
                }
            }
        }
        unsafe fn pixel(t: &PixelTile<'_>, nv: usize, mr: usize, c: *mut f32) {
            // SAFETY: as above.
            unsafe {
                match nv {
                    4 => avx2::pixel_tile::<1, 4>(t, mr, c),
                    2 => avx2::pixel_tile::<3, 2>(t, mr, c),
                    _ => avx2::pixel_tile::<6, 1>(t, mr, c),
                }
            }
        }
        tiles_match_portable_loops(row, pixel);
    }

    fn tiles_match_portable_loops(row_tile: RowFn, pixel_tile: PixelFn) {
        for (nv, mr) in [(4, 6), (2, 12), (1, 12)] {
            let nb = nv * LANES;
            let (kc, taps) = (37, [0usize, 5, 91]);
            let a = data(500, 1);
            let b = data(taps.len() * kc * nb, 2);
            let a_rows: Vec<usize> = (0..mr).map(|r| r * 9).collect();
            let c_rows: Vec<usize> = (0..mr).map(|r| r * (nb + 3)).collect();
            for rows in [mr, mr - 1] {
                for accumulate in [false, true] {
                    let t = RowTile {
                        a: &a,
                        a_rows: &a_rows,
                        taps: &taps,
                        kc,
                        b: &b,
                        ldb: nb,
                        c_rows: &c_rows,
                        rows,
                        accumulate,
                        border: None,
                    };
                    let (mut c1, mut c2) = (data(mr * (nb + 3), 3), data(mr * (nb + 3), 3));
                    // SAFETY: every offset above lies inside a, b and c.
                    unsafe {
                        row_tile(&t, nv, c1.as_mut_ptr());
                        row_tile_scalar(&t, nv, c2.as_mut_ptr());
                    }
                    for (x, y) in c1.iter().zip(&c2) {
                        assert!(
                            (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
                            "row tile {nv}x{mr}: {x} vs {y}"
                        );
                    }
                    let k_base: Vec<usize> = (0..50).map(|k| k * 7).collect();
                    let pt = PixelTile {
                        a: &a,
                        k_base: &k_base,
                        a_off: 3,
                        b: &b,
                        ldb: nb,
                        ldc: nb + 3,
                        rows,
                        accumulate,
                    };
                    let (mut c1, mut c2) = (data(mr * (nb + 3), 4), data(mr * (nb + 3), 4));
                    // SAFETY: as above (a has slack past the last k_base + a_off + mr).
                    unsafe {
                        pixel_tile(&pt, nv, mr, c1.as_mut_ptr());
                        pixel_tile_scalar(&pt, nv, c2.as_mut_ptr());
                    }
                    for (x, y) in c1.iter().zip(&c2) {
                        assert!(
                            (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
                            "pixel tile {nv}x{mr}: {x} vs {y}"
                        );
                    }
                }
            }
        }
    }
}
