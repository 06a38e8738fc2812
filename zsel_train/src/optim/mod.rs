//! Optimisation pieces the trainer needs beyond candle-nn: an Adam whose moments can be saved in a
//! checkpoint (candle's AdamW keeps them private, so a resumed run would restart them), and
//! gradient-norm clipping (PyTorch's `clip_grad_norm_`).

pub mod adam;
pub mod grad_clip;

pub use adam::{Adam, AdamConfig};
pub use grad_clip::clip_grad_norm;
