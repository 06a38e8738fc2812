//! The tile transforms of `tile` (and the F(4×4, 3×3) ones) on 16-channel AVX-512 vectors held in registers, loading
//! straight from the source rows and storing straight into the transformed rows (masked for a
//! last block of fewer than 16 channels). Winograd runs only on AVX-512 CPUs, so these are the
//! transforms in use; `tile` is their reference (tests below).

use std::arch::x86_64::*;

/// Mask of the first `nc` lanes (all 16 from 16 on).
#[inline(always)]
pub(super) fn mask(nc: usize) -> __mmask16 {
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
        for (i, mi) in m.iter_mut().enumerate() {
            *mi = _mm512_maskz_loadu_ps(k, src.add(i * stride));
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

/// The 3×3 taps of the 16 weights at `w + l·lane_stride` (lanes `l < n`, zero beyond) as 9
/// lane vectors in `out`, tap k read at offset k (8 − k when `rotated`): one gather per tap
/// instead of 144 scalar moves.
///
/// # Safety
/// AVX-512F; the 9 floats at `w + l·lane_stride` readable for every `l < n`; `lane_stride`
/// below 2³¹ / 16.
#[target_feature(enable = "avx512f")]
pub unsafe fn gather_taps(
    w: *const f32,
    lane_stride: usize,
    n: usize,
    rotated: bool,
    out: &mut [[f32; 16]; 9],
) {
    let idx = _mm512_mullo_epi32(
        _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
        _mm512_set1_epi32(lane_stride as i32),
    );
    let k = mask(n);
    for (t, o) in out.iter_mut().enumerate() {
        let off = if rotated { 8 - t } else { t };
        // SAFETY: the caller's contract (only the n masked lanes are read).
        unsafe {
            let v = _mm512_mask_i32gather_ps::<4>(_mm512_setzero_ps(), k, idx, w.add(off));
            _mm512_storeu_ps(o.as_mut_ptr(), v);
        }
    }
}

/// `Bᵀ d` for one column `d` of a 6×6 F(4×4, 3×3) tile, with
/// `Bᵀ = [4 0 −5 0 1 0; 0 −4 −4 1 1 0; 0 4 −4 −1 1 0; 0 −2 −1 2 1 0; 0 2 −1 −2 1 0; 0 4 0 −5 0 1]`.
#[inline(always)]
unsafe fn bt6(d: [__m512; 6]) -> [__m512; 6] {
    // SAFETY: AVX-512F (the callers' target feature).
    unsafe {
        let (four, five, two) = (
            _mm512_set1_ps(4.0),
            _mm512_set1_ps(5.0),
            _mm512_set1_ps(2.0),
        );
        let d42 = _mm512_sub_ps(d[4], d[2]);
        let (d12, d1m2) = (_mm512_add_ps(d[1], d[2]), _mm512_sub_ps(d[1], d[2]));
        let d34 = _mm512_add_ps(d[3], d[4]);
        let d13 = _mm512_sub_ps(d[1], d[3]);
        [
            _mm512_fnmadd_ps(five, d[2], _mm512_fmadd_ps(four, d[0], d[4])),
            _mm512_fnmadd_ps(four, d12, d34),
            _mm512_fmadd_ps(four, d1m2, _mm512_sub_ps(d[4], d[3])),
            _mm512_fnmadd_ps(two, d13, d42),
            _mm512_fmadd_ps(two, d13, d42),
            _mm512_fnmadd_ps(five, d[3], _mm512_fmadd_ps(four, d[1], d[5])),
        ]
    }
}

/// `Aᵀ m` for one column `m` of a 6×6 product tile, with
/// `Aᵀ = [1 1 1 1 1 0; 0 1 −1 2 −2 0; 0 1 1 4 4 0; 0 1 −1 8 −8 1]`.
#[inline(always)]
unsafe fn at6(m: [__m512; 6]) -> [__m512; 4] {
    // SAFETY: AVX-512F (the callers' target feature).
    unsafe {
        let (s12, d12) = (_mm512_add_ps(m[1], m[2]), _mm512_sub_ps(m[1], m[2]));
        let (s34, d34) = (_mm512_add_ps(m[3], m[4]), _mm512_sub_ps(m[3], m[4]));
        [
            _mm512_add_ps(_mm512_add_ps(m[0], s12), s34),
            _mm512_fmadd_ps(_mm512_set1_ps(2.0), d34, d12),
            _mm512_fmadd_ps(_mm512_set1_ps(4.0), s34, s12),
            _mm512_add_ps(_mm512_fmadd_ps(_mm512_set1_ps(8.0), d34, d12), m[5]),
        ]
    }
}

/// F(4×4, 3×3) input transform `Bᵀ d B` of the 6×6 tile whose element k has its `c` channels
/// at `src[k]`, element ξ stored at `dst + ξ·stride`.
///
/// # Safety
/// As [`input_tile`].
#[target_feature(enable = "avx512f")]
pub unsafe fn input_tile_f4(src: &[*const f32; 36], c: usize, dst: *mut f32, stride: usize) {
    for c0 in (0..c).step_by(16) {
        let k = mask(c - c0);
        // SAFETY: the caller's contract, for channels c0 .. c0 + 16 (masked to c).
        unsafe {
            let mut t = [_mm512_setzero_ps(); 36];
            for j in 0..6 {
                let mut col = [_mm512_setzero_ps(); 6];
                for (i, ci) in col.iter_mut().enumerate() {
                    *ci = _mm512_maskz_loadu_ps(k, src[6 * i + j].wrapping_add(c0));
                }
                for (i, r) in bt6(col).iter().enumerate() {
                    t[6 * i + j] = *r;
                }
            }
            for i in 0..6 {
                let mut row = [_mm512_setzero_ps(); 6];
                row.copy_from_slice(&t[6 * i..6 * i + 6]);
                for (j, v) in bt6(row).iter().enumerate() {
                    _mm512_mask_storeu_ps(dst.add((6 * i + j) * stride + c0), k, *v);
                }
            }
        }
    }
}

/// F(4×4, 3×3) output transform `Aᵀ m A` of the 6×6 product tile whose element ξ has its `c`
/// channels at `src + ξ·stride`; output element k (row-major 4×4) is stored at `dst[k]` unless
/// that is null.
///
/// # Safety
/// As [`output_tile`].
#[target_feature(enable = "avx512f")]
pub unsafe fn output_tile_f4(src: *const f32, stride: usize, c: usize, dst: &[*mut f32; 16]) {
    for c0 in (0..c).step_by(16) {
        let k = mask(c - c0);
        // SAFETY: the caller's contract, for channels c0 .. c0 + 16 (masked to c).
        unsafe {
            let mut t = [_mm512_setzero_ps(); 24];
            for j in 0..6 {
                let mut col = [_mm512_setzero_ps(); 6];
                for (i, ci) in col.iter_mut().enumerate() {
                    *ci = _mm512_maskz_loadu_ps(k, src.add((6 * i + j) * stride + c0));
                }
                for (i, r) in at6(col).iter().enumerate() {
                    t[6 * i + j] = *r;
                }
            }
            for i in 0..4 {
                let mut row = [_mm512_setzero_ps(); 6];
                row.copy_from_slice(&t[6 * i..6 * i + 6]);
                for (j, y) in at6(row).iter().enumerate() {
                    let p = dst[4 * i + j];
                    if !p.is_null() {
                        _mm512_mask_storeu_ps(p.add(c0), k, *y);
                    }
                }
            }
        }
    }
}

/// `A d` for one column `d` of a 4×4 output-gradient tile (`A` = (Aᵀ of [`at6`])ᵀ, 6×4).
#[inline(always)]
unsafe fn a6(d: [__m512; 4]) -> [__m512; 6] {
    // SAFETY: AVX-512F (the callers' target feature).
    unsafe {
        let (s02, s13) = (_mm512_add_ps(d[0], d[2]), _mm512_add_ps(d[1], d[3]));
        let e02 = _mm512_fmadd_ps(_mm512_set1_ps(4.0), d[2], d[0]);
        let e13 = _mm512_fmadd_ps(_mm512_set1_ps(8.0), d[3], _mm512_add_ps(d[1], d[1]));
        [
            d[0],
            _mm512_add_ps(s02, s13),
            _mm512_sub_ps(s02, s13),
            _mm512_add_ps(e02, e13),
            _mm512_sub_ps(e02, e13),
            d[3],
        ]
    }
}

/// F(4×4, 3×3) `A dy Aᵀ` of the 4×4 gradient tile whose element k has its `c` channels at
/// `src[k]`, element ξ stored at `dst + ξ·stride` padded with zeros to `ld` floats.
///
/// # Safety
/// As [`output_grad_tile`].
#[target_feature(enable = "avx512f")]
pub unsafe fn output_grad_tile_f4(
    src: &[*const f32; 16],
    c: usize,
    ld: usize,
    dst: *mut f32,
    stride: usize,
) {
    for c0 in (0..ld).step_by(16) {
        let k = mask(c.saturating_sub(c0));
        // SAFETY: the caller's contract, for channels c0 .. c0 + 16 (loads masked to c).
        unsafe {
            let mut t = [_mm512_setzero_ps(); 24];
            for j in 0..4 {
                let mut col = [_mm512_setzero_ps(); 4];
                for (i, ci) in col.iter_mut().enumerate() {
                    *ci = _mm512_maskz_loadu_ps(k, src[4 * i + j].wrapping_add(c0));
                }
                for (i, r) in a6(col).iter().enumerate() {
                    t[4 * i + j] = *r;
                }
            }
            for i in 0..6 {
                let mut row = [_mm512_setzero_ps(); 4];
                row.copy_from_slice(&t[4 * i..4 * i + 4]);
                for (j, v) in a6(row).iter().enumerate() {
                    _mm512_storeu_ps(dst.add((6 * i + j) * stride + c0), *v);
                }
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

    /// The F(4×4, 3×3) output-gradient transform is the adjoint of the output transform:
    /// ⟨output_f4(m), dy⟩ = ⟨m, output_grad_f4(dy)⟩ per lane.
    #[test]
    fn f4_output_gradient_is_the_adjoint() {
        if !crate::microkernel::has_avx512() {
            return;
        }
        let m: Vec<Lanes> = (0..36)
            .map(|i| lanes(i as u32).map(|v| v / 512.0 - 1.0))
            .collect();
        let dy: Vec<Lanes> = (0..16)
            .map(|i| lanes(50 + i as u32).map(|v| v / 512.0))
            .collect();
        let mut y = [[0f32; 16]; 16];
        let dst: [*mut f32; 16] = std::array::from_fn(|i| y[i].as_mut_ptr());
        let src: [*const f32; 16] = std::array::from_fn(|i| dy[i].as_ptr());
        let mut gm = [[0f32; 16]; 36];
        // SAFETY: AVX-512 present; every pointer covers 16 floats.
        unsafe {
            output_tile_f4(m.as_ptr().cast(), 16, 16, &dst);
            output_grad_tile_f4(&src, 16, 16, gm.as_mut_ptr().cast(), 16);
        }
        for l in 0..16 {
            let lhs: f64 = (0..16).map(|k| y[k][l] as f64 * dy[k][l] as f64).sum();
            let rhs: f64 = (0..36).map(|k| m[k][l] as f64 * gm[k][l] as f64).sum();
            assert!(
                (lhs - rhs).abs() < 1e-3 * (1.0 + lhs.abs()),
                "lane {l}: {lhs} vs {rhs}"
            );
        }
    }

    /// F(4×4, 3×3): input, weight and output transforms compose to the direct 3×3 correlation
    /// of a 6×6 tile (4×4 outputs per lane), to f32 rounding of the larger coefficients.
    #[test]
    fn f4_transforms_compose_to_a_direct_3x3_correlation() {
        if !crate::microkernel::has_avx512() {
            return;
        }
        let d: Vec<Lanes> = (0..36)
            .map(|i| lanes(i as u32).map(|v| v / 512.0 - 1.0))
            .collect();
        let g: [Lanes; 9] = std::array::from_fn(|i| lanes(100 + i as u32).map(|v| v / 1024.0));
        let src: [*const f32; 36] = std::array::from_fn(|i| d[i].as_ptr());
        let mut v = [[0f32; 16]; 36];
        // SAFETY: AVX-512 present; every pointer covers 16 floats.
        unsafe { input_tile_f4(&src, 16, v.as_mut_ptr().cast(), 16) };
        let u = tile::weight_f4(&g);
        let mut m = [[0f32; 16]; 36];
        for k in 0..36 {
            for l in 0..16 {
                m[k][l] = u[k][l] * v[k][l];
            }
        }
        let mut y = [[0f32; 16]; 16];
        let dst: [*mut f32; 16] = std::array::from_fn(|i| y[i].as_mut_ptr());
        // SAFETY: as above.
        unsafe { output_tile_f4(m.as_ptr().cast(), 16, 16, &dst) };
        for l in 0..16 {
            for (o, yo) in y.iter().enumerate() {
                let (oy, ox) = (o / 4, o % 4);
                let mut r = 0f64;
                for ky in 0..3 {
                    for kx in 0..3 {
                        r += d[(oy + ky) * 6 + ox + kx][l] as f64 * g[ky * 3 + kx][l] as f64;
                    }
                }
                assert!(
                    (yo[l] as f64 - r).abs() < 1e-5,
                    "lane {l} output {o}: {} vs {r}",
                    yo[l]
                );
            }
        }
    }
}
