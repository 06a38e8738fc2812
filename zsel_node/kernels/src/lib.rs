//! zsel_kernels: hand-written CPU hot paths for ResNet9 as candle custom ops.
//!
//! Activations are channels-last `[N, H, W, C]` f32 CPU tensors from `space_to_depth` (which
//! takes the NCHW image) to `to_nchw` (before flattening), so a chain of these ops never
//! transposes and candle's gradient accumulation only ever adds contiguous tensors. Weights stay
//! in candle's OIHW layout. Every op is differentiable and matches the stock candle op to 1e-4
//! (tests/against_candle.rs); `AdamW` is a fused drop-in for `candle_nn::AdamW`.
//!
//! Convolutions are register-blocked AVX-512 GEMM tiles reading the input in place through row
//! offsets with implicit zero padding (no im2col buffer, no padded copy; only the weight
//! gradient still pads); the input gradient splits strided convolutions into parity classes;
//! small maps with uncached (`Var`) weights turn the GEMM around so weights need no packing,
//! plain weights keep their packing across calls (`weight_cache`). Stride-1 3×3 convolutions
//! with enough output tiles run as Winograd F(4×4, 3×3) or F(2×2, 3×3) (`winograd`: 4× or
//! 2.25× fewer multiplies; forward, input gradient and weight gradient), within the same
//! 1e-4 of stock (tests/winograd.rs); stride-2 3×3 convolutions with enough tiles run their
//! forward pass and (padding 1) input gradient as Winograd too (`winograd::stride2`: F(4, 2)
//! on the even samples, 1.78× fewer multiplies); [`uses_winograd`] tells which. Work runs on a small
//! pool in which the calling thread takes part (`par`; `ZSEL_KERNELS_THREADS`, else
//! `RAYON_NUM_THREADS`). Processes using these kernels run best with `CANDLE_NUM_THREADS=1`, so
//! candle's own spinning worker pool does not compete with ours for the cores.
//!
//! Inference convolutions (plain weights, no gradient) can run in bf16 with f32 accumulation
//! (AVX512-BF16 `vdpbf16ps`, weights packed to bf16 once): `ZSEL_KERNELS_PRECISION=bf16`,
//! [`set_inference_precision`] or [`with_inference_precision`] (embeddings within cosine
//! 0.99998 of f32, tests/bf16.rs). Training has a separate, explicit mixed-precision option
//! (`ZSEL_KERNELS_TRAIN_PRECISION=bf16`, [`set_training_precision`],
//! [`with_training_precision`]): differentiated convolutions multiply bf16-rounded operands in
//! the forward pass and both gradients, accumulating in f32; everything else stays f32. See
//! `precision`. f32 is the default for both and unchanged; bf16 falls back to it on CPUs
//! without AVX512-BF16.
//!
//! Environment switches: `ZSEL_KERNELS_NO_AVX512` (portable loops),
//! `ZSEL_KERNELS_POOL=rayon|candle` (rayon's pool, or candle's own with `CANDLE_NUM_THREADS` ≥ 2,
//! instead of ours), `ZSEL_KERNELS_SPIN_US` (how long idle helpers spin before
//! parking), `ZSEL_KERNELS_NO_WEIGHT_CACHE` (repack weights every call),
//! `ZSEL_KERNELS_NO_MALLOPT` (keep glibc's heap trimming, see `alloc_tuning`),
//! `ZSEL_KERNELS_NO_WINOGRAD` (direct convolutions only), `ZSEL_KERNELS_NO_WINOGRAD_STRIDE2`
//! (stride-2 convolutions direct).

mod adamw;
mod add_relu;
mod alloc_tuning;
mod bf16_convert;
mod conv2d;
mod conv2d_bf16;
mod gemm;
mod group_norm;
mod layout;
mod microkernel;
mod microkernel_bf16;
mod par;
mod pool;
mod precision;
mod space_to_depth;
mod vecops;
mod weight_cache;
mod winograd;

pub use adamw::AdamW;
pub use add_relu::add_relu;
pub use conv2d::{conv2d, uses_winograd, WinogradTiles};
pub use group_norm::{group_norm, group_norm_add_relu};
pub use microkernel::has_avx512;
pub use pool::avg_pool2d;
pub use precision::{
    has_bf16, inference_precision, precision_from_env, requested_precision,
    set_inference_precision, set_training_precision, training_precision,
    training_precision_from_env, with_inference_precision, with_training_precision, Precision,
    PRECISION_ENV, TRAIN_PRECISION_ENV,
};
pub use space_to_depth::space_to_depth;

use candle_core::{Result, Tensor};

/// Makes candle's own CPU worker pool single-threaded unless the user chose a size, so it does
/// not spin against rayon (which runs our kernels) for the same cores. Call first thing in
/// `main`, before any candle op: candle reads `CANDLE_NUM_THREADS` once, lazily.
pub fn prefer_rayon_threads() {
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        std::env::set_var("CANDLE_NUM_THREADS", "1");
    }
}

/// Channels-last `[N, H, W, C]` → contiguous NCHW `[N, C, H, W]` (differentiable), e.g. before
/// flattening features in PyTorch's (C, H, W) order.
pub fn to_nchw(x: &Tensor) -> Result<Tensor> {
    x.permute((0, 3, 1, 2))?.contiguous()
}

/// NCHW `[N, C, H, W]` → contiguous channels-last `[N, H, W, C]` (differentiable).
pub fn to_nhwc(x: &Tensor) -> Result<Tensor> {
    x.permute((0, 2, 3, 1))?.contiguous()
}
