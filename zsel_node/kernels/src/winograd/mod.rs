//! Winograd convolution for stride-1 3×3 layers: F(2×2, 3×3) computes each 2×2 output tile
//! from a 4×4 input tile with 16 element-wise products per channel pair, F(4×4, 3×3) each 4×4
//! tile from a 6×6 one with 36, instead of 36 and 144 direct multiplies (2.25× and 4× fewer;
//! the direct convolution runs near the cores' FP32 peak, so fewer FLOPs is what is left). The
//! products are one GEMM per tile element ξ over transformed tiles, run by the microkernel row
//! tiles. F(4×4) is used where a layer still has enough tiles (`tile_size`).
//!
//! Forward and input gradient (a stride-1 convolution of dy with the flipped, transposed
//! weights) run block by block: a block of tiles is transformed into a per-thread scratch that
//! stays in L2, multiplied and transformed back before the next block, so the larger
//! transformed tiles never travel to memory. The weight gradient reduces over all
//! tiles, `dU[ξ] = Vᵀ[ξ] · D[ξ]`, with the pixel tiles. Errors stay within the kernels' 1e-4 of
//! stock candle (tests/winograd.rs, also at extreme scales). `ZSEL_KERNELS_NO_WINOGRAD` turns
//! it off (direct convolutions everywhere).

#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(target_arch = "x86_64")]
pub(crate) mod stride2;
mod tile;

use crate::conv2d::ConvGeom;
use crate::gemm::{panels, Panel};
use crate::layout::{round16, uninit_vec, SharedMut};
use crate::microkernel::{self, PixelTile, RowTile, LANES};
use crate::vecops::multiversion;
use std::cell::RefCell;

/// Fewer tiles than this leave the GEMM rows too short to pay for the transforms.
const MIN_TILES: usize = 16;

/// Whether a convolution takes the Winograd path: 3×3, stride 1, padding ≤ 2, at least 16
/// input and output channels and `MIN_TILES` output tiles, AVX-512, not switched off.
pub fn applies(g: &ConvGeom) -> bool {
    g.kh == 3
        && g.kw == 3
        && g.stride == 1
        && g.pad <= 2
        && g.x.c >= 16
        && g.cout >= 16
        && Tiles::new(g, 2).count >= MIN_TILES
        && enabled()
}

/// Whether the input gradient of `g` takes the Winograd path (it is the Winograd forward of
/// [`input_grad_geom`]).
pub fn applies_to_input_grad(g: &ConvGeom) -> bool {
    g.kh == 3 && g.kw == 3 && g.stride == 1 && g.pad <= 2 && applies(&input_grad_geom(g))
}

/// `ZSEL_KERNELS_NO_WINOGRAD` unset and AVX-512 present (the portable build keeps the direct
/// loops, whose summation order the tests pin down); read once.
fn enabled() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| {
        microkernel::has_avx512() && std::env::var_os("ZSEL_KERNELS_NO_WINOGRAD").is_none()
    })
}

/// Output tile side of the forward (and input-gradient) transform of `g`: F(4×4, 3×3) (4×
/// fewer products than direct, 1.8× fewer than F(2×2, 3×3)) when it still has enough tiles
/// for the GEMM rows, and, for weights transformed on every call (`cached` false), enough to
/// amortise transforming 36 rather than 16 values per weight; F(2×2, 3×3) otherwise.
pub fn tile_size(g: &ConvGeom, cached: bool) -> usize {
    let tiles = Tiles::new(g, 4).count;
    if tiles >= if cached { 16 } else { 64 } {
        4
    } else {
        2
    }
}

/// The m×m output tiles of a convolution (m = 2 or 4; stride 1 here, 2 in `stride2`), numbered
/// image by image, row-major.
#[derive(Clone, Copy)]
pub(crate) struct Tiles {
    /// Output tile side; input tiles are (m + 2)² at stride 1.
    m: usize,
    n: usize,
    h: usize,
    w: usize,
    ho: usize,
    wo: usize,
    pad: usize,
    /// Tiles per image row and per image.
    tw: usize,
    per_image: usize,
    count: usize,
}

impl Tiles {
    fn new(g: &ConvGeom, m: usize) -> Tiles {
        let (ho, wo) = (g.ho(), g.wo());
        let (th, tw) = (ho.div_ceil(m), wo.div_ceil(m));
        Tiles {
            m,
            n: g.x.n,
            h: g.x.h,
            w: g.x.w,
            ho,
            wo,
            pad: g.pad,
            tw,
            per_image: th * tw,
            count: g.x.n * th * tw,
        }
    }

    /// (image, first output row, first output column) of tile `t`.
    #[inline(always)]
    fn origin(&self, t: usize) -> (usize, usize, usize) {
        let (b, r) = (t / self.per_image, t % self.per_image);
        (b, self.m * (r / self.tw), self.m * (r % self.tw))
    }

    /// Elements ξ of a transformed tile: 16 or 36.
    fn elems(&self) -> usize {
        (self.m + 2) * (self.m + 2)
    }
}

/// Marks the Winograd-domain packing in the weight cache (next to the direct f32 packing of the
/// same tensor, which the same layer may use at another batch size).
struct WinogradPacking;

/// Where the 3×3 taps of weight (output o, input i) lie in the weight slice: forward weights
/// as OIHW, input-gradient weights as the OIHW tensor read transposed and rotated by 180°
/// (so no rotated copy is made).
#[derive(Clone, Copy)]
pub(crate) struct Taps {
    o_stride: usize,
    i_stride: usize,
    rotated: bool,
}

/// Forward convolution of NHWC `x` with OIHW `w` → NHWC output (`applies(&g)` must hold);
/// transformed weights are kept in the weight cache under `cache_key`.
pub fn forward(
    x: &[f32],
    w: &[f32],
    g: ConvGeom,
    cache_key: Option<candle_core::TensorId>,
) -> Vec<f32> {
    let taps = Taps {
        o_stride: g.x.c * 9,
        i_stride: 9,
        rotated: false,
    };
    convolve(x, w, taps, g, cache_key)
}

/// [`forward`] with weights read through `taps`.
fn convolve(
    x: &[f32],
    w: &[f32],
    taps: Taps,
    g: ConvGeom,
    cache_key: Option<candle_core::TensorId>,
) -> Vec<f32> {
    let tl = Tiles::new(&g, tile_size(&g, cache_key.is_some()));
    let e = tl.elems();
    let (cin, cout) = (g.x.c, g.cout);
    let cout_pad = round16(cout);
    let pack = || pack_weights(w, taps, cout, cin, tl.m);
    let packed = match cache_key {
        Some(id) => crate::weight_cache::get_or_pack_kind::<f32, WinogradPacking>(
            id,
            e * cin * cout_pad,
            w,
            pack,
        ),
        None => std::sync::Arc::new(pack()),
    };
    let (u, ps) = (&packed.0, &packed.1);
    let tb = block_tiles(tl.count, cin, cout_pad, e);
    let mut y = uninit_vec(g.x.n * tl.ho * tl.wo * cout);
    let yp = SharedMut(y.as_mut_ptr());
    let blocks = tl.count.div_ceil(tb);
    if blocks < 2 * crate::par::threads() {
        convolve_in_phases(x, cin, &tl, u, ps, cout, yp);
        return y;
    }
    crate::par::for_each(blocks, |blk| {
        let (t0, t1) = (blk * tb, ((blk + 1) * tb).min(tl.count));
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            let (nv, nm) = (e * tb * cin, e * tb * cout_pad);
            if s.len() < nv + nm {
                s.resize(nv + nm, 0.0);
            }
            let (v, m) = s.split_at_mut(nv);
            input_tiles(x, cin, &tl, t0, t1, SharedMut(v.as_mut_ptr()), t0, tb * cin);
            block_gemms(v, cin, u, cout_pad, ps, e, t1 - t0, tb, m, cout_pad, 0);
            output_tiles(m, cout, cout_pad, &tl, t0, t1, tb, yp);
        });
    });
    y
}

/// Input gradient through the Winograd forward: `dx = conv(dy, w')`, `w'[ci, co] = w[co, ci]`
/// rotated by 180°, padding `2 − pad` (`applies_to_input_grad(&g)` must hold).
pub fn backward_input(dy: &[f32], w: &[f32], g: ConvGeom) -> Vec<f32> {
    // w'[o = ci, i = co, k] = w[co, ci, 8 − k].
    let taps = Taps {
        o_stride: 9,
        i_stride: g.x.c * 9,
        rotated: true,
    };
    convolve(dy, w, taps, input_grad_geom(&g), None)
}

/// Output tile side of the weight gradient of `g`: F(4×4, 3×3) with at least 64 such tiles.
pub fn weight_grad_tile_size(g: &ConvGeom) -> usize {
    if Tiles::new(g, 4).count >= 64 {
        4
    } else {
        2
    }
}

/// Output tile side of the input gradient of `g` (weights transformed on every call).
pub fn input_grad_tile_size(g: &ConvGeom) -> usize {
    tile_size(&input_grad_geom(g), false)
}

/// The forward convolution whose output is the input gradient of the stride-1 3×3 `g`.
fn input_grad_geom(g: &ConvGeom) -> ConvGeom {
    ConvGeom {
        x: g.y(),
        cout: g.x.c,
        kh: 3,
        kw: 3,
        stride: 1,
        pad: 2usize.saturating_sub(g.pad),
    }
}

/// Weight gradient: NHWC `x`, NHWC `dy` → OIHW gradient (`applies(&g)` must hold).
pub fn backward_weight(x: &[f32], dy: &[f32], g: ConvGeom) -> Vec<f32> {
    let tl = Tiles::new(&g, weight_grad_tile_size(&g));
    let e = tl.elems();
    let (cin, cout) = (g.x.c, g.cout);
    let cout_pad = round16(cout);
    let count = tl.count;
    if cin + cout_pad <= BLOCKED_WEIGHT_GRAD_MAX_CHANNELS {
        return backward_weight_blocked(x, dy, g, &tl);
    }
    // V[ξ][t][ci] of every tile (slack for the pixel tiles' row reads past the last row) and
    // D[ξ][t][co] = A dy Aᵀ, built in parallel chunks of tiles.
    let mut v = uninit_vec(e * count * cin + LANES);
    v[e * count * cin..].fill(0.0);
    let mut d = uninit_vec(e * count * cout_pad);
    const CHUNK: usize = 32;
    let (vp, dp) = (SharedMut(v.as_mut_ptr()), SharedMut(d.as_mut_ptr()));
    crate::par::for_each(count.div_ceil(CHUNK), |i| {
        let (t0, t1) = (i * CHUNK, ((i + 1) * CHUNK).min(count));
        // Chunk i writes only rows t0..t1 of every ξ block of V and D.
        input_tiles(x, cin, &tl, t0, t1, vp, 0, count * cin);
        output_grad_tiles(dy, cout, cout_pad, &tl, t0, t1, dp, 0, count * cout_pad);
    });
    // dU[ξ][ci][co] = Σ_t V[ξ][t][ci] · D[ξ][t][co]: pixel tiles over blocks of tiles (so a
    // block of V and D stays in cache while every (panel, channel block) of it is done).
    let ps = panels(cout_pad, 0);
    let mut items = Vec::new();
    for xi in 0..e {
        for p in &ps {
            let mr = microkernel::pixel_tile_height(p.nv);
            for r0 in (0..cin).step_by(mr) {
                items.push((xi, *p, mr, r0, mr.min(cin - r0)));
            }
        }
    }
    let mut du = uninit_vec(e * cin * cout_pad);
    let cp = SharedMut(du.as_mut_ptr());
    const KB: usize = 512;
    let k_base: Vec<usize> = (0..count).map(|t| t * cin).collect();
    for k0 in (0..count).step_by(KB) {
        let k1 = (k0 + KB).min(count);
        crate::par::for_each(items.len(), |i| {
            let (xi, p, mr, r0, rows) = items[i];
            let tile = PixelTile {
                a: &v,
                k_base: &k_base[k0..k1],
                a_off: xi * count * cin + r0,
                b: &d[(xi * count + k0) * cout_pad + p.c0..],
                ldb: cout_pad,
                ldc: cout_pad,
                rows,
                accumulate: k0 > 0,
            };
            // SAFETY: items write disjoint (ξ, rows, panel) blocks of dU; V has slack.
            unsafe {
                microkernel::pixel_tile(
                    &tile,
                    p.nv,
                    mr,
                    cp.get().add((xi * cin + r0) * cout_pad + p.c0),
                )
            };
        });
    }
    let mut dw = uninit_vec(cout * cin * 9);
    let dwp = SharedMut(dw.as_mut_ptr());
    crate::par::for_each_sized(cout.div_ceil(LANES), cout * cin * 9, |blk| {
        unpack_weight_grad(&du, cout, cin, cout_pad, tl.m, blk * LANES, dwp)
    });
    dw
}

/// Layers with at most this many input plus (padded) output channels take
/// [`backward_weight_blocked`]: their transformed tiles are large next to the products
/// (`elems` · (cin + cout) floats per tile against `elems` · cin · cout multiply-adds), so
/// keeping them in cache matters more than long reductions.
const BLOCKED_WEIGHT_GRAD_MAX_CHANNELS: usize = 128;

/// [`backward_weight`] block by block: each work item transforms a block of tiles (V and D)
/// into a per-thread scratch that stays in L2 and adds its products into its own partial
/// `dU`, so the transformed tiles never travel to memory; the partials are summed when the
/// weight gradient is transformed back. The partials cost `elems · cin · cout` floats each,
/// hence only for layers with few channels.
fn backward_weight_blocked(x: &[f32], dy: &[f32], g: ConvGeom, tl: &Tiles) -> Vec<f32> {
    let e = tl.elems();
    let (cin, cout) = (g.x.c, g.cout);
    let cout_pad = round16(cout);
    let count = tl.count;
    // Tiles per block: V and D of a block take about 512 KiB, half the L2.
    let tb = ((128 << 10) / (e * (cin + cout_pad))).clamp(8, 256);
    let blocks = count.div_ceil(tb);
    // Two partial sums per thread, each over a contiguous run of blocks (dynamic enough for a
    // thread the OS deschedules, few enough to sum cheaply).
    let parts = (2 * crate::par::threads()).min(blocks);
    let per_part = blocks.div_ceil(parts);
    let per = e * cin * cout_pad;
    let mut du = uninit_vec(parts * per);
    let dp = SharedMut(du.as_mut_ptr());
    let ps = panels(cout_pad, 0);
    crate::par::for_each(parts, |part| {
        // SAFETY: part `part` owns floats part·per .. (part + 1)·per of du.
        let out = unsafe { std::slice::from_raw_parts_mut(dp.get().add(part * per), per) };
        let (b0, b1) = (part * per_part, ((part + 1) * per_part).min(blocks));
        if b0 >= b1 {
            out.fill(0.0);
            return;
        }
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            // V rows carry LANES floats of slack for the pixel tiles' reads past the last row.
            let (nv, nd) = (e * tb * cin + LANES, e * tb * cout_pad);
            if s.len() < nv + nd {
                s.resize(nv + nd, 0.0);
            }
            let (v, d) = s.split_at_mut(nv);
            v[e * tb * cin..].fill(0.0);
            let k_base: Vec<usize> = (0..tb).map(|t| t * cin).collect();
            for blk in b0..b1 {
                let (t0, t1) = (blk * tb, ((blk + 1) * tb).min(count));
                let (vp, dq) = (SharedMut(v.as_mut_ptr()), SharedMut(d.as_mut_ptr()));
                input_tiles(x, cin, tl, t0, t1, vp, t0, tb * cin);
                output_grad_tiles(dy, cout, cout_pad, tl, t0, t1, dq, t0, tb * cout_pad);
                for xi in 0..e {
                    for p in &ps {
                        let mr = microkernel::pixel_tile_height(p.nv);
                        for r0 in (0..cin).step_by(mr) {
                            let tile = PixelTile {
                                a: v,
                                k_base: &k_base[..t1 - t0],
                                a_off: xi * tb * cin + r0,
                                b: &d[xi * tb * cout_pad + p.c0..],
                                ldb: cout_pad,
                                ldc: cout_pad,
                                rows: mr.min(cin - r0),
                                accumulate: blk > b0,
                            };
                            // SAFETY: (ξ, rows, panel) blocks of this part's dU; V has slack.
                            unsafe {
                                microkernel::pixel_tile(
                                    &tile,
                                    p.nv,
                                    mr,
                                    out.as_mut_ptr().add((xi * cin + r0) * cout_pad + p.c0),
                                )
                            };
                        }
                    }
                }
            }
        });
    });
    // Σ over the partials, in parallel over ξ.
    let (first, rest) = du.split_at_mut(per);
    let sp = SharedMut(first.as_mut_ptr());
    crate::par::for_each_sized(e, parts * per, |xi| {
        let n = cin * cout_pad;
        // SAFETY: ξ block xi of the first partial is this call's alone.
        let acc = unsafe { std::slice::from_raw_parts_mut(sp.get().add(xi * n), n) };
        for part in 1..parts {
            let o = (part - 1) * per + xi * n;
            crate::vecops::add_assign(acc, &rest[o..o + n]);
        }
    });
    let mut dw = uninit_vec(cout * cin * 9);
    let dwp = SharedMut(dw.as_mut_ptr());
    crate::par::for_each_sized(cout.div_ceil(LANES), cout * cin * 9, |blk| {
        unpack_weight_grad(first, cout, cin, cout_pad, tl.m, blk * LANES, dwp)
    });
    dw
}

thread_local! {
    /// Per-thread transformed tiles of the block in flight (reused across calls).
    static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// Tiles per block: the block's transformed input and products (`elems` floats per tile and
/// channel each) take about a quarter of a 1 MiB L2 (measured best among 32 KiB – 1 MiB on
/// the ResNet9 layers), and there are at least two blocks per thread; a multiple of 12 (the
/// row-tile heights 6 and 12).
fn block_tiles(count: usize, cin: usize, cout_pad: usize, elems: usize) -> usize {
    let by_cache = (64 << 10) / (elems * (cin + cout_pad));
    let by_threads = count.div_ceil(2 * crate::par::threads());
    (by_cache.min(by_threads).div_ceil(12) * 12).max(12)
}

/// Packs the transformed weights `U[ξ] = G w[co, ci] Gᵀ [ξ]` of F(m×m, 3×3) (taps of `w`
/// located by `taps`) as 16 or 36 B operands (rows ci, columns co, panels of [`panels`]) one
/// after the other, zero in padded columns.
fn pack_weights(
    w: &[f32],
    taps: Taps,
    cout: usize,
    cin: usize,
    m: usize,
) -> (Vec<f32>, Vec<Panel>) {
    let cout_pad = round16(cout);
    let ps = panels(cout_pad, cin);
    let per = cin * cout_pad;
    let e = (m + 2) * (m + 2);
    let mut buf = uninit_vec(e * per);
    let base = SharedMut(buf.as_mut_ptr());
    crate::par::for_each_sized(ps.len(), e * per, |pi| {
        pack_panel(w, taps, cout, cin, m, ps[pi], per, base)
    });
    (buf, ps)
}

multiversion! {
    /// Every ξ block of panel `p` of [`pack_weights`], 16 output channels (one vector of each
    /// row) at a time; panel `p` is this call's alone.
    fn pack_panel(w: &[f32], taps: Taps, cout: usize, cin: usize, m: usize, p: Panel,
        per: usize, base: SharedMut) {
        let nb = p.nv * LANES;
        for ci in 0..cin {
            for v in 0..p.nv {
                let co0 = p.c0 + v * LANES;
                let mut g = [[0f32; 16]; 9];
                let n = LANES.min(cout.saturating_sub(co0));
                let o = co0 * taps.o_stride + ci * taps.i_stride;
                if n > 0 {
                    assert!(o + (n - 1) * taps.o_stride + 9 <= w.len() && taps.o_stride < 1 << 26);
                    // SAFETY: AVX-512 (`enabled`); every lane's 9 taps lie inside w (asserted).
                    #[cfg(target_arch = "x86_64")]
                    unsafe {
                        avx512::gather_taps(w[o..].as_ptr(), taps.o_stride, n, taps.rotated, &mut g)
                    };
                }
                let (u2, u4);
                let u: &[tile::Lanes] = if m == 2 {
                    u2 = tile::weight(&g);
                    &u2
                } else {
                    u4 = tile::weight_f4(&g);
                    &u4
                };
                for (xi, u) in u.iter().enumerate() {
                    let o = xi * per + p.off + ci * nb + v * LANES;
                    // SAFETY: 16 columns of row ci of panel p in block ξ, inside the buffer.
                    unsafe { std::ptr::copy_nonoverlapping(u.as_ptr(), base.get().add(o), LANES) };
                }
            }
        }
    }
}

multiversion! {
    /// `dW[co, ci] = Gᵀ dU[·][ci][co] G` of F(m×m, 3×3) for the output channels `co0 .. co0 + 16` (rows of
    /// `du` `ld` floats long) into the OIHW gradient behind `dw`; those rows are this call's.
    fn unpack_weight_grad(du: &[f32], cout: usize, cin: usize, ld: usize, m: usize,
        co0: usize, dw: SharedMut) {
        let n = (cout - co0).min(LANES);
        for ci in 0..cin {
            let mut u = [[0f32; 16]; 36];
            for (xi, uk) in u[..(m + 2) * (m + 2)].iter_mut().enumerate() {
                let o = (xi * cin + ci) * ld + co0;
                uk.copy_from_slice(&du[o..o + LANES]);
            }
            let g = if m == 2 {
                tile::weight_grad(u[..16].try_into().expect("16 elements"))
            } else {
                tile::weight_grad_f4(&u)
            };
            for l in 0..n {
                for (k, gk) in g.iter().enumerate() {
                    // SAFETY: weight (co0 + l, ci, k) lies inside dw and belongs to this call.
                    unsafe { *dw.get().add(((co0 + l) * cin + ci) * 9 + k) = gk[l] };
                }
            }
        }
    }
}

/// [`convolve`] for maps with too few tiles to give every thread blocks: all tiles are
/// transformed, then the products run as one parallel job over (ξ, panel, row tile) (plenty of
/// items even for a single block of tiles), then the outputs are transformed back.
fn convolve_in_phases(
    x: &[f32],
    cin: usize,
    tl: &Tiles,
    u: &[f32],
    ps: &[Panel],
    cout: usize,
    y: SharedMut,
) {
    let (e, count, cout_pad) = (tl.elems(), tl.count, round16(cout));
    let mut v = uninit_vec(e * count * cin);
    let mut m = uninit_vec(e * count * cout_pad);
    const CHUNK: usize = 4;
    let chunks = count.div_ceil(CHUNK);
    let range = |i: usize| (i * CHUNK, ((i + 1) * CHUNK).min(count));
    let vp = SharedMut(v.as_mut_ptr());
    crate::par::for_each_sized(chunks, v.len(), |i| {
        let (t0, t1) = range(i);
        input_tiles(x, cin, tl, t0, t1, vp, 0, count * cin);
    });
    let mut items = Vec::new();
    for xi in 0..e {
        for (pi, p) in ps.iter().enumerate() {
            let mr = microkernel::row_tile_height(p.nv);
            for m0 in (0..count).step_by(mr) {
                items.push((xi, pi, m0));
            }
        }
    }
    let (per, mp) = (cin * cout_pad, SharedMut(m.as_mut_ptr()));
    crate::par::for_each(items.len(), |i| {
        let (xi, pi, m0) = items[i];
        let ub = &u[xi * per..(xi + 1) * per];
        // SAFETY: items write disjoint (ξ, rows, panel) blocks of m.
        unsafe {
            gemm_row_tile(
                &v,
                cin,
                ub,
                ps[pi],
                xi * count,
                m0,
                count,
                cout_pad,
                0,
                mp.get(),
            )
        };
    });
    crate::par::for_each_sized(chunks, m.len(), |i| {
        let (t0, t1) = range(i);
        output_tiles(&m[t0 * cout_pad..], cout, cout_pad, tl, t0, t1, count, y);
    });
}

/// One row tile of the product GEMM of one ξ: rows `first + m0 ..` (of `rows` in all from
/// `first`) of `V` (`cin` wide) times the ξ block `ub` of U, panel `p`, into the same rows of
/// `M` at `m` (`ld` wide, column 0 = output channel `c_lo`: a block of the output channels).
///
/// # Safety
/// The rows and panel columns must lie inside `v`, `ub` and the buffer behind `m`, and no one
/// else may write them meanwhile.
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn gemm_row_tile(
    v: &[f32],
    cin: usize,
    ub: &[f32],
    p: Panel,
    first: usize,
    m0: usize,
    rows: usize,
    ld: usize,
    c_lo: usize,
    m: *mut f32,
) {
    let mr = microkernel::row_tile_height(p.nv);
    let nb = p.nv * LANES;
    let n = mr.min(rows - m0);
    let (mut ar, mut cr) = ([0usize; 12], [0usize; 12]);
    for r in 0..mr {
        let row = first + m0 + r.min(n - 1);
        ar[r] = row * cin;
        cr[r] = row * ld + p.c0 - c_lo;
    }
    let t = RowTile {
        a: v,
        a_rows: &ar[..mr],
        taps: &[0],
        kc: cin,
        b: &ub[p.off..p.off + cin * nb],
        ldb: nb,
        c_rows: &cr[..mr],
        rows: n,
        accumulate: false,
        border: None,
    };
    // SAFETY: the caller's contract.
    unsafe { microkernel::row_tile(&t, p.nv, m) };
}

/// The `elems` products of a block: `M[ξ][r] = V[ξ][r] · U[ξ]` for the block's `rows` tiles
/// (`ld_t` rows per ξ in the scratch), panel by panel so each U panel stays in cache across
/// the row tiles. U is `u_cols` wide; `m` holds the panels' columns `c_lo ..` in rows `ld`
/// wide (all of U's columns: `ld = u_cols`, `c_lo = 0`).
#[allow(clippy::too_many_arguments)]
pub(super) fn block_gemms(
    v: &[f32],
    cin: usize,
    u: &[f32],
    u_cols: usize,
    ps: &[Panel],
    elems: usize,
    rows: usize,
    ld_t: usize,
    m: &mut [f32],
    ld: usize,
    c_lo: usize,
) {
    let per = cin * u_cols;
    assert!(v.len() >= elems * ld_t * cin && m.len() >= elems * ld_t * ld);
    assert!(ps
        .iter()
        .all(|p| p.c0 >= c_lo && p.c0 + p.nv * LANES <= c_lo + ld));
    for xi in 0..elems {
        let ub = &u[xi * per..(xi + 1) * per];
        for p in ps {
            for m0 in (0..rows).step_by(microkernel::row_tile_height(p.nv)) {
                // SAFETY: rows xi·ld_t + m0 .. of the block lie inside v and m, and the
                // panel's columns inside m's `ld` from `c_lo` (asserted).
                unsafe {
                    gemm_row_tile(
                        v,
                        cin,
                        ub,
                        *p,
                        xi * ld_t,
                        m0,
                        rows,
                        ld,
                        c_lo,
                        m.as_mut_ptr(),
                    )
                };
            }
        }
    }
}

/// Transformed input tiles `t0..t1`: element ξ of tile t goes to
/// `v + (t − first)·cin + ξ·stride`; those rows are this call's.
#[allow(clippy::too_many_arguments)]
fn input_tiles(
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
    assert!(x.len() >= tl.n * tl.h * tl.w * cin);
    #[cfg(target_arch = "x86_64")]
    for t in t0..t1 {
        let (b, oy, ox) = tl.origin(t);
        // Tile elements in the zero padding read the zero row.
        let side = tl.m + 2;
        let mut p = [zero.as_ptr(); 36];
        for i in 0..side {
            // Wrapping: rows and columns above or left of the input land far outside.
            let y = (oy + i).wrapping_sub(tl.pad);
            if y < tl.h {
                for j in 0..side {
                    let xx = (ox + j).wrapping_sub(tl.pad);
                    if xx < tl.w {
                        p[i * side + j] =
                            x.as_ptr().wrapping_add(((b * tl.h + y) * tl.w + xx) * cin);
                    }
                }
            }
        }
        // SAFETY: Winograd runs only with AVX-512 (`enabled`); every source row holds cin
        // floats; the destination rows are the caller's.
        unsafe {
            let dst = v.get().add((t - first) * cin);
            if tl.m == 2 {
                let p: &[*const f32; 16] = p[..16].try_into().expect("16 pointers");
                avx512::input_tile(p, cin, dst, stride)
            } else {
                avx512::input_tile_f4(&p, cin, dst, stride)
            }
        };
    }
}

/// Output tiles `t0..t1` from the block's products `m` (element ξ of tile t at
/// `(ξ·ld_t + t − t0)·ld`) into the NHWC output behind `y`, dropping pixels past the map edge.
#[allow(clippy::too_many_arguments)]
fn output_tiles(
    m: &[f32],
    cout: usize,
    ld: usize,
    tl: &Tiles,
    t0: usize,
    t1: usize,
    ld_t: usize,
    y: SharedMut,
) {
    assert!(m.len() >= ((tl.elems() - 1) * ld_t + t1 - t0) * ld);
    #[cfg(target_arch = "x86_64")]
    for t in t0..t1 {
        let (b, oy, ox) = tl.origin(t);
        let mt = tl.m;
        let mut dst = [std::ptr::null_mut::<f32>(); 16];
        for (k, d) in dst[..mt * mt].iter_mut().enumerate() {
            let (yy, xx) = (oy + k / mt, ox + k % mt);
            if yy < tl.ho && xx < tl.wo {
                *d = y.get().wrapping_add(((b * tl.ho + yy) * tl.wo + xx) * cout);
            }
        }
        // SAFETY: AVX-512 (`enabled`); the product rows lie inside m (asserted); each output
        // pixel belongs to exactly one tile.
        unsafe {
            let src = m.as_ptr().add((t - t0) * ld);
            if mt == 2 {
                let dst: &[*mut f32; 4] = dst[..4].try_into().expect("4 pointers");
                avx512::output_tile(src, ld_t * ld, cout, dst)
            } else {
                avx512::output_tile_f4(src, ld_t * ld, cout, &dst)
            }
        };
    }
}

/// `D[ξ][t][co] = (A dy_t Aᵀ)[ξ]` for tiles `t0..t1` into the buffer behind `d`: row
/// `(t − first)·ld + ξ·xi_stride`, `ld` floats, zero in padded columns; output pixels past the
/// map edge count as zero gradient. Those rows are this call's.
#[allow(clippy::too_many_arguments)]
fn output_grad_tiles(
    dy: &[f32],
    cout: usize,
    ld: usize,
    tl: &Tiles,
    t0: usize,
    t1: usize,
    d: SharedMut,
    first: usize,
    xi_stride: usize,
) {
    let zero = vec![0f32; cout];
    assert!(dy.len() >= tl.n * tl.ho * tl.wo * cout);
    #[cfg(target_arch = "x86_64")]
    for t in t0..t1 {
        let (b, oy, ox) = tl.origin(t);
        let mt = tl.m;
        let mut src = [zero.as_ptr(); 16];
        for (k, s) in src[..mt * mt].iter_mut().enumerate() {
            let (yy, xx) = (oy + k / mt, ox + k % mt);
            if yy < tl.ho && xx < tl.wo {
                *s = dy
                    .as_ptr()
                    .wrapping_add(((b * tl.ho + yy) * tl.wo + xx) * cout);
            }
        }
        // SAFETY: AVX-512 (`enabled`); sources hold cout floats; the ld columns of row (ξ, t)
        // lie inside the caller's buffer.
        unsafe {
            let dst = d.get().add((t - first) * ld);
            if mt == 2 {
                let src: &[*const f32; 4] = src[..4].try_into().expect("4 pointers");
                avx512::output_grad_tile(src, cout, ld, dst, xi_stride)
            } else {
                avx512::output_grad_tile_f4(&src, cout, ld, dst, xi_stride)
            }
        };
    }
}
