//! The Winograd F(2×2, 3×3) path of `conv2d` (stride-1 3×3 convolutions) against stock candle,
//! forward and both gradients, on random shapes: odd and even map sides (partial edge tiles),
//! paddings 0–2, channel counts that are not multiples of 16, batches of several images.

use candle_core::Tensor;
use zsel_kernels::{conv2d, has_avx512, to_nchw, to_nhwc, uses_winograd};

mod common;
use common::{check, stock_conv, Rng};

#[test]
fn winograd_conv2d_matches_candle_on_random_shapes() {
    let mut rng = Rng(0x3a3a_0f2f);
    for case in 0..20 {
        let n = 1 + rng.below(3);
        let cin = rng.pick(&[16, 19, 32, 64, 67]);
        let cout = rng.pick(&[16, 21, 32, 40, 64]);
        let pad = rng.pick(&[0, 1, 1, 2]);
        // At least 8×8 outputs, so the map has the 16 tiles Winograd needs even at batch 1.
        let (h, w) = (
            8 + 2 - 2 * pad.min(1) + rng.below(12),
            8 + 2 - 2 * pad.min(1) + rng.below(12),
        );
        let x = rng.normal(&[n, cin, h, w], 1.0);
        let wt = (rng.normal(&[cout, cin, 3, 3], 1.0) * 0.2).unwrap();
        let xz = to_nhwc(&x).unwrap();
        let paths = uses_winograd(&xz, &wt, 1, pad).unwrap();
        if has_avx512() && std::env::var_os("ZSEL_KERNELS_NO_WINOGRAD").is_none() {
            assert_eq!(
                paths,
                (true, true, true),
                "case {case} must take the Winograd path"
            );
        }
        let what = format!("case {case}: winograd conv2d n{n} {cin}->{cout} {h}x{w} p{pad}");
        check(&what, &[x, wt], &mut rng, |zsel, t| {
            if zsel {
                to_nchw(&conv2d(&to_nhwc(&t[0])?, &t[1], 1, pad)?)
            } else {
                stock_conv(&t[0], &t[1], 1, pad)
            }
        });
    }
}

/// Plain (cached, transformed once) weights give the same result as the stock convolution, and
/// a second call served from the cache the same as the first.
#[test]
fn winograd_with_cached_weights_matches_candle() {
    let mut rng = Rng(77);
    let x = rng.normal(&[2, 32, 15, 17], 1.0);
    let w = (rng.normal(&[48, 32, 3, 3], 1.0) * 0.2).unwrap();
    let xz = to_nhwc(&x).unwrap();
    let ours = |w: &Tensor| to_nchw(&conv2d(&xz, w, 1, 1).unwrap()).unwrap();
    let stock = stock_conv(&x, &w, 1, 1).unwrap();
    let (a, b) = (ours(&w), ours(&w));
    common::assert_close("cached winograd forward", &a, &stock);
    common::assert_close("cached winograd forward, second call", &b, &stock);
}

/// Magnitudes far from 1 (large activations, tiny weights) keep the relative error: the
/// transforms only add, subtract and halve.
#[test]
fn winograd_relative_error_holds_at_extreme_scales() {
    let mut rng = Rng(5);
    for (sx, sw) in [(1e4, 1e-4), (1e-3, 10.0)] {
        let x = (rng.normal(&[1, 64, 16, 16], 1.0) * sx).unwrap();
        let w = (rng.normal(&[64, 64, 3, 3], 1.0) * sw).unwrap();
        check(
            &format!("scales {sx} {sw}"),
            &[x, w],
            &mut rng,
            |zsel, t| {
                if zsel {
                    to_nchw(&conv2d(&to_nhwc(&t[0])?, &t[1], 1, 1)?)
                } else {
                    stock_conv(&t[0], &t[1], 1, 1)
                }
            },
        );
    }
}
