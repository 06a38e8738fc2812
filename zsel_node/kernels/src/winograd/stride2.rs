//! Winograd for stride-2 3×3 convolutions, forward pass and input gradient. Along each axis the
//! taps split by input parity: `y[o] = w0·x[2o] + w2·x[2o + 2] + w1·x[2o + 1]`, a 2-tap
//! correlation of the even samples, run as Winograd F(m, 2) (m + 1 products for m outputs),
//! plus one product per output with the odd samples. An m-output tile then reads 2m + 1 input
//! samples and has N = 2m + 1 transformed elements, the even part's F(m, 2) ones followed by the
//! m odd samples untouched; in 2-D the transforms are the tensor products. With m = 4 (`S2M4`,
//! points 0, ±1, 2) that is 81 elements per 4×4 output tile: 5.06 products per output and input
//! channel against 9 direct, 1.78× fewer. As for stride 1, the products are one GEMM per
//! element over the tiles' transformed values.
//! The input gradient at padding 1 reuses the same 9 elements per axis (see [`backward_input`]):
//! 8×8 gradient tiles from 5×5 dy tiles. The weight gradient stays direct: measured on the
//! ResNet9 layers, `dU[ξ] = Σ_t V[ξ]ᵀ D[ξ]` (reductions over only 64–512 tiles into N² × Cin ×
//! Cout values) was no faster.

use super::avx512::{gather_taps, mask};
use super::{block_gemms, block_tiles, enabled, Tiles, SCRATCH};
use crate::conv2d::ConvGeom;
use crate::gemm::{panels, Panel};
use crate::layout::{round16, uninit_vec, SharedMut};
use crate::microkernel::LANES;
use std::arch::x86_64::*;

/// One output-tile size of the stride-2 transforms: 1-D transforms over N = 2m + 1 values.
pub(crate) trait S2Tile: 'static {
    /// Outputs per tile side.
    const M: usize;
    /// Transformed elements (and input samples) per tile side, 2m + 1.
    const N: usize;
    /// `Bᵀ x` of the N input samples of one tile line.
    ///
    /// # Safety
    /// AVX-512F (callers' target feature).
    unsafe fn bt(x: &[__m512; 9]) -> [__m512; 9];
    /// `Aᵀ v` of N products → M outputs.
    ///
    /// # Safety
    /// As `bt`.
    unsafe fn at(v: &[__m512; 9]) -> [__m512; 4];
    /// `G w` of the 3 taps of one kernel line → N transformed weights.
    fn g(w: [f32; 3]) -> [f32; 9];
}

/// 4×4 output tiles (9×9 input tiles): even part F(4, 2) with points 0, 1, −1, 2 (and ∞),
/// `Bᵀ = [2 −1 −2 1 0; 0 −2 −1 1 0; 0 2 −3 1 0; 0 −1 0 1 0; 0 2 −1 −2 1]`,
/// `G = [½ 0; −½ −½; −⅙ ⅙; ⅙ ⅓; 0 1]`, `Aᵀ = [1 1 1 1 0; 0 1 −1 2 0; 0 1 1 4 0; 0 1 −1 8 1]`.
pub(crate) struct S2M4;

impl S2Tile for S2M4 {
    const M: usize = 4;
    const N: usize = 9;
    #[inline(always)]
    unsafe fn bt(x: &[__m512; 9]) -> [__m512; 9] {
        // SAFETY: AVX-512F (the callers' target feature).
        unsafe {
            let (e0, e1, e2, e3, e4) = (x[0], x[2], x[4], x[6], x[8]);
            let two = _mm512_set1_ps(2.0);
            let d31 = _mm512_sub_ps(e3, e1);
            [
                // 2e0 − e1 − 2e2 + e3
                _mm512_fmadd_ps(two, _mm512_sub_ps(e0, e2), d31),
                // −2e1 − e2 + e3
                _mm512_fnmadd_ps(two, e1, _mm512_sub_ps(e3, e2)),
                // 2e1 − 3e2 + e3
                _mm512_fmadd_ps(two, _mm512_sub_ps(e1, e2), _mm512_sub_ps(e3, e2)),
                d31,
                // 2e1 − e2 − 2e3 + e4
                _mm512_fnmadd_ps(two, d31, _mm512_sub_ps(e4, e2)),
                x[1],
                x[3],
                x[5],
                x[7],
            ]
        }
    }
    #[inline(always)]
    unsafe fn at(v: &[__m512; 9]) -> [__m512; 4] {
        // SAFETY: as `bt`.
        unsafe {
            let (s12, d12) = (_mm512_add_ps(v[1], v[2]), _mm512_sub_ps(v[1], v[2]));
            [
                _mm512_add_ps(_mm512_add_ps(v[0], s12), _mm512_add_ps(v[3], v[5])),
                _mm512_add_ps(_mm512_fmadd_ps(_mm512_set1_ps(2.0), v[3], d12), v[6]),
                _mm512_add_ps(_mm512_fmadd_ps(_mm512_set1_ps(4.0), v[3], s12), v[7]),
                _mm512_add_ps(
                    _mm512_fmadd_ps(_mm512_set1_ps(8.0), v[3], d12),
                    _mm512_add_ps(v[4], v[8]),
                ),
            ]
        }
    }
    #[inline(always)]
    fn g(w: [f32; 3]) -> [f32; 9] {
        // Multiplications by rounded reciprocals, as in F(4×4, 3×3)'s weight transform.
        const SIXTH: f32 = 1.0 / 6.0;
        const THIRD: f32 = 1.0 / 3.0;
        let (a, b, c) = (w[0], w[1], w[2]);
        [
            0.5 * a,
            -0.5 * (a + c),
            SIXTH * (c - a),
            SIXTH * a + THIRD * c,
            c,
            b,
            b,
            b,
            b,
        ]
    }
}

/// Whether a convolution takes the stride-2 Winograd forward: 3×3, stride 2, padding ≤ 2, at
/// least 16 input and output channels, enough tiles ([`tile_size`]), AVX-512, not switched off
/// (`ZSEL_KERNELS_NO_WINOGRAD`, or `ZSEL_KERNELS_NO_WINOGRAD_STRIDE2` for this path alone).
pub fn applies(g: &ConvGeom) -> bool {
    g.kh == 3
        && g.kw == 3
        && g.stride == 2
        && g.pad <= 2
        && g.x.c >= 16
        && g.cout >= 16
        && tile_size(g).is_some()
        && enabled()
        && stride2_enabled()
}

/// `ZSEL_KERNELS_NO_WINOGRAD_STRIDE2` unset (it keeps stride-2 convolutions direct, for A/B
/// runs in one binary); read once.
fn stride2_enabled() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var_os("ZSEL_KERNELS_NO_WINOGRAD_STRIDE2").is_none())
}

/// Output tile side for `g` (4: 4×4 output tiles, 9×9 input tiles) where there are at least
/// 16 tiles and enough work items (blocks of tiles, times output-channel panels where blocks
/// are few) for 2 per thread; `None` (direct) otherwise. Measured on the ResNet9 layers (one
/// thread, batches 1, 16 and 32): 4×4 tiles beat 2×2 ones (F(2, 2), 25 elements) wherever
/// both applied, and at batch 1 the transforms and the split over threads cost more than the
/// products save.
pub fn tile_size(g: &ConvGeom) -> Option<usize> {
    let cout_pad = round16(g.cout);
    let m = S2M4::M;
    let count = Tiles::new(g, m).count;
    let blocks = count.div_ceil(block_tiles(count, g.x.c, cout_pad, S2M4::N * S2M4::N));
    let threads = crate::par::threads();
    let items = if blocks < 2 * threads {
        blocks * panels(cout_pad, 0).len()
    } else {
        blocks
    };
    (count >= 16 && items >= 2 * threads).then_some(m)
}

/// Marks stride-2 Winograd weights (per tile size) in the weight cache.
struct Stride2Packing<T>(std::marker::PhantomData<T>);

/// Forward convolution of NHWC `x` with OIHW `w` → NHWC output (`applies(&g)` must hold);
/// transformed weights are kept in the weight cache under `cache_key`.
pub fn forward(
    x: &[f32],
    w: &[f32],
    g: ConvGeom,
    cache_key: Option<candle_core::TensorId>,
) -> Vec<f32> {
    forward_with::<S2M4>(x, w, g, cache_key)
}

fn forward_with<T: S2Tile>(
    x: &[f32],
    w: &[f32],
    g: ConvGeom,
    cache_key: Option<candle_core::TensorId>,
) -> Vec<f32> {
    let tl = Tiles::new(&g, T::M);
    let e = T::N * T::N;
    let (cin, cout) = (g.x.c, g.cout);
    let cout_pad = round16(cout);
    let pack = || pack_weights::<T>(w, cout, cin);
    let packed = match cache_key {
        Some(id) => crate::weight_cache::get_or_pack_kind::<f32, Stride2Packing<T>>(
            id,
            e * cin * cout_pad,
            w,
            pack,
        ),
        None => std::sync::Arc::new(pack()),
    };
    let (u, ps) = (&packed.0, &packed.1);
    let tb = block_tiles(tl.count, cin, cout_pad, e);
    let blocks = tl.count.div_ceil(tb);
    // Too few blocks for every thread: items also split the output channels (panels); each
    // then transforms its block's input tiles itself, which costs little next to its GEMMs.
    let groups: Vec<(usize, usize)> = if blocks < 2 * crate::par::threads() {
        (0..ps.len()).map(|p| (p, p + 1)).collect()
    } else {
        vec![(0, ps.len())]
    };
    let mut y = uninit_vec(g.x.n * tl.ho * tl.wo * cout);
    let yp = SharedMut(y.as_mut_ptr());
    crate::par::for_each(blocks * groups.len(), |item| {
        let (blk, (p0, p1)) = (item / groups.len(), groups[item % groups.len()]);
        let (t0, t1) = (blk * tb, ((blk + 1) * tb).min(tl.count));
        let (c_lo, c_hi) = (ps[p0].c0, ps[p1 - 1].c0 + ps[p1 - 1].nv * LANES);
        let ld = c_hi - c_lo;
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            let (nv, nm) = (e * tb * cin, e * tb * ld);
            if s.len() < nv + nm {
                s.resize(nv + nm, 0.0);
            }
            let (v, m) = s.split_at_mut(nv);
            input_tiles::<T>(x, cin, &tl, t0, t1, SharedMut(v.as_mut_ptr()), t0, tb * cin);
            block_gemms(
                v,
                cin,
                u,
                cout_pad,
                &ps[p0..p1],
                e,
                t1 - t0,
                tb,
                m,
                ld,
                c_lo,
            );
            let nc = c_hi.min(cout).saturating_sub(c_lo);
            output_tiles::<T>(m, ld, &tl, t0, t1, tb, cout, c_lo, nc, yp);
        });
    });
    y
}

/// Whether the input gradient of `g` takes the stride-2 Winograd path: as [`applies`], with
/// padding 1 (where each output-parity class of the gradient is a fixed set of taps) and
/// input maps of at least 16×16 (4 or more 8×8 gradient tiles per image; with a single tile
/// per image, as in ResNet9's layer4 at 8×8, it measured slower than the direct gradient).
pub fn applies_to_input_grad(g: &ConvGeom) -> bool {
    g.pad == 1 && g.x.h >= 16 && g.x.w >= 16 && applies(g)
}

/// Input gradient: NHWC `dy`, OIHW `w` → NHWC gradient of the input
/// (`applies_to_input_grad(&g)` must hold). Along each axis (padding 1)
/// `dx[2a] = w1·dy[a]` and `dx[2a + 1] = w2·dy[a] + w0·dy[a + 1]`: the odd outputs are the
/// F(4, 2) correlation of dy with the reversed taps (w2, w0), the even ones dy times w1, so a
/// 5-sample dy line gives 8 dx samples through the same 9 elements (and the same weight
/// transform, of the 180°-rotated kernel) as the forward's 4×4 tiles; dx tiles are 8×8 and do
/// not overlap.
pub fn backward_input(dy: &[f32], w: &[f32], g: ConvGeom) -> Vec<f32> {
    const N: usize = S2M4::N;
    let e = N * N;
    let (cin, cout) = (g.x.c, g.cout);
    let (h, wd, ho, wo) = (g.x.h, g.x.w, g.ho(), g.wo());
    let (th, tw) = (h.div_ceil(8), wd.div_ceil(8));
    let count = g.x.n * th * tw;
    let cin_pad = round16(cin);
    // U'[ξ] = G w'[ci, co] Gᵀ: rows co, columns ci, w' = w transposed and rotated by 180°.
    let (u, ps) = pack_weights_grad(w, cout, cin);
    let tb = block_tiles(count, cout, cin_pad, e);
    let blocks = count.div_ceil(tb);
    let groups: Vec<(usize, usize)> = if blocks < 2 * crate::par::threads() {
        (0..ps.len()).map(|p| (p, p + 1)).collect()
    } else {
        vec![(0, ps.len())]
    };
    let mut dx = uninit_vec(g.x.n * h * wd * cin);
    let dxp = SharedMut(dx.as_mut_ptr());
    let zero = vec![0f32; cout];
    crate::par::for_each(blocks * groups.len(), |item| {
        let (blk, (p0, p1)) = (item / groups.len(), groups[item % groups.len()]);
        let (t0, t1) = (blk * tb, ((blk + 1) * tb).min(count));
        let (c_lo, c_hi) = (ps[p0].c0, ps[p1 - 1].c0 + ps[p1 - 1].nv * LANES);
        let ld = c_hi - c_lo;
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            let (nv, nm) = (e * tb * cout, e * tb * ld);
            if s.len() < nv + nm {
                s.resize(nv + nm, 0.0);
            }
            let (v, m) = s.split_at_mut(nv);
            for t in t0..t1 {
                let (b, r) = (t / (th * tw), t % (th * tw));
                let (a0, b0) = (4 * (r / tw), 4 * (r % tw));
                let mut src = [zero.as_ptr(); 25];
                for i in 0..5 {
                    for j in 0..5 {
                        if a0 + i < ho && b0 + j < wo {
                            src[i * 5 + j] =
                                dy[((b * ho + a0 + i) * wo + b0 + j) * cout..].as_ptr();
                        }
                    }
                }
                // SAFETY: AVX-512 (`applies`); every source holds cout floats; rows
                // (t − t0) of every ξ block of v are this item's.
                unsafe {
                    grad_input_tile(&src, cout, v.as_mut_ptr().add((t - t0) * cout), tb * cout)
                };
            }
            block_gemms(
                v,
                cout,
                &u,
                cin_pad,
                &ps[p0..p1],
                e,
                t1 - t0,
                tb,
                m,
                ld,
                c_lo,
            );
            let nc = c_hi.min(cin).saturating_sub(c_lo);
            for t in t0..t1 {
                let (b, r) = (t / (th * tw), t % (th * tw));
                let (y0, x0) = (8 * (r / tw), 8 * (r % tw));
                let mut dst = [std::ptr::null_mut::<f32>(); 64];
                for (k, d) in dst.iter_mut().enumerate() {
                    let (yy, xx) = (y0 + k / 8, x0 + k % 8);
                    if yy < h && xx < wd {
                        *d = dxp
                            .get()
                            .wrapping_add(((b * h + yy) * wd + xx) * cin + c_lo);
                    }
                }
                // SAFETY: AVX-512; the product rows lie inside m; each dx pixel's channels
                // c_lo .. c_lo + nc belong to this tile and item alone.
                unsafe { grad_output_tile(m.as_ptr().add((t - t0) * ld), tb * ld, nc, &dst) };
            }
        });
    });
    dx
}

/// [`pack_weights`] for the input gradient: `U'[ξ]` of the transposed, 180°-rotated kernel,
/// rows co (K), columns ci (panels of [`panels`] over the padded input channels).
fn pack_weights_grad(w: &[f32], cout: usize, cin: usize) -> (Vec<f32>, Vec<Panel>) {
    let cin_pad = round16(cin);
    let ps = panels(cin_pad, cout);
    let per = cout * cin_pad;
    let e = S2M4::N * S2M4::N;
    let mut buf = uninit_vec(e * per);
    let base = SharedMut(buf.as_mut_ptr());
    crate::par::for_each_sized(ps.len(), e * per, |pi| {
        // SAFETY: AVX-512 (`applies`); panel pi is this call's alone.
        unsafe { pack_panel_with::<S2M4>(w, cin, cout, cin * 9, 9, true, ps[pi], per, base) }
    });
    (buf, ps)
}

/// `Bᵀ`-side transform of the input gradient for one 5×5 dy tile (element k's `c` channels
/// at `src[k]`): along each axis the 5 samples feed the F(4, 2) input transform (elements
/// 0–4) and the first 4 are kept as they are (elements 5–8); element ξ stored at
/// `dst + ξ·stride`.
///
/// # Safety
/// AVX-512F; `c` floats at every `src[k]` readable, at every `dst + ξ·stride` writable.
#[target_feature(enable = "avx512f")]
unsafe fn grad_input_tile(src: &[*const f32; 25], c: usize, dst: *mut f32, stride: usize) {
    const N: usize = S2M4::N;
    // Samples d0..d4 as S2M4's even samples, d0..d3 as its odd ones.
    #[inline(always)]
    unsafe fn line(d: &[__m512; 5]) -> [__m512; 9] {
        let x = [d[0], d[0], d[1], d[1], d[2], d[2], d[3], d[3], d[4]];
        // SAFETY: AVX-512F (the caller's target feature).
        unsafe { S2M4::bt(&x) }
    }
    for c0 in (0..c).step_by(16) {
        let k = mask(c - c0);
        // SAFETY: the caller's contract, for channels c0 .. c0 + 16 (masked to c).
        unsafe {
            let mut t = [_mm512_setzero_ps(); 45];
            for j in 0..5 {
                let mut col = [_mm512_setzero_ps(); 5];
                for (i, ci) in col.iter_mut().enumerate() {
                    *ci = _mm512_maskz_loadu_ps(k, src[i * 5 + j].wrapping_add(c0));
                }
                let r = line(&col);
                for i in 0..N {
                    t[i * 5 + j] = r[i];
                }
            }
            for i in 0..N {
                let mut row = [_mm512_setzero_ps(); 5];
                row.copy_from_slice(&t[i * 5..i * 5 + 5]);
                let r = line(&row);
                for (j, vj) in r.iter().enumerate() {
                    _mm512_mask_storeu_ps(dst.add((i * N + j) * stride + c0), k, *vj);
                }
            }
        }
    }
}

/// Output side of the input gradient: the 81 products of a tile (element ξ's `c` channels at
/// `src + ξ·stride`) → the 8×8 dx tile, along each axis odd samples `2j + 1` from the F(4, 2)
/// output transform of elements 0–4 and even samples `2j` from element 5 + j; dx element k
/// (row-major 8×8) stored at `dst[k]` unless that is null.
///
/// # Safety
/// AVX-512F; `c` floats at every source element readable, at every non-null `dst[k]` writable.
#[target_feature(enable = "avx512f")]
unsafe fn grad_output_tile(src: *const f32, stride: usize, c: usize, dst: &[*mut f32; 64]) {
    const N: usize = S2M4::N;
    #[inline(always)]
    unsafe fn line(m: &[__m512; 9]) -> [__m512; 8] {
        // SAFETY: AVX-512F (the caller's target feature).
        unsafe {
            let z = _mm512_setzero_ps();
            let odd = S2M4::at(&[m[0], m[1], m[2], m[3], m[4], z, z, z, z]);
            [m[5], odd[0], m[6], odd[1], m[7], odd[2], m[8], odd[3]]
        }
    }
    for c0 in (0..c).step_by(16) {
        let k = mask(c - c0);
        // SAFETY: the caller's contract, for channels c0 .. c0 + 16 (masked to c).
        unsafe {
            let mut t = [_mm512_setzero_ps(); 72];
            for j in 0..N {
                let mut col = [_mm512_setzero_ps(); 9];
                for (i, ci) in col.iter_mut().enumerate() {
                    *ci = _mm512_maskz_loadu_ps(k, src.add((i * N + j) * stride + c0));
                }
                let r = line(&col);
                for i in 0..8 {
                    t[i * N + j] = r[i];
                }
            }
            for i in 0..8 {
                let mut row = [_mm512_setzero_ps(); 9];
                row.copy_from_slice(&t[i * N..i * N + N]);
                let r = line(&row);
                for (j, yj) in r.iter().enumerate() {
                    let p = dst[i * 8 + j];
                    if !p.is_null() {
                        _mm512_mask_storeu_ps(p.add(c0), k, *yj);
                    }
                }
            }
        }
    }
}

/// Packs `U[ξ] = G w[co, ci] Gᵀ [ξ]` as N² B operands (rows ci, columns co, panels of
/// [`panels`]) one after the other, zero in padded columns.
fn pack_weights<T: S2Tile>(w: &[f32], cout: usize, cin: usize) -> (Vec<f32>, Vec<Panel>) {
    let cout_pad = round16(cout);
    let ps = panels(cout_pad, cin);
    let per = cin * cout_pad;
    let e = T::N * T::N;
    let mut buf = uninit_vec(e * per);
    let base = SharedMut(buf.as_mut_ptr());
    crate::par::for_each_sized(ps.len(), e * per, |pi| {
        // SAFETY: AVX-512 (`applies`); panel pi is this call's alone.
        unsafe { pack_panel_with::<T>(w, cout, cin, 9, cin * 9, false, ps[pi], per, base) }
    });
    (buf, ps)
}

/// Every ξ block of panel `p` of [`pack_weights`] (or [`pack_weights_grad`]), 16 columns at
/// a time: row r, column j of block ξ is the transform of the 9 taps at
/// `w[j·col_stride + r·row_stride ..]` (read rotated by 180° when `rotated`).
///
/// # Safety
/// AVX-512F; panel `p` of the buffer behind `base` is this call's alone.
#[target_feature(enable = "avx512f")]
#[allow(clippy::needless_range_loop)] // `a` indexes three column arrays and the output block.
#[allow(clippy::too_many_arguments)]
unsafe fn pack_panel_with<T: S2Tile>(
    w: &[f32],
    cols: usize,
    rows: usize,
    row_stride: usize,
    col_stride: usize,
    rotated: bool,
    p: Panel,
    per: usize,
    base: SharedMut,
) {
    let nb = p.nv * LANES;
    let n = T::N;
    for r in 0..rows {
        for vv in 0..p.nv {
            let j0 = p.c0 + vv * LANES;
            let mut taps = [[0f32; 16]; 9];
            let lanes = LANES.min(cols.saturating_sub(j0));
            let o = j0 * col_stride + r * row_stride;
            if lanes > 0 {
                assert!(o + (lanes - 1) * col_stride + 9 <= w.len() && col_stride < 1 << 26);
                // SAFETY: AVX-512; every lane's 9 taps lie inside w (asserted).
                unsafe { gather_taps(w[o..].as_ptr(), col_stride, lanes, rotated, &mut taps) };
            }
            // Columns first (G along the kernel rows), then rows: u[a·N + b].
            let mut tc = [[[0f32; 16]; 9]; 3];
            for kx in 0..3 {
                for l in 0..16 {
                    let g = T::g([taps[kx][l], taps[3 + kx][l], taps[6 + kx][l]]);
                    for a in 0..n {
                        tc[kx][a][l] = g[a];
                    }
                }
            }
            for a in 0..n {
                let mut u = [[0f32; 16]; 9];
                for l in 0..16 {
                    let g = T::g([tc[0][a][l], tc[1][a][l], tc[2][a][l]]);
                    for b in 0..n {
                        u[b][l] = g[b];
                    }
                }
                for (b, ub) in u[..n].iter().enumerate() {
                    let off = (a * n + b) * per + p.off + r * nb + vv * LANES;
                    // SAFETY: 16 columns of row r of panel p in block ξ, inside the buffer.
                    unsafe { std::ptr::copy_nonoverlapping(ub.as_ptr(), base.get().add(off), 16) };
                }
            }
        }
    }
}

/// Transformed input tiles `t0..t1`: element ξ of tile t goes to
/// `v + (t − first)·cin + ξ·stride`; those rows are this call's.
#[allow(clippy::too_many_arguments)]
fn input_tiles<T: S2Tile>(
    x: &[f32],
    cin: usize,
    tl: &Tiles,
    t0: usize,
    t1: usize,
    v: SharedMut,
    first: usize,
    stride: usize,
) {
    let zero = vec![0f32; cin];
    assert!(x.len() >= (tl.count / tl.per_image) * tl.h * tl.w * cin);
    let n = T::N;
    for t in t0..t1 {
        let (b, oy, ox) = tl.origin(t);
        let mut p = [zero.as_ptr(); 81];
        for i in 0..n {
            // Wrapping: rows and columns above or left of the input land far outside.
            let y = (2 * oy + i).wrapping_sub(tl.pad);
            if y < tl.h {
                for j in 0..n {
                    let xx = (2 * ox + j).wrapping_sub(tl.pad);
                    if xx < tl.w {
                        p[i * n + j] = x.as_ptr().wrapping_add(((b * tl.h + y) * tl.w + xx) * cin);
                    }
                }
            }
        }
        // SAFETY: AVX-512 (`applies`); every source row holds cin floats; the destination
        // rows are the caller's.
        unsafe { input_tile::<T>(&p, cin, v.get().add((t - first) * cin), stride) };
    }
}

/// `Bᵀ d B` of the N×N tile whose element k has its `c` channels at `src[k]`, element ξ stored
/// at `dst + ξ·stride`.
///
/// # Safety
/// AVX-512F; `c` floats at every `src[k]` readable, at every `dst + ξ·stride` writable.
#[target_feature(enable = "avx512f")]
unsafe fn input_tile<T: S2Tile>(src: &[*const f32; 81], c: usize, dst: *mut f32, stride: usize) {
    let n = T::N;
    for c0 in (0..c).step_by(16) {
        let k = mask(c - c0);
        // SAFETY: the caller's contract, for channels c0 .. c0 + 16 (masked to c).
        unsafe {
            let mut t = [_mm512_setzero_ps(); 81];
            for j in 0..n {
                let mut col = [_mm512_setzero_ps(); 9];
                for (i, ci) in col[..n].iter_mut().enumerate() {
                    *ci = _mm512_maskz_loadu_ps(k, src[i * n + j].wrapping_add(c0));
                }
                let r = T::bt(&col);
                for i in 0..n {
                    t[i * n + j] = r[i];
                }
            }
            for i in 0..n {
                let mut row = [_mm512_setzero_ps(); 9];
                row[..n].copy_from_slice(&t[i * n..i * n + n]);
                let r = T::bt(&row);
                for (j, vj) in r[..n].iter().enumerate() {
                    _mm512_mask_storeu_ps(dst.add((i * n + j) * stride + c0), k, *vj);
                }
            }
        }
    }
}

/// Output tiles `t0..t1` from the block's products `m` (element ξ of tile t at
/// `(ξ·ld_t + t − t0)·ld`, column 0 = channel `c_lo`) into channels `c_lo .. c_lo + nc` of the
/// NHWC output behind `y` (`cout` channels), dropping pixels past the map edge.
#[allow(clippy::too_many_arguments)]
fn output_tiles<T: S2Tile>(
    m: &[f32],
    ld: usize,
    tl: &Tiles,
    t0: usize,
    t1: usize,
    ld_t: usize,
    cout: usize,
    c_lo: usize,
    nc: usize,
    y: SharedMut,
) {
    let e = T::N * T::N;
    assert!(m.len() >= ((e - 1) * ld_t + t1 - t0) * ld && nc <= ld);
    let mt = T::M;
    for t in t0..t1 {
        let (b, oy, ox) = tl.origin(t);
        let mut dst = [std::ptr::null_mut::<f32>(); 16];
        for (k, d) in dst[..mt * mt].iter_mut().enumerate() {
            let (yy, xx) = (oy + k / mt, ox + k % mt);
            if yy < tl.ho && xx < tl.wo {
                *d = y
                    .get()
                    .wrapping_add(((b * tl.ho + yy) * tl.wo + xx) * cout + c_lo);
            }
        }
        // SAFETY: AVX-512 (`applies`); the product rows lie inside m (asserted); each output
        // pixel's channels c_lo .. c_lo + nc belong to this tile and item.
        unsafe { output_tile::<T>(m.as_ptr().add((t - t0) * ld), ld_t * ld, nc, &dst) };
    }
}

/// `Aᵀ m A` of the product tile whose element ξ has its `c` channels at `src + ξ·stride`;
/// output element k (row-major M×M) is stored at `dst[k]` unless that is null.
///
/// # Safety
/// AVX-512F; `c` floats at every source element readable, at every non-null `dst[k]` writable.
#[target_feature(enable = "avx512f")]
unsafe fn output_tile<T: S2Tile>(src: *const f32, stride: usize, c: usize, dst: &[*mut f32; 16]) {
    let (n, mt) = (T::N, T::M);
    for c0 in (0..c).step_by(16) {
        let k = mask(c - c0);
        // SAFETY: the caller's contract, for channels c0 .. c0 + 16 (masked to c).
        unsafe {
            let mut t = [_mm512_setzero_ps(); 36];
            for j in 0..n {
                let mut col = [_mm512_setzero_ps(); 9];
                for (i, ci) in col[..n].iter_mut().enumerate() {
                    *ci = _mm512_maskz_loadu_ps(k, src.add((i * n + j) * stride + c0));
                }
                let r = T::at(&col);
                for i in 0..mt {
                    t[i * n + j] = r[i];
                }
            }
            for i in 0..mt {
                let mut row = [_mm512_setzero_ps(); 9];
                row[..n].copy_from_slice(&t[i * n..i * n + n]);
                let r = T::at(&row);
                for (j, yj) in r[..mt].iter().enumerate() {
                    let p = dst[i * mt + j];
                    if !p.is_null() {
                        _mm512_mask_storeu_ps(p.add(c0), k, *yj);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lanes(seed: u32) -> [f32; 16] {
        std::array::from_fn(|l| {
            (((l as u32 * 2_654_435_761).wrapping_add(seed * 40503) >> 22) as f32) / 512.0 - 1.0
        })
    }

    /// Input, weight and output transforms compose to the direct stride-2 3×3 correlation of
    /// an N×N tile (M×M outputs per lane).
    fn composes<T: S2Tile>() {
        let (n, mt) = (T::N, T::M);
        let d: Vec<[f32; 16]> = (0..n * n).map(|i| lanes(i as u32)).collect();
        let w: Vec<[f32; 16]> = (0..9).map(|i| lanes(500 + i as u32)).collect();
        let mut src = [std::ptr::null::<f32>(); 81];
        for (s, di) in src.iter_mut().zip(&d) {
            *s = di.as_ptr();
        }
        let mut v = vec![[0f32; 16]; n * n];
        // SAFETY: AVX-512 checked by the caller; every pointer covers 16 floats.
        unsafe { input_tile::<T>(&src, 16, v.as_mut_ptr().cast(), 16) };
        // U = G w Gᵀ per lane.
        let mut m = vec![[0f32; 16]; n * n];
        for l in 0..16 {
            let mut cols = [[0f32; 9]; 3];
            for (kx, c) in cols.iter_mut().enumerate() {
                *c = T::g([w[kx][l], w[3 + kx][l], w[6 + kx][l]]);
            }
            for a in 0..n {
                let r = T::g([cols[0][a], cols[1][a], cols[2][a]]);
                for b in 0..n {
                    m[a * n + b][l] = r[b] * v[a * n + b][l];
                }
            }
        }
        let mut y = vec![[0f32; 16]; mt * mt];
        let mut dst = [std::ptr::null_mut::<f32>(); 16];
        for (p, yi) in dst.iter_mut().zip(y.iter_mut()) {
            *p = yi.as_mut_ptr();
        }
        // SAFETY: as above.
        unsafe { output_tile::<T>(m.as_ptr().cast(), 16, 16, &dst) };
        for l in 0..16 {
            for (o, yo) in y.iter().enumerate() {
                let (oy, ox) = (o / mt, o % mt);
                let mut r = 0f64;
                for ky in 0..3 {
                    for kx in 0..3 {
                        r +=
                            d[(2 * oy + ky) * n + 2 * ox + kx][l] as f64 * w[ky * 3 + kx][l] as f64;
                    }
                }
                assert!(
                    (yo[l] as f64 - r).abs() < 1e-5,
                    "M{mt} lane {l} output {o}: {} vs {r}",
                    yo[l]
                );
            }
        }
    }

    #[test]
    fn stride2_transforms_compose_to_a_direct_strided_correlation() {
        if !crate::microkernel::has_avx512() {
            return;
        }
        composes::<S2M4>();
    }
}
