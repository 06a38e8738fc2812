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
pub(super) fn copy_out<const DEPTH: bool, const SEM: bool>(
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
    if bw == BLOCK {
        while row + 4 <= h {
            // SAFETY: rows row..row+4 of the BLOCK scratch columns and of frame columns
            // c0..c0+BLOCK are in bounds per the asserts above; SSE2 is part of x86-64.
            unsafe {
                let mut tile = [0u32; 4 * BLOCK];
                sse2::tile_rows(s_rgb.as_ptr(), h, row, tile.as_mut_ptr(), BLOCK);
                for k in 0..4 {
                    let dst = ((row + k) * w + c0) * 3;
                    pack_rgb8(
                        &tile[k * BLOCK..(k + 1) * BLOCK],
                        &mut rgb[dst..dst + 3 * BLOCK],
                    );
                }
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

/// Packs eight 0x00BBGGRR words into 24 RGB bytes with three 8-byte stores.
#[inline(always)]
fn pack_rgb8(px: &[u32], out: &mut [u8]) {
    let p: [u64; 8] = std::array::from_fn(|i| px[i] as u64 & 0x00FF_FFFF);
    let w0 = p[0] | p[1] << 24 | p[2] << 48;
    let w1 = p[2] >> 16 | p[3] << 8 | p[4] << 32 | p[5] << 56;
    let w2 = p[5] >> 8 | p[6] << 16 | p[7] << 40;
    out[0..8].copy_from_slice(&w0.to_le_bytes());
    out[8..16].copy_from_slice(&w1.to_le_bytes());
    out[16..24].copy_from_slice(&w2.to_le_bytes());
}

#[cfg(target_arch = "x86_64")]
mod sse2 {
    use super::BLOCK;
    use std::arch::x86_64::*;

    /// Transposes rows `row..row+4` of the BLOCK scratch columns (column `lc` at
    /// `src + lc*h`) into 4 destination rows of BLOCK words, `dst_stride` words apart.
    ///
    /// # Safety
    /// `src` must hold BLOCK columns of `h` words with `row + 4 <= h`; `dst` must be
    /// writable for 4 rows of BLOCK words at stride `dst_stride`.
    #[inline(always)]
    pub unsafe fn tile_rows(
        src: *const u32,
        h: usize,
        row: usize,
        dst: *mut u32,
        dst_stride: usize,
    ) {
        for half in 0..BLOCK / 4 {
            let col =
                |k: usize| _mm_loadu_si128(src.add((half * 4 + k) * h + row) as *const __m128i);
            let (a, b, c, d) = (col(0), col(1), col(2), col(3));
            let t0 = _mm_unpacklo_epi32(a, b);
            let t1 = _mm_unpacklo_epi32(c, d);
            let t2 = _mm_unpackhi_epi32(a, b);
            let t3 = _mm_unpackhi_epi32(c, d);
            let rows = [
                _mm_unpacklo_epi64(t0, t1),
                _mm_unpackhi_epi64(t0, t1),
                _mm_unpacklo_epi64(t2, t3),
                _mm_unpackhi_epi64(t2, t3),
            ];
            for (k, r) in rows.iter().enumerate() {
                _mm_storeu_si128(dst.add(k * dst_stride + half * 4) as *mut __m128i, *r);
            }
        }
    }
}
