//! Work splitting over threads, on candle's own CPU worker pool or on rayon's.
//!
//! Rayon by default: its work stealing stays fast when other processes crowd the cores (measured
//! 2.6 ms vs 15 ms per ResNet9 forward on a loaded 2-core machine). Candle 0.11 runs its own
//! element-wise ops on a spinning barrier pool; `ZSEL_KERNELS_POOL=candle` shares that pool
//! instead, which avoids two pools competing on an otherwise idle machine.

use crate::layout::SharedMut;
use candle_core::utils::barrier_pool;
use std::sync::OnceLock;

/// Whether work goes to rayon rather than candle's pool (`ZSEL_KERNELS_POOL=candle`, read once).
fn use_rayon() -> bool {
    static RAYON: OnceLock<bool> = OnceLock::new();
    *RAYON.get_or_init(|| {
        !std::env::var("ZSEL_KERNELS_POOL").is_ok_and(|v| v.eq_ignore_ascii_case("candle"))
    })
}

/// Runs `f(i)` for every `i < n` on the pool (inline when there is one item or one thread).
pub fn for_each(n: usize, f: impl Fn(usize) + Sync) {
    if n <= 1 || threads() == 1 {
        (0..n).for_each(f);
    } else if use_rayon() {
        use rayon::prelude::*;
        // `&f` is Send because f is Sync; `f` itself need not be Send.
        let f = &f;
        (0..n)
            .into_par_iter()
            .with_max_len(n.div_ceil(8 * threads()).max(1))
            .for_each(f);
    } else {
        barrier_pool().execute_chunked(n, |r| r.for_each(&f));
    }
}

/// [`for_each`] when `work` (floats touched) is worth waking the pool for, else inline.
pub fn for_each_sized(n: usize, work: usize, f: impl Fn(usize) + Sync) {
    if work < PARALLEL_MIN_WORK {
        (0..n).for_each(f);
    } else {
        for_each(n, f);
    }
}

/// Threads that [`for_each`] spreads work over.
pub fn threads() -> usize {
    if use_rayon() {
        rayon::current_num_threads()
    } else {
        barrier_pool().n_workers() + 1
    }
}

/// Below this many floats of work a loop runs on the calling thread: waking the pool costs more.
const PARALLEL_MIN_WORK: usize = 1 << 15;

/// `(0..n).map(f).collect()` computed on the pool when `work` (floats touched) is large enough.
pub fn map_sized<T: Send + Default + Clone>(
    n: usize,
    work: usize,
    f: impl Fn(usize) -> T + Sync,
) -> Vec<T> {
    if work < PARALLEL_MIN_WORK {
        return (0..n).map(f).collect();
    }
    let mut out = vec![T::default(); n];
    let p = out.as_mut_ptr() as usize;
    for_each(n, |i| {
        // SAFETY: each index is written by exactly one call.
        unsafe { *(p as *mut T).add(i) = f(i) };
    });
    out
}

/// Calls `f(chunk_index, chunk)` for consecutive `chunk`-sized pieces of `buf` on the pool
/// (on the calling thread for small buffers).
pub fn chunks_mut(buf: &mut [f32], chunk: usize, f: impl Fn(usize, &mut [f32]) + Sync) {
    let (len, chunk) = (buf.len(), chunk.max(1));
    if len < PARALLEL_MIN_WORK {
        buf.chunks_mut(chunk).enumerate().for_each(|(i, c)| f(i, c));
        return;
    }
    let p = SharedMut(buf.as_mut_ptr());
    for_each(len.div_ceil(chunk), |i| {
        let lo = i * chunk;
        // SAFETY: chunks are disjoint and inside `buf`.
        let s = unsafe { std::slice::from_raw_parts_mut(p.get().add(lo), chunk.min(len - lo)) };
        f(i, s);
    });
}
