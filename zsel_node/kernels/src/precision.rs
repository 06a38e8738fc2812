//! Arithmetic precision of inference convolutions: f32 (default, matches stock candle) or bf16
//! products with f32 accumulation (AVX512-BF16 `vdpbf16ps`, about twice the f32 FLOP rate).
//!
//! bf16 applies only where no gradient can flow: plain (frozen) weights and an input that does
//! not track gradients — exactly the convolutions whose packed weights are cached. Training and
//! anything differentiated stay f32. The choice comes from, in order: a thread's
//! [`with_inference_precision`] scope, [`set_inference_precision`], the environment variable
//! `ZSEL_KERNELS_PRECISION=f32|bf16`. A bf16 request on a CPU without AVX512-BF16 (or with
//! `ZSEL_KERNELS_NO_AVX512`) runs f32.
//!
//! Training has its own, separate choice (f32 by default): with bf16 (`with_training_precision`,
//! `set_training_precision`, `ZSEL_KERNELS_TRAIN_PRECISION=bf16`) differentiated convolutions
//! round their GEMM operands to bf16 in the forward pass and both gradients (mixed precision:
//! f32 accumulation, f32 activations, weights and optimizer state).

use candle_core::{bail, Result};
use std::cell::Cell;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::OnceLock;

/// Arithmetic of the inference convolutions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Precision {
    /// f32 products and sums (bit-for-bit the default path).
    #[default]
    F32,
    /// bf16 products (inputs and weights rounded to nearest even), f32 accumulation.
    Bf16,
}

impl Precision {
    /// Name as accepted by [`Precision::parse`] and `ZSEL_KERNELS_PRECISION`.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
        }
    }

    /// Parses `f32` or `bf16` (case-insensitive); the error names the value and the choices.
    pub fn parse(s: &str) -> Result<Precision> {
        match s.trim().to_ascii_lowercase().as_str() {
            "f32" | "fp32" => Ok(Precision::F32),
            "bf16" => Ok(Precision::Bf16),
            other => bail!("zsel_kernels precision must be f32 or bf16, got {other:?}"),
        }
    }
}

/// Environment variable choosing the inference precision.
pub const PRECISION_ENV: &str = "ZSEL_KERNELS_PRECISION";

/// Environment variable choosing the training precision (mixed precision: bf16 products in
/// the forward, input-gradient and weight-gradient GEMMs of convolutions, f32 everywhere else).
pub const TRAIN_PRECISION_ENV: &str = "ZSEL_KERNELS_TRAIN_PRECISION";

/// What a precision choice applies to.
#[derive(Clone, Copy)]
enum Slot {
    Inference = 0,
    Training = 1,
}

impl Slot {
    fn env(self) -> &'static str {
        match self {
            Slot::Inference => PRECISION_ENV,
            Slot::Training => TRAIN_PRECISION_ENV,
        }
    }
}

/// Process-wide choices: 0 unset (use the environment), else `encode(p)`.
static CHOSEN: [AtomicU8; 2] = [AtomicU8::new(0), AtomicU8::new(0)];

thread_local! {
    static SCOPED: Cell<[Option<Precision>; 2]> = const { Cell::new([None, None]) };
}

fn encode(p: Precision) -> u8 {
    match p {
        Precision::F32 => 1,
        Precision::Bf16 => 2,
    }
}

fn env_choice(var: &str) -> Result<Option<Precision>> {
    match std::env::var(var) {
        Ok(v) => Precision::parse(&v)
            .map(Some)
            .map_err(|e| candle_core::Error::Msg(format!("{var}: {e}"))),
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(e) => bail!("{var}: {e}"),
    }
}

/// The precision `ZSEL_KERNELS_PRECISION` asks for (`None` when unset); an unparsable value is an
/// error naming the variable, so a process can refuse it at startup.
pub fn precision_from_env() -> Result<Option<Precision>> {
    env_choice(PRECISION_ENV)
}

/// As [`precision_from_env`] for `ZSEL_KERNELS_TRAIN_PRECISION`.
pub fn training_precision_from_env() -> Result<Option<Precision>> {
    env_choice(TRAIN_PRECISION_ENV)
}

/// Sets the inference precision for the whole process (overrides `ZSEL_KERNELS_PRECISION`).
pub fn set_inference_precision(p: Precision) {
    CHOSEN[Slot::Inference as usize].store(encode(p), Ordering::Relaxed);
}

/// Sets the training precision for the whole process (overrides
/// `ZSEL_KERNELS_TRAIN_PRECISION`): bf16 makes every differentiated convolution mixed-precision.
pub fn set_training_precision(p: Precision) {
    CHOSEN[Slot::Training as usize].store(encode(p), Ordering::Relaxed);
}

fn scoped<R>(slot: Slot, p: Precision, f: impl FnOnce() -> R) -> R {
    struct Restore(Slot, Option<Precision>);
    impl Drop for Restore {
        fn drop(&mut self) {
            SCOPED.with(|s| {
                let mut v = s.get();
                v[self.0 as usize] = self.1;
                s.set(v)
            });
        }
    }
    let prev = SCOPED.with(|s| {
        let mut v = s.get();
        let prev = v[slot as usize].replace(p);
        s.set(v);
        prev
    });
    let _restore = Restore(slot, prev);
    f()
}

/// Runs `f` with inference convolutions issued by this thread in precision `p` (e.g. tests and
/// benchmarks comparing both in one process), then restores the previous choice.
pub fn with_inference_precision<R>(p: Precision, f: impl FnOnce() -> R) -> R {
    scoped(Slot::Inference, p, f)
}

/// Runs `f` with differentiated convolutions issued by this thread in precision `p`. Their
/// backward passes run in the precision chosen when the forward was issued.
pub fn with_training_precision<R>(p: Precision, f: impl FnOnce() -> R) -> R {
    scoped(Slot::Training, p, f)
}

fn requested(slot: Slot) -> Result<Precision> {
    if let Some(p) = SCOPED.with(|s| s.get()[slot as usize]) {
        return Ok(p);
    }
    match CHOSEN[slot as usize].load(Ordering::Relaxed) {
        1 => return Ok(Precision::F32),
        2 => return Ok(Precision::Bf16),
        _ => {}
    }
    type Env = std::result::Result<Option<Precision>, String>;
    static ENV: [OnceLock<Env>; 2] = [OnceLock::new(), OnceLock::new()];
    match ENV[slot as usize].get_or_init(|| env_choice(slot.env()).map_err(|e| e.to_string())) {
        Ok(p) => Ok(p.unwrap_or_default()),
        Err(e) => bail!("{e}"),
    }
}

/// The precision requested for inference convolutions on this thread (before the CPU check);
/// errors only for an unparsable `ZSEL_KERNELS_PRECISION`.
pub fn requested_precision() -> Result<Precision> {
    requested(Slot::Inference)
}

/// bf16 falls back to f32 (with a one-time note on stderr) where the CPU lacks AVX512-BF16.
fn effective(p: Precision) -> Precision {
    if p == Precision::Bf16 && !has_bf16() {
        static NOTED: OnceLock<()> = OnceLock::new();
        NOTED.get_or_init(|| {
            eprintln!("zsel_kernels: bf16 requested but the CPU lacks AVX512-BF16; running f32")
        });
        return Precision::F32;
    }
    p
}

/// The precision inference convolutions actually run in: the requested one, with bf16 falling
/// back to f32 where the CPU lacks AVX512-BF16.
pub fn inference_precision() -> Result<Precision> {
    Ok(effective(requested(Slot::Inference)?))
}

/// The precision differentiated convolutions issued by this thread run in (f32 unless bf16 is
/// asked for through [`with_training_precision`], [`set_training_precision`] or
/// `ZSEL_KERNELS_TRAIN_PRECISION`, and the CPU has AVX512-BF16).
pub fn training_precision() -> Result<Precision> {
    Ok(effective(requested(Slot::Training)?))
}

/// Whether the bf16 kernels can run: AVX-512 in use ([`crate::has_avx512`]) and AVX512-BF16.
pub fn has_bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static HAS: OnceLock<bool> = OnceLock::new();
        *HAS.get_or_init(|| crate::has_avx512() && is_x86_feature_detected!("avx512bf16"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_accepts_the_two_names_and_names_a_bad_value() {
        assert_eq!(Precision::parse("BF16").unwrap(), Precision::Bf16);
        assert_eq!(Precision::parse("f32").unwrap(), Precision::F32);
        let e = Precision::parse("fp8").unwrap_err().to_string();
        assert!(e.contains("fp8") && e.contains("bf16"), "{e}");
    }

    #[test]
    fn scoped_choice_wins_and_is_restored() {
        let outer = requested_precision().unwrap();
        with_inference_precision(Precision::Bf16, || {
            assert_eq!(requested_precision().unwrap(), Precision::Bf16);
            with_inference_precision(Precision::F32, || {
                assert_eq!(requested_precision().unwrap(), Precision::F32)
            });
            assert_eq!(requested_precision().unwrap(), Precision::Bf16);
        });
        assert_eq!(requested_precision().unwrap(), outer);
        let train = requested(Slot::Training).unwrap();
        with_training_precision(Precision::Bf16, || {
            assert_eq!(requested(Slot::Training).unwrap(), Precision::Bf16);
            assert_eq!(requested_precision().unwrap(), outer, "slots are separate");
        });
        assert_eq!(requested(Slot::Training).unwrap(), train);
    }
}
