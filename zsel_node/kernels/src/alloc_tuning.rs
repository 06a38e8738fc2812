//! glibc malloc settings that keep freed activation buffers in the heap for reuse.
//!
//! Every op returns a fresh multi-megabyte `Vec` to candle, which frees it a few ops later. With
//! glibc's defaults the heap top beyond ~2× the (dynamic) mmap threshold is trimmed back to the
//! OS after each pass, so the next forward pass page-faults its buffers in again: measured 3,100
//! page faults per ResNet9 batch-16 forward (≈ 10% of its CPU time) against none once trimming
//! is raised. Applied once, process-wide, when the kernels' thread pool starts, unless
//! `ZSEL_KERNELS_NO_MALLOPT` is set or the program already chose via `MALLOC_*`/`GLIBC_TUNABLES`.

/// Applies the settings (once; later calls do nothing).
pub fn keep_freed_buffers() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let chosen = |k: &str| std::env::var_os(k).is_some();
        if chosen("ZSEL_KERNELS_NO_MALLOPT")
            || chosen("GLIBC_TUNABLES")
            || chosen("MALLOC_TRIM_THRESHOLD_")
            || chosen("MALLOC_MMAP_THRESHOLD_")
        {
            return;
        }
        apply();
    });
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn apply() {
    use std::os::raw::c_int;
    extern "C" {
        fn mallopt(param: c_int, value: c_int) -> c_int;
    }
    const M_TRIM_THRESHOLD: c_int = -1;
    const M_MMAP_THRESHOLD: c_int = -3;
    // Blocks up to 32 MiB (glibc's largest mmap threshold) come from the heap, and up to
    // 512 MiB of free heap top is kept rather than handed back.
    // SAFETY: mallopt only changes allocator parameters; it is thread-safe in glibc.
    unsafe {
        mallopt(M_MMAP_THRESHOLD, 32 << 20);
        mallopt(M_TRIM_THRESHOLD, 512 << 20);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn apply() {}
