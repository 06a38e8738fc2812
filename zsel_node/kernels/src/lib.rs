//! zsel_kernels: hand-written CPU hot paths for ResNet9 as candle custom ops.
