//! Work splitting over threads: a small pool in which the calling thread takes part.
//!
//! Candle calls our ops on the caller's thread, op after op, each a few tens of microseconds at
//! batch 1. Handing every op to rayon costs a wake-up of a sleeping worker and a sleep of the
//! caller per op (measured ≈ 190 context switches per ResNet9 forward, 1.45 of 2 CPUs busy).
//! Here the caller works on the items itself while `threads − 1` helpers grab items from the
//! same counter; helpers spin for a short while after a job (`ZSEL_KERNELS_SPIN_US`, default
//! 200 µs) so the next op of the same forward pass finds them awake, then park. Items are taken
//! dynamically, so a helper that the OS deschedules only delays the one chunk it holds.
//!
//! Threads: `ZSEL_KERNELS_THREADS`, else `RAYON_NUM_THREADS`, else the available parallelism.
//! `ZSEL_KERNELS_POOL=rayon` runs the same items on rayon's global pool instead (for comparison).
//! A call made while the pool is busy (from a helper, a nested call or another thread) runs
//! inline on its own thread.

use crate::layout::SharedMut;
use std::any::Any;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicUsize, Ordering::*};
use std::sync::{Mutex, OnceLock};
use std::thread::Thread;
use std::time::{Duration, Instant};

/// Where parallel loops run: our pool (default), rayon's global pool or candle's worker pool
/// (`ZSEL_KERNELS_POOL=rayon|candle`, read once).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Backend {
    Ours,
    Rayon,
    Candle,
}

fn backend() -> Backend {
    static B: OnceLock<Backend> = OnceLock::new();
    *B.get_or_init(|| match std::env::var("ZSEL_KERNELS_POOL") {
        Ok(v) if v.eq_ignore_ascii_case("rayon") => Backend::Rayon,
        Ok(v) if v.eq_ignore_ascii_case("candle") => Backend::Candle,
        _ => Backend::Ours,
    })
}

/// Threads that [`for_each`] spreads work over (the caller included).
pub fn threads() -> usize {
    match backend() {
        Backend::Rayon => rayon::current_num_threads(),
        Backend::Candle => candle_core::utils::barrier_pool().n_workers() + 1,
        Backend::Ours => pool().map_or(1, |p| p.helpers.len() + 1),
    }
}

/// Runs `f(i)` for every `i < n`, spread over the pool (inline when there is one item or one
/// thread). Panics in `f` are re-raised on the caller after every item has finished.
pub fn for_each(n: usize, f: impl Fn(usize) + Sync) {
    crate::alloc_tuning::keep_freed_buffers();
    if n <= 1 {
        (0..n).for_each(f);
        return;
    }
    match backend() {
        Backend::Rayon => {
            use rayon::prelude::*;
            let f = &f;
            (0..n)
                .into_par_iter()
                .with_max_len(n.div_ceil(8 * rayon::current_num_threads()).max(1))
                .for_each(f);
        }
        Backend::Candle => {
            candle_core::utils::barrier_pool().execute_chunked(n, |r| r.for_each(&f));
        }
        Backend::Ours => match pool() {
            Some(p) => p.run(n, &f),
            None => (0..n).for_each(f),
        },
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

/// Below this many floats of work a loop runs on the calling thread: sharing it costs more.
const PARALLEL_MIN_WORK: usize = 1 << 13;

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

/// One parallel loop, living on the caller's stack while helpers work on it.
struct Job<'a> {
    f: &'a (dyn Fn(usize) + Sync),
    n: usize,
    chunk: usize,
    next: AtomicUsize,
    done: AtomicUsize,
    panic: Mutex<Option<Box<dyn Any + Send>>>,
}

impl Job<'_> {
    /// Takes chunks of items until none are left.
    fn work(&self) {
        loop {
            let i0 = self.next.fetch_add(self.chunk, Relaxed);
            if i0 >= self.n {
                return;
            }
            let i1 = (i0 + self.chunk).min(self.n);
            if let Err(e) = catch_unwind(AssertUnwindSafe(|| (i0..i1).for_each(self.f))) {
                self.panic
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .get_or_insert(e);
            }
            self.done.fetch_add(i1 - i0, Release);
        }
    }
}

struct Helper {
    thread: Thread,
    sleeping: AtomicBool,
}

struct Pool {
    helpers: Vec<Helper>,
    /// The job being run (a `*const Job` with its lifetime erased), null between jobs.
    job: AtomicPtr<()>,
    /// Bumped for every job, so helpers notice new work.
    epoch: AtomicUsize,
    /// Helpers currently looking at `job`; the caller waits for 0 before its job goes away.
    in_job: AtomicUsize,
    /// Held by the one caller whose job is running.
    busy: AtomicBool,
    spin: Duration,
}

/// The process-wide pool, started on first use; `None` with one thread.
fn pool() -> Option<&'static Pool> {
    static POOL: OnceLock<Option<&'static Pool>> = OnceLock::new();
    POOL.get_or_init(|| {
        let threads = thread_count();
        if threads <= 1 {
            return None;
        }
        let spin_us = std::env::var("ZSEL_KERNELS_SPIN_US")
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or(200);
        let (tx, rx) = std::sync::mpsc::channel();
        for i in 1..threads {
            let tx = tx.clone();
            let spawned = std::thread::Builder::new()
                .name(format!("zsel-kernels-{i}"))
                .spawn(move || {
                    let pool: &'static Pool = loop {
                        if let Some(Some(p)) = POOL.get() {
                            break p;
                        }
                        std::thread::park();
                    };
                    helper_loop(pool, i - 1);
                });
            match spawned {
                Ok(h) => {
                    let _ = tx.send(h.thread().clone());
                }
                Err(_) => break,
            }
        }
        drop(tx);
        let helpers: Vec<Helper> = rx
            .iter()
            .map(|thread| Helper {
                thread,
                sleeping: AtomicBool::new(false),
            })
            .collect();
        if helpers.is_empty() {
            return None;
        }
        let p: &'static Pool = Box::leak(Box::new(Pool {
            helpers,
            job: AtomicPtr::new(std::ptr::null_mut()),
            epoch: AtomicUsize::new(0),
            in_job: AtomicUsize::new(0),
            busy: AtomicBool::new(false),
            spin: Duration::from_micros(spin_us),
        }));
        Some(p)
    });
    let p = *POOL.get()?;
    // Helpers started before the pool was published wait for it (see above).
    if let Some(p) = p {
        static RELEASED: std::sync::Once = std::sync::Once::new();
        RELEASED.call_once(|| p.helpers.iter().for_each(|h| h.thread.unpark()));
    }
    p
}

fn thread_count() -> usize {
    ["ZSEL_KERNELS_THREADS", "RAYON_NUM_THREADS"]
        .iter()
        .find_map(|k| std::env::var(k).ok()?.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

fn helper_loop(pool: &'static Pool, me: usize) {
    let me = &pool.helpers[me];
    let mut seen = pool.epoch.load(Acquire);
    loop {
        // Spin for new work for a while, then park until a caller unparks us.
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            let e = pool.epoch.load(Acquire);
            if e != seen {
                seen = e;
                break;
            }
            spins = spins.wrapping_add(1);
            if !spins.is_multiple_of(64) || start.elapsed() < pool.spin {
                std::hint::spin_loop();
                continue;
            }
            me.sleeping.store(true, SeqCst);
            if pool.epoch.load(SeqCst) == seen {
                std::thread::park();
            }
            me.sleeping.store(false, SeqCst);
        }
        pool.in_job.fetch_add(1, SeqCst);
        let job = pool.job.load(SeqCst) as *const Job<'static>;
        if !job.is_null() {
            // SAFETY: the caller keeps the job alive until `in_job` drops back to 0, and we
            // raised `in_job` before reading the pointer (both SeqCst), see `Pool::run`.
            unsafe { (*job).work() };
        }
        pool.in_job.fetch_sub(1, SeqCst);
    }
}

impl Pool {
    fn run(&self, n: usize, f: &(dyn Fn(usize) + Sync)) {
        if self
            .busy
            .compare_exchange(false, true, Acquire, Relaxed)
            .is_err()
        {
            // A nested call, a helper's call or another thread's: run it here.
            (0..n).for_each(f);
            return;
        }
        let threads = self.helpers.len() + 1;
        let job = Job {
            f,
            n,
            chunk: (n / (threads * 16)).max(1),
            next: AtomicUsize::new(0),
            done: AtomicUsize::new(0),
            panic: Mutex::new(None),
        };
        self.job.store(&job as *const Job as *mut (), SeqCst);
        self.epoch.fetch_add(1, SeqCst);
        for h in &self.helpers {
            if h.sleeping.load(SeqCst) {
                h.thread.unpark();
            }
        }
        job.work();
        // Items a helper still holds: spin briefly, then yield the core (it may need it).
        let mut spins = 0u32;
        while job.done.load(Acquire) < n {
            spins += 1;
            if spins < 4096 {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        self.job.store(std::ptr::null_mut(), SeqCst);
        while self.in_job.load(SeqCst) != 0 {
            std::hint::spin_loop();
        }
        self.busy.store(false, Release);
        if let Some(e) = job.panic.into_inner().unwrap_or_else(|p| p.into_inner()) {
            resume_unwind(e);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_runs_once_including_nested_calls() {
        for n in [0usize, 1, 2, 3, 17, 1000, 10_007] {
            let hits: Vec<AtomicUsize> = (0..n).map(|_| AtomicUsize::new(0)).collect();
            for_each(n, |i| {
                hits[i].fetch_add(1, Relaxed);
                // A nested loop runs inline and still visits its items once.
                let inner = AtomicUsize::new(0);
                for_each(3, |_| {
                    inner.fetch_add(1, Relaxed);
                });
                assert_eq!(inner.load(Relaxed), 3);
            });
            assert!(hits.iter().all(|h| h.load(Relaxed) == 1), "n = {n}");
        }
    }

    #[test]
    fn a_panic_in_an_item_reaches_the_caller_and_the_pool_keeps_working() {
        let r = catch_unwind(|| {
            for_each(100, |i| {
                if i == 57 {
                    panic!("item 57");
                }
            })
        });
        assert!(r.is_err());
        let sum = AtomicUsize::new(0);
        for_each(100, |i| {
            sum.fetch_add(i, Relaxed);
        });
        assert_eq!(sum.load(Relaxed), 4950);
    }

    #[test]
    fn concurrent_callers_each_get_all_their_items() {
        std::thread::scope(|s| {
            for t in 0..4 {
                s.spawn(move || {
                    for _ in 0..200 {
                        let sum = AtomicUsize::new(0);
                        for_each(64 + t, |i| {
                            sum.fetch_add(i, Relaxed);
                        });
                        let n = 64 + t;
                        assert_eq!(sum.load(Relaxed), n * (n - 1) / 2);
                    }
                });
            }
        });
    }
}
