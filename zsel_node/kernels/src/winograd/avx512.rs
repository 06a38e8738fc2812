//! The tile transforms of `tile` on 16-channel AVX-512 vectors held in registers, loading
//! straight from the source rows and storing straight into the transformed rows (masked for a
//! last block of fewer than 16 channels). Winograd runs only on AVX-512 CPUs, so these are the
//! transforms in use; `tile` is their reference (tests below).

use std::arch::x86_64::*;

/// Mask of the first `nc` lanes (all 16 from 16 on).
#[inline(always)]
fn mask(nc: usize) -> __mmask16 {
    if nc >= 16 {
        0xffff
    } else {
        ((1u32 << nc) - 1) as __mmask16
    }
}

/// `Bᵀ d B` of the 4×4 tile whose element k has its `c` channels at `src[k]`, element ξ stored
/// at `dst + ξ·stride`, 16 channels at a time.
///
/// # Safety
/// AVX-512F; `c` floats at every `src[k]` readable, at every `dst + ξ·stride` writable.
#[target_feature(enable = "avx512f")]
pub unsafe fn input_tile(src: &[*const f32; 16], c: usize, dst: *mut f32, stride: usize) {
    for c0 in (0..c).step_by(16) {
        // SAFETY: the caller's contract, for channels c0 .. c0 + 16 (masked to c).
        let mut s = [std::ptr::null::<f32>(); 16];
        for (si, p) in s.iter_mut().zip(src) {
            *si = p.wrapping_add(c0);
        }
        unsafe { input_block(&s, mask(c - c0), dst.add(c0), stride) };
    }
}

#[inline(always)]
unsafe fn input_block(src: &[*const f32; 16], k: __mmask16, dst: *mut f32, stride: usize) {
    // SAFETY: the caller's contract.
    unsafe {
        let mut d = [_mm512_setzero_ps(); 16];
        for i in 0..16 {
            d[i] = _mm512_maskz_loadu_ps(k, src[i]);
        }
        let mut t = [_mm512_setzero_ps(); 16];
        for j in 0..4 {
            t[j] = _mm512_sub_ps(d[j], d[8 + j]);
            t[4 + j] = _mm512_add_ps(d[4 + j], d[8 + j]);
            t[8 + j] = _mm512_sub_ps(d[8 + j], d[4 + j]);
            t[12 + j] = _mm512_sub_ps(d[4 + j], d[12 + j]);
        }
        for i in 0..4 {
            let r = 4 * i;
            let v = [
                _mm512_sub_ps(t[r], t[r + 2]),
                _mm512_add_ps(t[r + 1], t[r + 2]),
                _mm512_sub_ps(t[r + 2], t[r + 1]),
                _mm512_sub_ps(t[r + 1], t[r + 3]),
            ];
            for (j, vj) in v.iter().enumerate() {
                _mm512_mask_storeu_ps(dst.add((r + j) * stride), k, *vj);
            }
        }
    }
}

/// `Aᵀ m A` of the product tile whose element ξ has its `c` channels at `src + ξ·stride`;
/// output element k is stored at `dst[k]` unless that is null (outside the map).
///
/// # Safety
/// AVX-512F; `c` floats at every source element readable, at every non-null `dst[k]` writable.
#[target_feature(enable = "avx512f")]
pub unsafe fn output_tile(src: *const f32, stride: usize, c: usize, dst: &[*mut f32; 4]) {
    for c0 in (0..c).step_by(16) {
        let mut d = [std::ptr::null_mut::<f32>(); 4];
        for (di, p) in d.iter_mut().zip(dst) {
            *di = if p.is_null() { *p } else { p.wrapping_add(c0) };
        }
        // SAFETY: the caller's contract, for channels c0 .. c0 + 16 (masked to c).
        unsafe { output_block(src.add(c0), stride, mask(c - c0), &d) };
    }
}

#[inline(always)]
unsafe fn output_block(src: *const f32, stride: usize, k: __mmask16, dst: &[*mut f32; 4]) {
    // SAFETY: the caller's contract.
    unsafe {
        let mut m = [_mm512_setzero_ps(); 16];
        for i in 0..16 {
            m[i] = _mm512_maskz_loadu_ps(k, src.add(i * stride));
        }
        let mut t = [_mm512_setzero_ps(); 8];
        for j in 0..4 {
            t[j] = _mm512_add_ps(_mm512_add_ps(m[j], m[4 + j]), m[8 + j]);
            t[4 + j] = _mm512_sub_ps(_mm512_sub_ps(m[4 + j], m[8 + j]), m[12 + j]);
        }
        for i in 0..2 {
            let r = 4 * i;
            let y = [
                _mm512_add_ps(_mm512_add_ps(t[r], t[r + 1]), t[r + 2]),
                _mm512_sub_ps(_mm512_sub_ps(t[r + 1], t[r + 2]), t[r + 3]),
            ];
            for (j, yj) in y.iter().enumerate() {
                let p = dst[2 * i + j];
                if !p.is_null() {
                    _mm512_mask_storeu_ps(p, k, *yj);
                }
            }
        }
    }
}

/// `A dy Aᵀ` of the 2×2 gradient tile whose element k has its `c` channels at `src[k]`,
/// element ξ stored at `dst + ξ·stride` padded with zeros to `ld` (a multiple of 16) floats.
///
/// # Safety
/// AVX-512F; `c` floats at every `src[k]` readable, `ld` at every `dst + ξ·stride` writable.
#[target_feature(enable = "avx512f")]
pub unsafe fn output_grad_tile(
    src: &[*const f32; 4],
    c: usize,
    ld: usize,
    dst: *mut f32,
    stride: usize,
) {
    for c0 in (0..ld).step_by(16) {
        // Past c the masked loads read nothing, so the source pointers are never dereferenced.
        let mut s = [std::ptr::null::<f32>(); 4];
        for (si, p) in s.iter_mut().zip(src) {
            *si = p.wrapping_add(c0);
        }
        // SAFETY: the caller's contract, for channels c0 .. c0 + 16 (loads masked to c).
        unsafe { output_grad_block(&s, mask(c.saturating_sub(c0)), dst.add(c0), stride) };
    }
}

#[inline(always)]
unsafe fn output_grad_block(src: &[*const f32; 4], k: __mmask16, dst: *mut f32, stride: usize) {
    // SAFETY: the caller's contract.
    unsafe {
        let mut g = [_mm512_setzero_ps(); 4];
        for i in 0..4 {
            g[i] = _mm512_maskz_loadu_ps(k, src[i]);
        }
        let mut t = [_mm512_setzero_ps(); 8];
        for j in 0..2 {
            let (a, b) = (g[j], g[2 + j]);
            t[j] = a;
            t[2 + j] = _mm512_add_ps(a, b);
            t[4 + j] = _mm512_sub_ps(a, b);
            t[6 + j] = _mm512_sub_ps(_mm512_setzero_ps(), b);
        }
        for i in 0..4 {
            let (a, b) = (t[2 * i], t[2 * i + 1]);
            let v = [
                a,
                _mm512_add_ps(a, b),
                _mm512_sub_ps(a, b),
                _mm512_sub_ps(_mm512_setzero_ps(), b),
            ];
            for (j, vj) in v.iter().enumerate() {
                _mm512_storeu_ps(dst.add((4 * i + j) * stride), *vj);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tile::{self, Lanes};
    use super::*;

    fn lanes(seed: u32) -> Lanes {
        std::array::from_fn(|l| ((l as u32 * 2_654_435_761).wrapping_add(seed) >> 22) as f32)
    }

    /// Each vector transform equals its `tile` reference on the masked lanes (13 of 16 here).
    #[test]
    fn vector_transforms_match_the_reference() {
        if !crate::microkernel::has_avx512() {
            return;
        }
        let nc = 13;
        let d: [Lanes; 16] = std::array::from_fn(|i| lanes(i as u32));
        let src: [*const f32; 16] = std::array::from_fn(|i| d[i].as_ptr());
        let mut out = [[0f32; 16]; 16];
        // SAFETY: AVX-512 present; every pointer covers 16 floats.
        unsafe { input_tile(&src, nc, out.as_mut_ptr().cast(), 16) };
        let want = tile::input(&d);
        for i in 0..16 {
            assert_eq!(out[i][..nc], want[i][..nc], "input element {i}");
        }
        let mut y = [[0f32; 16]; 4];
        let dst: [*mut f32; 4] = std::array::from_fn(|i| y[i].as_mut_ptr());
        // SAFETY: as above.
        unsafe { output_tile(d.as_ptr().cast(), 16, nc, &dst) };
        let want = tile::output(&d);
        for i in 0..4 {
            assert_eq!(y[i][..nc], want[i][..nc], "output element {i}");
        }
        let src: [*const f32; 4] = std::array::from_fn(|i| d[i].as_ptr());
        // SAFETY: as above.
        unsafe { output_grad_tile(&src, nc, 16, out.as_mut_ptr().cast(), 16) };
        let mut g: [Lanes; 4] = std::array::from_fn(|i| d[i]);
        g.iter_mut().for_each(|v| v[nc..].fill(0.0));
        let want = tile::output_grad(&g);
        for i in 0..16 {
            assert_eq!(out[i], want[i], "output-gradient element {i}");
        }
    }
}
