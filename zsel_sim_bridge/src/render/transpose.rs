//! Copy-out of a block of rendered columns: the renderer fills a small column-major scratch
//! (one column's rows contiguous, so spans are contiguous fills) and this module transposes
//! it into the row-major frame, 4×4 tiles at a time with SSE2 on x86-64 (scalar elsewhere
//! and for ragged edges). Output is the same bytes either way.

use super::SemanticPixel;

/// Columns per block (the scratch holds `BLOCK` columns of `h` rows each).
pub(super) const BLOCK: usize = 8;

/// Writes the block's `bw` columns starting at frame column `c0` into the row-major frame
/// buffers: `rgb` as 3 bytes a pixel from 0x00BBGGRR words, `depth` and `sem` (when the
/// const flags are set) as is. Scratch column `lc` holds rows `lc*h .. lc*h + h`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn copy_out<const DEPTH: bool, const SEM: bool, const AVX2: bool>(
    s_rgb: &[u32],
    s_depth: &[f32],
    s_sem: &[SemanticPixel],
    h: usize,
    w: usize,
    c0: usize,
    bw: usize,
    rgb: &mut [u8],
    depth: &mut [f32],
    sem: &mut [SemanticPixel],
) {
    assert!(s_rgb.len() >= bw * h && c0 + bw <= w && rgb.len() >= w * h * 3);
    assert!(!DEPTH || (s_depth.len() >= bw * h && depth.len() >= w * h));
    assert!(!SEM || (s_sem.len() >= bw * h && sem.len() >= w * h));
    let mut row = 0;
    #[cfg(target_arch = "x86_64")]
    if AVX2 && bw == BLOCK {
        while row + 8 <= h {
            // SAFETY: rows row..row+8 of the BLOCK scratch columns and of frame columns
            // c0..c0+BLOCK are in bounds per the asserts above; AVX2 is only asked for by
            // the AVX2 build of the frame loop.
            unsafe {
                if DEPTH {
                    avx2::tile8_rows(
                        s_depth.as_ptr() as *const u32,
                        h,
                        row,
                        depth.as_mut_ptr().add(row * w + c0) as *mut u32,
                        w,
                    );
                }
                if SEM {
                    avx2::tile8_rows(
                        s_sem.as_ptr() as *const u32,
                        h,
                        row,
                        sem.as_mut_ptr().add(row * w + c0) as *mut u32,
                        w,
                    );
                }
                avx2::rgb8_rows(
                    s_rgb.as_ptr(),
                    h,
                    row,
                    rgb.as_mut_ptr().add((row * w + c0) * 3),
                    w * 3,
                );
            }
            row += 8;
        }
    }
    #[cfg(target_arch = "x86_64")]
    if bw == BLOCK {
        while row + 4 <= h {
            // SAFETY: rows row..row+4 of the BLOCK scratch columns and of frame columns
            // c0..c0+BLOCK are in bounds per the asserts above; SSE2 is part of x86-64.
            unsafe {
                sse2::rgb_rows(
                    s_rgb.as_ptr(),
                    h,
                    row,
                    rgb.as_mut_ptr().add((row * w + c0) * 3),
                    w * 3,
                );
                if DEPTH {
                    sse2::tile_rows(
                        s_depth.as_ptr() as *const u32,
                        h,
                        row,
                        depth.as_mut_ptr().add(row * w + c0) as *mut u32,
                        w,
                    );
                }
                if SEM {
                    sse2::tile_rows(
                        s_sem.as_ptr() as *const u32,
                        h,
                        row,
                        sem.as_mut_ptr().add(row * w + c0) as *mut u32,
                        w,
                    );
                }
            }
            row += 4;
        }
    }
    for row in row..h {
        let dst = row * w + c0;
        let dst_rgb = &mut rgb[dst * 3..(dst + bw) * 3];
        for lc in 0..bw {
            let b = s_rgb[lc * h + row].to_le_bytes();
            dst_rgb[lc * 3..lc * 3 + 3].copy_from_slice(&b[..3]);
        }
        if DEPTH {
            for (lc, v) in depth[dst..dst + bw].iter_mut().enumerate() {
                *v = s_depth[lc * h + row];
            }
        }
        if SEM {
            for (lc, v) in sem[dst..dst + bw].iter_mut().enumerate() {
                *v = s_sem[lc * h + row];
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::BLOCK;
    use std::arch::x86_64::*;

    /// Rows `row..row+8` of the BLOCK scratch columns (column `lc` at `src + lc*h`), as
    /// eight vectors of BLOCK words, one per row.
    ///
    /// # Safety
    /// The CPU must support AVX2; `src` must hold BLOCK columns of `h` words with
    /// `row + 8 <= h`.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn transpose8(src: *const u32, h: usize, row: usize) -> [__m256i; 8] {
        const _: () = assert!(BLOCK == 8);
        // c[k]: column k, rows 0..3 in the low lane and 4..7 in the high lane.
        let c: [__m256i; 8] =
            std::array::from_fn(|k| _mm256_loadu_si256(src.add(k * h + row) as *const __m256i));
        // Pairs of columns interleaved: rows (0,1 | 4,5) and (2,3 | 6,7).
        let lo = |a: usize| _mm256_unpacklo_epi32(c[a], c[a + 1]);
        let hi = |a: usize| _mm256_unpackhi_epi32(c[a], c[a + 1]);
        let (t0, t1, t2, t3) = (lo(0), hi(0), lo(2), hi(2));
        let (t4, t5, t6, t7) = (lo(4), hi(4), lo(6), hi(6));
        // Four columns of one row: u0 = row 0 | row 4, u1 = 1 | 5, u2 = 2 | 6, u3 = 3 | 7.
        let u = [
            _mm256_unpacklo_epi64(t0, t2),
            _mm256_unpackhi_epi64(t0, t2),
            _mm256_unpacklo_epi64(t1, t3),
            _mm256_unpackhi_epi64(t1, t3),
        ];
        let v = [
            _mm256_unpacklo_epi64(t4, t6),
            _mm256_unpackhi_epi64(t4, t6),
            _mm256_unpacklo_epi64(t5, t7),
            _mm256_unpackhi_epi64(t5, t7),
        ];
        std::array::from_fn(|k| {
            if k < 4 {
                _mm256_permute2x128_si256::<0x20>(u[k], v[k])
            } else {
                _mm256_permute2x128_si256::<0x31>(u[k - 4], v[k - 4])
            }
        })
    }

    /// Transposes rows `row..row+8` of the BLOCK scratch columns into 8 destination rows of
    /// BLOCK words, `dst_stride` words apart.
    ///
    /// # Safety
    /// As [`transpose8`]; `dst` must be writable for 8 rows of BLOCK words at `dst_stride`.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub unsafe fn tile8_rows(
        src: *const u32,
        h: usize,
        row: usize,
        dst: *mut u32,
        dst_stride: usize,
    ) {
        for (k, r) in transpose8(src, h, row).iter().enumerate() {
            _mm256_storeu_si256(dst.add(k * dst_stride) as *mut __m256i, *r);
        }
    }

    /// Transposes rows `row..row+8` of the BLOCK scratch columns of packed 0x00BBGGRR words
    /// into 8 rows of `3*BLOCK` RGB bytes at `dst`, `dst_stride` bytes apart; writes nothing
    /// outside them.
    ///
    /// # Safety
    /// As [`transpose8`]; `dst` must be writable for 8 rows of `3*BLOCK` bytes at
    /// `dst_stride`.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub unsafe fn rgb8_rows(
        src: *const u32,
        h: usize,
        row: usize,
        dst: *mut u8,
        dst_stride: usize,
    ) {
        // Per 128-bit half: the 3 colour bytes of its 4 pixels to the front (12 bytes).
        let compact = _mm256_setr_epi8(
            0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1, 0, 1, 2, 4, 5, 6, 8, 9, 10, 12,
            13, 14, -1, -1, -1, -1,
        );
        // The two 12-byte halves next to each other (24 bytes).
        let join = _mm256_setr_epi32(0, 1, 2, 4, 5, 6, 7, 7);
        for (k, r) in transpose8(src, h, row).iter().enumerate() {
            let packed = _mm256_permutevar8x32_epi32(_mm256_shuffle_epi8(*r, compact), join);
            let d = dst.add(k * dst_stride);
            _mm_storeu_si128(d as *mut __m128i, _mm256_castsi256_si128(packed));
            _mm_storel_epi64(
                d.add(16) as *mut __m128i,
                _mm256_extracti128_si256::<1>(packed),
            );
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod sse2 {
    use super::BLOCK;
    use std::arch::x86_64::*;

    /// Rows `row..row+4` of scratch columns `half*4 .. half*4+4` (column `lc` at
    /// `src + lc*h`), as four vectors of 4 words, one per row.
    ///
    /// # Safety
    /// `src` must hold BLOCK columns of `h` words with `row + 4 <= h`.
    #[inline(always)]
    unsafe fn tile(src: *const u32, h: usize, row: usize, half: usize) -> [__m128i; 4] {
        let col = |k: usize| _mm_loadu_si128(src.add((half * 4 + k) * h + row) as *const __m128i);
        let (a, b, c, d) = (col(0), col(1), col(2), col(3));
        let t0 = _mm_unpacklo_epi32(a, b);
        let t1 = _mm_unpacklo_epi32(c, d);
        let t2 = _mm_unpackhi_epi32(a, b);
        let t3 = _mm_unpackhi_epi32(c, d);
        [
            _mm_unpacklo_epi64(t0, t1),
            _mm_unpackhi_epi64(t0, t1),
            _mm_unpacklo_epi64(t2, t3),
            _mm_unpackhi_epi64(t2, t3),
        ]
    }

    /// Transposes rows `row..row+4` of the BLOCK scratch columns into 4 destination rows of
    /// BLOCK words, `dst_stride` words apart.
    ///
    /// # Safety
    /// As [`tile`]; `dst` must be writable for 4 rows of BLOCK words at stride `dst_stride`.
    #[inline(always)]
    pub unsafe fn tile_rows(
        src: *const u32,
        h: usize,
        row: usize,
        dst: *mut u32,
        dst_stride: usize,
    ) {
        for half in 0..BLOCK / 4 {
            for (k, r) in tile(src, h, row, half).iter().enumerate() {
                _mm_storeu_si128(dst.add(k * dst_stride + half * 4) as *mut __m128i, *r);
            }
        }
    }

    /// Four 0x00BBGGRR words → their 12 RGB bytes in the low 12 bytes of the result.
    #[inline(always)]
    unsafe fn pack12(p: __m128i) -> __m128i {
        // Per 64-bit lane: p_even | p_odd << 24 (6 bytes).
        let lo24 = _mm_set1_epi64x(0x00FF_FFFF);
        let hi24 = _mm_set1_epi64x(0xFFFF_FF00_0000);
        let six = _mm_or_si128(
            _mm_and_si128(p, lo24),
            _mm_and_si128(_mm_srli_epi64(p, 8), hi24),
        );
        // Close the 2-byte gap between the lanes.
        let m0 = _mm_set_epi64x(0, 0xFFFF_FFFF_FFFF);
        let m1 = _mm_set_epi64x(0xFFFF_FFFF, 0xFFFF_0000_0000_0000u64 as i64);
        _mm_or_si128(
            _mm_and_si128(six, m0),
            _mm_and_si128(_mm_srli_si128(six, 2), m1),
        )
    }

    /// Transposes rows `row..row+4` of the BLOCK scratch columns of packed RGB words into 4
    /// rows of `3*BLOCK` bytes at `dst`, `dst_stride` bytes apart; writes nothing outside them.
    ///
    /// # Safety
    /// As [`tile`]; `dst` must be writable for 4 rows of `3*BLOCK` bytes at `dst_stride`.
    #[inline(always)]
    pub unsafe fn rgb_rows(src: *const u32, h: usize, row: usize, dst: *mut u8, dst_stride: usize) {
        const _: () = assert!(BLOCK == 8);
        let left = tile(src, h, row, 0);
        let right = tile(src, h, row, 1);
        for k in 0..4 {
            let d = dst.add(k * dst_stride);
            // 16 bytes of which the last 4 are overwritten by the right half just after.
            _mm_storeu_si128(d as *mut __m128i, pack12(left[k]));
            let r = pack12(right[k]);
            _mm_storel_epi64(d.add(12) as *mut __m128i, r);
            let tail = _mm_cvtsi128_si32(_mm_srli_si128(r, 8));
            (d.add(20) as *mut i32).write_unaligned(tail);
        }
    }
}
