//! Arithmetic precision of inference convolutions: f32 (default, matches stock candle) or bf16
//! products with f32 accumulation (AVX512-BF16 `vdpbf16ps`, about twice the f32 FLOP rate).
//!
//! bf16 applies only where no gradient can flow: plain (frozen) weights and an input that does
//! not track gradients — exactly the convolutions whose packed weights are cached. Training and
//! anything differentiated stay f32. The choice comes from, in order: a thread's
//! [`with_inference_precision`] scope, [`set_inference_precision`], the environment variable
//! `ZSEL_KERNELS_PRECISION=f32|bf16`. A bf16 request on a CPU without AVX512-BF16 (or with
//! `ZSEL_KERNELS_NO_AVX512`) runs f32.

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

/// Process-wide choice: 0 unset (use the environment), 1 + `Precision as u8` otherwise.
static CHOSEN: AtomicU8 = AtomicU8::new(0);

thread_local! {
    static SCOPED: Cell<Option<Precision>> = const { Cell::new(None) };
}

fn encode(p: Precision) -> u8 {
    match p {
        Precision::F32 => 1,
        Precision::Bf16 => 2,
    }
}

/// The precision `ZSEL_KERNELS_PRECISION` asks for (`None` when unset); an unparsable value is an
/// error naming the variable, so a process can refuse it at startup.
pub fn precision_from_env() -> Result<Option<Precision>> {
    match std::env::var(PRECISION_ENV) {
        Ok(v) => Precision::parse(&v)
            .map(Some)
            .map_err(|e| candle_core::Error::Msg(format!("{PRECISION_ENV}: {e}"))),
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(e) => bail!("{PRECISION_ENV}: {e}"),
    }
}

/// Sets the inference precision for the whole process (overrides `ZSEL_KERNELS_PRECISION`).
pub fn set_inference_precision(p: Precision) {
    CHOSEN.store(encode(p), Ordering::Relaxed);
}

/// Runs `f` with inference convolutions issued by this thread in precision `p` (e.g. tests and
/// benchmarks comparing both in one process), then restores the previous choice.
pub fn with_inference_precision<R>(p: Precision, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<Precision>);
    impl Drop for Restore {
        fn drop(&mut self) {
            SCOPED.with(|s| s.set(self.0));
        }
    }
    let _restore = Restore(SCOPED.with(|s| s.replace(Some(p))));
    f()
}

/// The precision requested for inference convolutions on this thread (before the CPU check);
/// errors only for an unparsable `ZSEL_KERNELS_PRECISION`.
pub fn requested_precision() -> Result<Precision> {
    if let Some(p) = SCOPED.with(|s| s.get()) {
        return Ok(p);
    }
    match CHOSEN.load(Ordering::Relaxed) {
        1 => return Ok(Precision::F32),
        2 => return Ok(Precision::Bf16),
        _ => {}
    }
    static ENV: OnceLock<std::result::Result<Option<Precision>, String>> = OnceLock::new();
    match ENV.get_or_init(|| precision_from_env().map_err(|e| e.to_string())) {
        Ok(p) => Ok(p.unwrap_or_default()),
        Err(e) => bail!("{e}"),
    }
}

/// The precision inference convolutions actually run in: the requested one, with bf16 falling
/// back to f32 (and a one-time note on stderr) where the CPU lacks AVX512-BF16.
pub fn inference_precision() -> Result<Precision> {
    let p = requested_precision()?;
    if p == Precision::Bf16 && !has_bf16() {
        static NOTED: OnceLock<()> = OnceLock::new();
        NOTED.get_or_init(|| {
            eprintln!("zsel_kernels: bf16 requested but the CPU lacks AVX512-BF16; running f32")
        });
        return Ok(Precision::F32);
    }
    Ok(p)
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
    }
}
