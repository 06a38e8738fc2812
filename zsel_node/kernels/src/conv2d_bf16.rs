//! bf16 inference convolution: the f32 forward's direct GEMM (input read in place through row
//! offsets, implicit zero padding) with the input rounded to bf16 once per call and the weights
//! packed to bf16 pairs once per tensor (kept by `weight_cache`), products accumulated in f32;
//! and the two gradients of the mixed-precision training option the same way.

pub use crate::bf16_convert::rows_to_bf16;
use crate::bf16_convert::{uninit, SharedMutU16};
use crate::conv2d::ConvGeom;
use crate::gemm::{panels, Panel};
use crate::layout::{round16, Nhwc, SharedMut};
use crate::microkernel::{pixel_tile_height, row_tile_height, LANES};
use crate::microkernel_bf16::{self as mk, BorderBf16, PixelTileBf16, RowTileBf16};

/// Forward convolution in bf16: NHWC f32 `x`, OIHW f32 `w` → NHWC f32 output; packed bf16
/// weights are reused from the cache under `cache_key` when given.
pub fn forward(
    x: &[f32],
    w: &[f32],
    g: ConvGeom,
    cache_key: Option<candle_core::TensorId>,
) -> Vec<f32> {
    forward_keeping_input(x, w, g, cache_key).0
}

/// [`forward`], also returning the input rounded to bf16 (channels padded to even, as
/// [`backward_weight`] takes it).
pub fn forward_keeping_input(
    x: &[f32],
    w: &[f32],
    g: ConvGeom,
    cache_key: Option<candle_core::TensorId>,
) -> (Vec<f32>, Vec<u16>) {
    let Nhwc {
        n,
        h,
        w: wd,
        c: cin,
    } = g.x;
    // Channels padded to even so that bf16 pairs never straddle two taps.
    let cin2 = cin + cin % 2;
    let xb = rows_to_bf16(x, cin, cin2);
    let (p, s) = (g.pad as isize, g.stride as isize);
    let (ho, wo) = (g.ho(), g.wo());
    let khw = g.kh * g.kw;
    let cout_pad = round16(g.cout);
    let taps: Vec<usize> = (0..khw)
        .map(|t| ((t / g.kw) * wd + t % g.kw) * cin2)
        .collect();
    let taps_yx: Vec<(isize, isize)> = (0..khw)
        .map(|t| ((t / g.kw) as isize, (t % g.kw) as isize))
        .collect();
    let m = n * ho * wo;
    let mut a_rows = Vec::with_capacity(m);
    let mut rows_yx = Vec::with_capacity(if p > 0 { m } else { 0 });
    for b in 0..n {
        for oy in 0..ho as isize {
            for ox in 0..wo as isize {
                let (y0, x0) = (oy * s - p, ox * s - p);
                let off = ((b * h) as isize + y0) * wd as isize + x0;
                // Border rows may wrap below zero; their outside taps read the zero row.
                a_rows.push((off * cin2 as isize) as usize);
                if p > 0 {
                    rows_yx.push((y0, x0));
                }
            }
        }
    }
    let zero = vec![0u16; if p > 0 { cin2 } else { 0 }];
    let border = (p > 0).then(|| BorderBf16 {
        h,
        w: wd,
        row_yx: &rows_yx,
        tap_yx: &taps_yx,
        zero: &zero,
    });
    let pack = || pack_weights(w, g.cout, cin, cin2, khw);
    let packed = match cache_key {
        Some(id) => crate::weight_cache::get_or_pack(id, khw * cin2 * g.cout, w, pack),
        None => std::sync::Arc::new(pack()),
    };
    let c_rows: Vec<usize> = (0..m).map(|i| i * cout_pad).collect();
    let mut y = crate::layout::uninit_vec(m * cout_pad);
    row_gemm(
        &xb, &a_rows, &taps, cin2, &packed.0, &packed.1, &mut y, &c_rows, border,
    );
    (crate::conv2d::compact_channels(y, m, cout_pad, g.cout), xb)
}

/// Input gradient in bf16 (mixed-precision training): NHWC bf16 `dyb` (output dims, channels
/// padded to even as by [`rows_to_bf16`]), OIHW f32 `w` → NHWC f32 gradient of the input; the
/// f32 path's parity classes with `dyb` read in place, the class weights packed to bf16 pairs.
pub fn backward_input(dyb: &[u16], w: &[f32], g: ConvGeom) -> Vec<f32> {
    let Nhwc {
        n,
        h,
        w: wd,
        c: cin,
    } = g.x;
    let (ho, wo) = (g.ho(), g.wo());
    let (cout, khw) = (g.cout, g.kh * g.kw);
    let cout2 = cout + cout % 2;
    let classes = crate::conv2d::parity_classes(g);
    // Weights rounded once (vectorized), then gathered into each class's packing.
    let wb = rows_to_bf16(w, w.len(), w.len());
    // dy is read in place: taps that fall outside it read zeros (implicit padding).
    let zero = vec![0u16; cout2];
    let cin_pad = round16(cin);
    // Pixels of a parity class without taps get no contribution and must read zero.
    let covered = classes.len() == g.stride.min(h) * g.stride.min(wd);
    let mut dx = if covered {
        crate::layout::uninit_vec(n * h * wd * cin_pad)
    } else {
        vec![0f32; n * h * wd * cin_pad]
    };
    for cl in &classes {
        let taps: Vec<usize> = cl
            .taps
            .iter()
            .map(|&(_, dh, dw)| ((dh * wo as i64 + dw) * cout2 as i64) as usize)
            .collect();
        let taps_yx: Vec<(isize, isize)> = cl
            .taps
            .iter()
            .map(|&(_, dh, dw)| (dh as isize, dw as isize))
            .collect();
        let tap_idx: Vec<usize> = cl.taps.iter().map(|t| t.0).collect();
        // B row ti·cout2 + co, column ci: w[co, ci, tap].
        let (packed, ps) = pack_b(&wb, tap_idx.len() * cout2, cin_pad, cin, |k| {
            let (ti, co) = (k / cout2, k % cout2);
            (co < cout).then_some((co * cin * khw + tap_idx[ti], khw))
        });
        let (na, nb) = (
            (h - cl.ry).div_ceil(g.stride),
            (wd - cl.rx).div_ceil(g.stride),
        );
        let mut a_rows = Vec::with_capacity(n * na * nb);
        let mut rows_yx = Vec::with_capacity(n * na * nb);
        let mut c_rows = Vec::with_capacity(n * na * nb);
        for b in 0..n {
            for a in 0..na {
                for bb in 0..nb {
                    a_rows.push(((b * ho + a) * wo + bb) * cout2);
                    rows_yx.push((a as isize, bb as isize));
                    c_rows.push(
                        ((b * h + a * g.stride + cl.ry) * wd + bb * g.stride + cl.rx) * cin_pad,
                    );
                }
            }
        }
        let border = BorderBf16 {
            h: ho,
            w: wo,
            row_yx: &rows_yx,
            tap_yx: &taps_yx,
            zero: &zero,
        };
        row_gemm(
            dyb,
            &a_rows,
            &taps,
            cout2,
            &packed,
            &ps,
            &mut dx,
            &c_rows,
            Some(border),
        );
    }
    crate::conv2d::compact_channels(dx, n * h * wd, cin_pad, cin)
}

/// Packs a `k` × `n_pad` B operand (`k` even) as bf16 pairs in the panels of
/// [`crate::gemm::panels`], gathered from `src`: row `kk` is `src[base + j·stride]` for columns
/// `j < n_valid` when `row(kk)` is `Some((base, stride))`, zero otherwise. Writes are
/// sequential; items are (panel, block of pair rows).
fn pack_b(
    src: &[u16],
    k: usize,
    n_pad: usize,
    n_valid: usize,
    row: impl Fn(usize) -> Option<(usize, usize)> + Sync,
) -> (Vec<u16>, Vec<Panel>) {
    debug_assert!(k.is_multiple_of(2));
    let ps = panels(n_pad, k);
    // Every value is written below (zeros included).
    let mut buf = uninit(k * n_pad);
    let base = SharedMutU16(buf.as_mut_ptr());
    // One item per (panel, block of 64 pair rows).
    const KB: usize = 64;
    let blocks = (k / 2).div_ceil(KB).max(1);
    crate::par::for_each_sized(ps.len() * blocks, k * n_pad, |i| {
        let (p, blk) = (ps[i / blocks], i % blocks);
        let nb = p.nv * LANES;
        let (q0, q1) = (blk * KB, ((blk + 1) * KB).min(k / 2));
        // SAFETY: pair rows q0..q1 of panel p belong to this item only.
        let dst = unsafe {
            std::slice::from_raw_parts_mut(base.get().add(p.off + q0 * 2 * nb), (q1 - q0) * 2 * nb)
        };
        let valid = n_valid.saturating_sub(p.c0).min(nb);
        for q in q0..q1 {
            let out = &mut dst[(q - q0) * 2 * nb..(q - q0 + 1) * 2 * nb];
            for (half, r) in [row(2 * q), row(2 * q + 1)].into_iter().enumerate() {
                match r {
                    Some((b0, st)) => {
                        let b0 = b0 + p.c0 * st;
                        for j in 0..valid {
                            out[2 * j + half] = src[b0 + j * st];
                        }
                        for j in valid..nb {
                            out[2 * j + half] = 0;
                        }
                    }
                    None => (0..nb).for_each(|j| out[2 * j + half] = 0),
                }
            }
        }
    });
    (buf, ps)
}

/// Packs OIHW f32 weights as the bf16 B operand: reduction row `t·cin2 + ci` (zero for the pad
/// channel `ci = cin`), column `co` (zero beyond `cout`), in the pair layout of
/// [`crate::microkernel_bf16`].
fn pack_weights(
    w: &[f32],
    cout: usize,
    cin: usize,
    cin2: usize,
    khw: usize,
) -> (Vec<u16>, Vec<Panel>) {
    // Rounded once (vectorized), then gathered: row t·cin2 + ci is w[·, ci, t] (stride cin·khw).
    let wb = rows_to_bf16(w, w.len(), w.len());
    pack_b(&wb, khw * cin2, round16(cout), cout, |kk| {
        let (t, ci) = (kk / cin2, kk % cin2);
        (ci < cin).then_some((ci * khw + t, cin * khw))
    })
}

/// `C[c_rows[m] + j] = Σ_t Σ_i A[a_rows[m] + taps[t] + i] · B[t·kc + i, j]` (A, B bf16; C f32)
/// over all rows and packed columns, tiles spread over the worker pool.
#[allow(clippy::too_many_arguments)]
fn row_gemm(
    a: &[u16],
    a_rows: &[usize],
    taps: &[usize],
    kc: usize,
    b: &[u16],
    ps: &[Panel],
    c: &mut [f32],
    c_rows: &[usize],
    border: Option<BorderBf16>,
) {
    let m = a_rows.len();
    if m == 0 {
        return;
    }
    let k = taps.len() * kc;
    let mut items = Vec::new();
    for (pi, p) in ps.iter().enumerate() {
        for m0 in (0..m).step_by(row_tile_height(p.nv)) {
            items.push((pi, m0));
        }
    }
    let cp = SharedMut(c.as_mut_ptr());
    let c_len = c.len();
    let run = |&(pi, m0): &(usize, usize)| {
        let p = ps[pi];
        let mr = row_tile_height(p.nv);
        let rows = mr.min(m - m0);
        let mut ar = [0usize; 12];
        let mut cr = [0usize; 12];
        let mut yx = [(0isize, 0isize); 12];
        for r in 0..mr {
            let src = m0 + r.min(rows - 1);
            ar[r] = a_rows[src];
            cr[r] = c_rows[src] + p.c0;
            if let Some(bd) = &border {
                yx[r] = bd.row_yx[src];
            }
            debug_assert!(cr[r] + p.nv * LANES <= c_len);
        }
        let tile = RowTileBf16 {
            a,
            a_rows: &ar[..mr],
            taps,
            kc,
            b: &b[p.off..p.off + k * p.nv * LANES],
            ldb: p.nv * LANES,
            c_rows: &cr[..mr],
            rows,
            border: border.map(|bd| BorderBf16 {
                row_yx: &yx[..mr],
                ..bd
            }),
        };
        // SAFETY: rows and columns of each tile are disjoint, offsets are inside the buffers.
        unsafe { mk::row_tile(&tile, p.nv, cp.get()) };
    };
    // Half the instructions of the f32 GEMM per flop: the same work threshold in f32 terms.
    if items.len() * k * 8 < 1 << 16 {
        items.iter().for_each(run);
    } else {
        crate::par::for_each(items.len(), |i| run(&items[i]));
    }
}

/// Weight gradient in bf16 (mixed-precision training): NHWC bf16 `xb` (the input, channels
/// padded to even), NHWC bf16 `dyb` (output dims, channels padded to even; both as by
/// [`rows_to_bf16`]) → OIHW f32 gradient. The reduction
/// runs over pairs of horizontally adjacent output pixels: `dy` is packed as pixel pairs, and
/// the zero-padded input as pairs `(x[col], x[col + stride])`, so each 32-bit A load holds the
/// two pixels' values of one (tap, channel) row. A row with an odd number of pixels pairs its
/// last one with a zero `dy`.
pub fn backward_weight(xb: &[u16], dyb: &[u16], g: ConvGeom) -> Vec<f32> {
    let Nhwc {
        n,
        h,
        w: wd,
        c: cin,
    } = g.x;
    let (p, s) = (g.pad, g.stride);
    let (ho, wo) = (g.ho(), g.wo());
    let (hp, wp) = (h + 2 * p, wd + 2 * p);
    let (cout, khw) = (g.cout, g.kh * g.kw);
    let (cout2, cout_pad) = (cout + cout % 2, round16(cout));
    let cin2 = cin + cin % 2;
    // Pair-interleaved padded input, zero outside (and in the slack the tiles read past).
    const SLACK: usize = 16;
    let body = n * hp * wp * cin;
    let mut xa: Vec<u32> = uninit(body + SLACK);
    xa[body..].fill(0);
    let xp = SharedMutU32(xa.as_mut_ptr());
    let px = |col: usize| col.checked_sub(p).filter(|&c| c < wd);
    let zero = vec![0u16; cin];
    crate::par::for_each_sized(n * hp, body, |row| {
        let (b, y) = (row / hp, row % hp);
        // SAFETY: padded row `row` belongs to this item only.
        let out = unsafe { std::slice::from_raw_parts_mut(xp.get().add(row * wp * cin), wp * cin) };
        let Some(iy) = y.checked_sub(p).filter(|&iy| iy < h) else {
            out.fill(0);
            return;
        };
        let src = |col: usize| match px(col) {
            Some(ix) => &xb[((b * h + iy) * wd + ix) * cin2..][..cin],
            None => &zero[..],
        };
        for col in 0..wp {
            let o = &mut out[col * cin..(col + 1) * cin];
            for ((d, &lo), &hi) in o.iter_mut().zip(src(col)).zip(src(col + s)) {
                *d = lo as u32 | (hi as u32) << 16;
            }
        }
    });
    // dy as pixel pairs per output row, and where each pair starts in the padded input.
    let wq = wo.div_ceil(2);
    let q_len = n * ho * wq;
    let mut db: Vec<u32> = uninit(q_len * cout_pad);
    let dp = SharedMutU32(db.as_mut_ptr());
    let zero = vec![0u16; cout];
    crate::par::for_each_sized(n * ho, q_len * cout_pad, |row| {
        // SAFETY: pair row block `row` belongs to this item only.
        let out = unsafe {
            std::slice::from_raw_parts_mut(dp.get().add(row * wq * cout_pad), wq * cout_pad)
        };
        let pixel = |x: usize| match x < wo {
            true => &dyb[(row * wo + x) * cout2..(row * wo + x) * cout2 + cout],
            false => &zero[..],
        };
        for qx in 0..wq {
            let o = &mut out[qx * cout_pad..(qx + 1) * cout_pad];
            for ((d, &lo), &hi) in o.iter_mut().zip(pixel(2 * qx)).zip(pixel(2 * qx + 1)) {
                *d = lo as u32 | (hi as u32) << 16;
            }
            o[cout..].fill(0);
        }
    });
    let mut k_base = Vec::with_capacity(q_len);
    for b in 0..n {
        for oy in 0..ho {
            for qx in 0..wq {
                k_base.push(((b * hp + oy * s) * wp + 2 * qx * s) * cin);
            }
        }
    }
    let groups: Vec<(usize, usize, usize)> = (0..khw)
        .map(|t| (t * cin, ((t / g.kw) * wp + t % g.kw) * cin, cin))
        .collect();
    let mut cbuf = crate::layout::uninit_vec(khw * cin * cout_pad);
    pixel_gemm(&xa, &k_base, &groups, &db, cout_pad, &mut cbuf);
    crate::conv2d::oihw_from_tap_major(&cbuf, cout, cin, khw)
}

/// A raw `u32` output pointer shared by threads writing disjoint parts of one buffer.
#[derive(Clone, Copy)]
struct SharedMutU32(*mut u32);
impl SharedMutU32 {
    fn get(&self) -> *mut u32 {
        self.0
    }
}
// SAFETY: users only write disjoint regions from different threads.
unsafe impl Send for SharedMutU32 {}
// SAFETY: as above.
unsafe impl Sync for SharedMutU32 {}

/// Weight-gradient GEMM over pixel pairs (see [`PixelTileBf16`]): `C[(row0 + r)·n_pad + j] =
/// Σ_q A[k_base[q] + a_off(row0 + r)] · B[q·n_pad + j]`, rows in groups sharing one tap
/// (`(first C row, A offset, count)`), the reduction blocked so B blocks stay in cache.
fn pixel_gemm(
    a: &[u32],
    k_base: &[usize],
    row_groups: &[(usize, usize, usize)],
    b: &[u32],
    n_pad: usize,
    c: &mut [f32],
) {
    let kn = k_base.len();
    let ps = panels(n_pad, 0);
    let mut items = Vec::new();
    for p in &ps {
        let mr = pixel_tile_height(p.nv);
        for &(row0, a_off, count) in row_groups {
            for r0 in (0..count).step_by(mr) {
                items.push((*p, mr, row0 + r0, a_off + r0, mr.min(count - r0)));
            }
        }
    }
    let cp = SharedMut(c.as_mut_ptr());
    // Pairs per block (the f32 GEMM's 1024 pixels).
    const KB: usize = 512;
    for k0 in (0..kn.max(1)).step_by(KB) {
        let k1 = (k0 + KB).min(kn);
        let run = |&(p, mr, row, a_off, rows): &(Panel, usize, usize, usize, usize)| {
            let tile = PixelTileBf16 {
                a,
                k_base: &k_base[k0..k1],
                a_off,
                b: &b[k0 * n_pad + p.c0..],
                ldb: n_pad,
                ldc: n_pad,
                rows,
                accumulate: k0 > 0,
            };
            // SAFETY: tiles write disjoint C regions; A has slack for the tile height.
            unsafe { mk::pixel_tile(&tile, p.nv, mr, cp.get().add(row * n_pad + p.c0)) };
        };
        crate::par::for_each(items.len(), |i| run(&items[i]));
    }
}
