//! Multithreaded drivers around the microkernel tiles: packing of the B operand into column
//! panels and the split of a problem into tiles run on candle's worker pool.

use crate::layout::SharedMut;
use crate::microkernel::{self, PixelTile, RowTile, LANES};

/// A column panel of the packed B operand: columns `c0 .. c0 + 16·nv`, stored k-major at `off`.
#[derive(Clone, Copy, Debug)]
pub struct Panel {
    pub c0: usize,
    pub nv: usize,
    pub off: usize,
}

/// Splits `n_pad` (a multiple of 16) columns into panels of 64, then 32, then 16 columns.
pub fn panels(n_pad: usize, k: usize) -> Vec<Panel> {
    let mut out = Vec::new();
    let mut c0 = 0;
    while c0 < n_pad {
        let left = n_pad - c0;
        let nv = if left >= 64 {
            4
        } else if left >= 32 {
            2
        } else {
            1
        };
        out.push(Panel {
            c0,
            nv,
            off: c0 * k,
        });
        c0 += nv * LANES;
    }
    out
}

/// Packs B (`k` × `n_pad`) into the panels of [`panels`]: `f(kk, j0, row)` fills `row` with
/// `B[kk, j0 .. j0 + row.len()]` (every entry, padded columns included).
pub fn pack_b(
    k: usize,
    n_pad: usize,
    f: impl Fn(usize, usize, &mut [f32]) + Sync,
) -> (Vec<f32>, Vec<Panel>) {
    let ps = panels(n_pad, k);
    // Every entry is written below (padded columns get f's value too).
    let mut buf = crate::layout::uninit_vec(k * n_pad);
    let base = SharedMut(buf.as_mut_ptr());
    // One item per (panel, block of 64 rows).
    const KB: usize = 64;
    let blocks = k.div_ceil(KB).max(1);
    crate::par::for_each_sized(ps.len() * blocks, k * n_pad, |i| {
        let (p, blk) = (ps[i / blocks], i % blocks);
        let nb = p.nv * LANES;
        let (k0, k1) = (blk * KB, ((blk + 1) * KB).min(k));
        // SAFETY: rows k0..k1 of panel p belong to this item only.
        let dst = unsafe {
            std::slice::from_raw_parts_mut(base.get().add(p.off + k0 * nb), (k1 - k0) * nb)
        };
        for kk in k0..k1 {
            f(kk, p.c0, &mut dst[(kk - k0) * nb..(kk - k0 + 1) * nb]);
        }
    });
    (buf, ps)
}

/// Implicit zero padding of a convolution's unpadded `h × w` input (see
/// [`microkernel::Border`]): the (y, x) of every GEMM row and the (dy, dx) of every tap.
pub struct Bounds<'a> {
    pub h: usize,
    pub w: usize,
    pub rows_yx: &'a [(isize, isize)],
    pub taps_yx: &'a [(isize, isize)],
    /// At least `kc` zeros.
    pub zero: &'a [f32],
}

/// `C[c_rows[m] + j] = Σ_t Σ_i A[a_rows[m] + taps[t] + i] · B[t·kc + i, j]` for all rows `m` and
/// packed columns `j`, tiles spread over the worker pool; with `bounds`, taps outside the
/// input read zeros.
#[allow(clippy::too_many_arguments)]
pub fn row_gemm(
    a: &[f32],
    a_rows: &[usize],
    taps: &[usize],
    kc: usize,
    b: &[f32],
    ps: &[Panel],
    c: &mut [f32],
    c_rows: &[usize],
    bounds: Option<&Bounds>,
) {
    let m = a_rows.len();
    if m == 0 {
        return;
    }
    let k = taps.len() * kc;
    let mut items = Vec::new();
    for (pi, p) in ps.iter().enumerate() {
        let mr = microkernel::row_tile_height(p.nv);
        for m0 in (0..m).step_by(mr) {
            items.push((pi, m0));
        }
    }
    let cp = SharedMut(c.as_mut_ptr());
    let c_len = c.len();
    let run = |&(pi, m0): &(usize, usize)| {
        let p = ps[pi];
        let mr = microkernel::row_tile_height(p.nv);
        let rows = mr.min(m - m0);
        let mut ar = [0usize; 12];
        let mut cr = [0usize; 12];
        let mut yx = [(0isize, 0isize); 12];
        for r in 0..mr {
            let src = m0 + r.min(rows - 1);
            ar[r] = a_rows[src];
            cr[r] = c_rows[src] + p.c0;
            if let Some(bd) = bounds {
                yx[r] = bd.rows_yx[src];
            }
            debug_assert!(cr[r] + p.nv * LANES <= c_len);
        }
        let border = bounds.map(|bd| microkernel::Border {
            h: bd.h,
            w: bd.w,
            row_yx: &yx[..mr],
            tap_yx: bd.taps_yx,
            zero: bd.zero,
        });
        let tile = RowTile {
            a,
            a_rows: &ar[..mr],
            taps,
            kc,
            b: &b[p.off..p.off + k * p.nv * LANES],
            ldb: p.nv * LANES,
            c_rows: &cr[..mr],
            rows,
            accumulate: false,
            border,
        };
        // SAFETY: rows and columns of each tile are disjoint, offsets are inside the buffers.
        unsafe { microkernel::row_tile(&tile, p.nv, cp.get()) };
    };
    if items.len() * k * 16 < 1 << 16 {
        items.iter().for_each(run);
    } else {
        crate::par::for_each(items.len(), |i| run(&items[i]));
    }
}

/// Weight-gradient GEMM: `C[(row0 + r)·ldc + j] = Σ_k A[k_base[k] + a_off(row0 + r)] · B[k·ldb + j]`
/// where rows come in groups sharing one tap (`row_groups`: `(first C row, A offset, count)`).
/// The reduction over `k` (pixels) is blocked so B blocks stay in cache.
#[allow(clippy::too_many_arguments)]
pub fn pixel_gemm(
    a: &[f32],
    k_base: &[usize],
    row_groups: &[(usize, usize, usize)],
    b: &[f32],
    ldb: usize,
    n_pad: usize,
    c: &mut [f32],
    ldc: usize,
) {
    let kn = k_base.len();
    let ps = panels(n_pad, 0);
    let mut items = Vec::new();
    for p in &ps {
        let mr = microkernel::pixel_tile_height(p.nv);
        for &(row0, a_off, count) in row_groups {
            for r0 in (0..count).step_by(mr) {
                items.push((*p, mr, row0 + r0, a_off + r0, mr.min(count - r0)));
            }
        }
    }
    let cp = SharedMut(c.as_mut_ptr());
    const KB: usize = 1024;
    for k0 in (0..kn.max(1)).step_by(KB) {
        let k1 = (k0 + KB).min(kn);
        let run = |&(p, mr, row, a_off, rows): &(Panel, usize, usize, usize, usize)| {
            let tile = PixelTile {
                a,
                k_base: &k_base[k0..k1],
                a_off,
                b: &b[k0 * ldb + p.c0..],
                ldb,
                ldc,
                rows,
                accumulate: k0 > 0,
            };
            // SAFETY: tiles write disjoint C regions; A has slack for the tile height.
            unsafe { microkernel::pixel_tile(&tile, p.nv, mr, cp.get().add(row * ldc + p.c0)) };
        };
        crate::par::for_each(items.len(), |i| run(&items[i]));
    }
}
