//! Packed forward weights kept across calls for weights that cannot change: plain (non-`Var`)
//! tensors, as loaded from a model file for inference. Repacking every call costs as much as
//! the convolution itself for small maps at batch 1.
//!
//! A cached entry is keyed by the tensor's id (never reused in a process) and the packed element
//! type (f32, or bf16 bits for the bf16 inference path), and checked against a
//! fingerprint of 64 sampled values, so weights written in place through a shared storage (a
//! detached `Var` that is later updated) are repacked. `ZSEL_KERNELS_NO_WEIGHT_CACHE` disables it.

use crate::gemm::Panel;
use candle_core::TensorId;
use std::any::{Any, TypeId};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// Packed weights as the B operand of a forward GEMM, elements of type `T` (f32, or bf16 bits).
pub type PackedOf<T> = Arc<(Vec<T>, Vec<Panel>)>;

/// Total bytes kept before the cache is emptied (128 MiB).
const MAX_BYTES: usize = 128 << 20;

/// One cached packing: weight fingerprint, packing geometry, bytes, the packed weights.
type Entry = (u64, usize, usize, Arc<dyn Any + Send + Sync>);

#[derive(Default)]
struct Cache {
    /// Keyed by tensor and packing kind (element type and marker), so f32, bf16 and Winograd
    /// packings of one tensor coexist.
    entries: HashMap<(TensorId, TypeId), Entry>,
    bytes: usize,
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
/// `pack` on a miss; one entry per element type `T`.
pub fn get_or_pack<T: Send + Sync + 'static>(
    id: TensorId,
    shape_key: usize,
    w: &[f32],
    pack: impl FnOnce() -> (Vec<T>, Vec<Panel>),
) -> PackedOf<T> {
    get_or_pack_kind::<T, T>(id, shape_key, w, pack)
}

/// [`get_or_pack`] for a packing told apart from the others of the same element type by the
/// marker type `K` (e.g. Winograd-domain weights next to the direct f32 packing).
pub fn get_or_pack_kind<T: Send + Sync + 'static, K: 'static>(
    id: TensorId,
    shape_key: usize,
    w: &[f32],
    pack: impl FnOnce() -> (Vec<T>, Vec<Panel>),
) -> PackedOf<T> {
    let fp = fingerprint(w);
    let key = (id, TypeId::of::<(T, K)>());
    if let Some((f, k, _, p)) = cache().lock().expect("weight cache").entries.get(&key) {
        if *f == fp && *k == shape_key {
            if let Ok(p) = p.clone().downcast::<(Vec<T>, Vec<Panel>)>() {
                return p;
            }
        }
    }
    let packed: PackedOf<T> = Arc::new(pack());
    let bytes = std::mem::size_of_val(packed.0.as_slice());
    let mut c = cache().lock().expect("weight cache");
    if c.bytes + bytes > MAX_BYTES {
        c.entries.clear();
        c.bytes = 0;
    }
    c.bytes += bytes;
    let any: Arc<dyn Any + Send + Sync> = packed.clone();
    if let Some((_, _, old, _)) = c.entries.insert(key, (fp, shape_key, bytes, any)) {
        c.bytes -= old;
    }
    packed
}
