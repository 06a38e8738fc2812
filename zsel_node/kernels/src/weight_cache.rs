//! Packed forward weights kept across calls for weights that cannot change: plain (non-`Var`)
//! tensors, as loaded from a model file for inference. Repacking every call costs as much as
//! the convolution itself for small maps at batch 1.
//!
//! A cached entry is keyed by the tensor's id (never reused in a process) and checked against a
//! fingerprint of 64 sampled values, so weights written in place through a shared storage (a
//! detached `Var` that is later updated) are repacked. `ZSEL_KERNELS_NO_WEIGHT_CACHE` disables it.

use crate::gemm::Panel;
use candle_core::TensorId;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// Packed weights as the B operand of the forward GEMM.
pub type Packed = Arc<(Vec<f32>, Vec<Panel>)>;

/// Total floats kept before the cache is emptied (≈ 128 MiB).
const MAX_FLOATS: usize = 32 << 20;

#[derive(Default)]
struct Cache {
    entries: HashMap<TensorId, (u64, usize, Packed)>,
    floats: usize,
}

fn cache() -> &'static Mutex<Cache> {
    static CACHE: OnceLock<Mutex<Cache>> = OnceLock::new();
    CACHE.get_or_init(Default::default)
}

/// Whether caching is allowed (`ZSEL_KERNELS_NO_WEIGHT_CACHE` unset), read once.
pub fn enabled() -> bool {
    static ON: OnceLock<bool> = OnceLock::new();
    *ON.get_or_init(|| std::env::var_os("ZSEL_KERNELS_NO_WEIGHT_CACHE").is_none())
}

/// FNV-1a over the length and 64 evenly spaced values.
fn fingerprint(w: &[f32]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64 ^ w.len() as u64;
    let step = (w.len() / 64).max(1);
    for v in w.iter().step_by(step) {
        h = (h ^ v.to_bits() as u64).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The packed form of `w` for key `id` (and the packing geometry `shape_key`), packing it with
/// `pack` on a miss.
pub fn get_or_pack(
    id: TensorId,
    shape_key: usize,
    w: &[f32],
    pack: impl FnOnce() -> (Vec<f32>, Vec<Panel>),
) -> Packed {
    let fp = fingerprint(w);
    if let Some((f, k, p)) = cache().lock().expect("weight cache").entries.get(&id) {
        if *f == fp && *k == shape_key {
            return p.clone();
        }
    }
    let packed: Packed = Arc::new(pack());
    let mut c = cache().lock().expect("weight cache");
    if c.floats + packed.0.len() > MAX_FLOATS {
        c.entries.clear();
        c.floats = 0;
    }
    c.floats += packed.0.len();
    if let Some((_, _, old)) = c.entries.insert(id, (fp, shape_key, packed.clone())) {
        c.floats -= old.0.len();
    }
    packed
}
