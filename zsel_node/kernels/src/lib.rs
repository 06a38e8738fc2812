//! zsel_kernels: hand-written CPU hot paths for ResNet9 as candle custom ops.
//!
//! Every op takes and returns NCHW-shaped f32 CPU tensors, is differentiable, and computes
//! channels-last: results are NCHW *views* of NHWC storage, so a chain of these ops never
//! transposes, while stock candle ops can still consume them. Parallel on the rayon pool
//! (`RAYON_NUM_THREADS`), AVX-512 where the CPU has it with a portable fallback.

mod add_relu;
mod conv2d;
mod gemm;
mod group_norm;
mod layout;
mod microkernel;
mod pool;
mod space_to_depth;

pub use add_relu::add_relu;
pub use conv2d::conv2d;
pub use group_norm::group_norm;
pub use microkernel::has_avx512;
pub use pool::avg_pool2d;
pub use space_to_depth::space_to_depth;
