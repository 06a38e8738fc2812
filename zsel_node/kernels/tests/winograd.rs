//! The Winograd paths of `conv2d` (stride-1 3×3 convolutions; F(2×2, 3×3) and F(4×4, 3×3))
//! against stock candle, forward and both gradients, on random shapes: odd and even map sides
//! (partial edge tiles), paddings 0–2, channel counts that are not multiples of 16, batches of
//! several images.

use candle_core::{Tensor, Var};
use zsel_kernels::{conv2d, has_avx512, to_nchw, to_nhwc, uses_winograd};

mod common;
use common::{check, stock_conv, Rng};

/// Whether the Winograd paths run here (AVX-512, not switched off).
fn winograd_on() -> bool {
    has_avx512() && std::env::var_os("ZSEL_KERNELS_NO_WINOGRAD").is_none()
}

#[test]
fn winograd_conv2d_matches_candle_on_random_shapes() {
    let mut rng = Rng(0x3a3a_0f2f);
    let mut seen = std::collections::BTreeSet::new();
    for case in 0..24 {
        let n = 1 + rng.below(4);
        let cin = rng.pick(&[16, 19, 32, 64, 67]);
        let cout = rng.pick(&[16, 21, 32, 40, 64]);
        let pad = rng.pick(&[0, 1, 1, 2]);
        // At least 8×8 outputs, so the map has the 16 tiles Winograd needs even at batch 1;
        // up to 33×33, so Var weights also take F(4×4, 3×3).
        let side = |rng: &mut Rng| 8 + 2 - 2 * pad.min(1) + rng.below(26);
        let (h, w) = (side(&mut rng), side(&mut rng));
        let x = rng.normal(&[n, cin, h, w], 1.0);
        let wt = (rng.normal(&[cout, cin, 3, 3], 1.0) * 0.2).unwrap();
        // `check` differentiates Var copies: ask about those.
        let (xv, wv) = (
            Var::from_tensor(&x).unwrap(),
            Var::from_tensor(&wt).unwrap(),
        );
        let paths = uses_winograd(&to_nhwc(xv.as_tensor()).unwrap(), wv.as_tensor(), 1, pad);
        let paths = paths.unwrap();
        if winograd_on() {
            assert!(
                paths.forward.is_some()
                    && paths.input_grad.is_some()
                    && paths.weight_grad.is_some(),
                "case {case} must take the Winograd path: {paths:?}"
            );
            seen.insert((paths.forward, paths.input_grad, paths.weight_grad));
        }
        let what = format!("case {case}: winograd {paths:?} n{n} {cin}->{cout} {h}x{w} p{pad}");
        check(&what, &[x, wt], &mut rng, |zsel, t| {
            if zsel {
                to_nchw(&conv2d(&to_nhwc(&t[0])?, &t[1], 1, pad)?)
            } else {
                stock_conv(&t[0], &t[1], 1, pad)
            }
        });
    }
    if winograd_on() {
        for m in [2, 4] {
            assert!(
                seen.iter().any(|&(f, _, _)| f == Some(m)),
                "no case ran the F({m}×{m}) forward: {seen:?}"
            );
            assert!(
                seen.iter().any(|&(_, i, _)| i == Some(m)),
                "no case ran the F({m}×{m}) input gradient: {seen:?}"
            );
            assert!(
                seen.iter().any(|&(_, _, w)| w == Some(m)),
                "no case ran the F({m}×{m}) weight gradient: {seen:?}"
            );
        }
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
    if winograd_on() {
        assert_eq!(uses_winograd(&xz, &w, 1, 1).unwrap().forward, Some(4));
    }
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
    // Batch 1 takes F(2×2, 3×3) with Var weights, batch 4 F(4×4, 3×3).
    for (n, sx, sw) in [
        (1, 1e4, 1e-4),
        (4, 1e4, 1e-4),
        (1, 1e-3, 10.0),
        (4, 1e-3, 10.0),
    ] {
        let x = (rng.normal(&[n, 64, 16, 16], 1.0) * sx).unwrap();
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

/// Stride-2 3×3 convolutions (`winograd::stride2`: 4×4 output tiles forward, 8×8 input-gradient
/// tiles at padding 1; the weight gradient direct) against stock candle, forward and both
/// gradients, on random shapes with odd and even sides (partial edge tiles), paddings 0–2 and
/// channel counts that are not multiples of 16.
#[test]
fn stride2_winograd_conv2d_matches_candle_on_random_shapes() {
    let mut rng = Rng(0x52_0d2);
    let (mut winograd_cases, mut input_grad_cases) = (0, 0);
    for case in 0..16 {
        let cin = rng.pick(&[16, 19, 32, 64, 67]);
        let cout = rng.pick(&[16, 21, 32, 40, 64]);
        let pad = rng.pick(&[0, 1, 1, 2]);
        // 33..50 input rows (16×16 to 25×25 outputs, ≥ 16 tiles of 4×4 per image), 4 images;
        // every fourth case a small map (batch 1, 8×8 to 11×11 outputs), which stays direct.
        let small = case % 4 == 3;
        let side = |rng: &mut Rng| {
            if small {
                16 + 2 - 2 * pad.min(1) + rng.below(7)
            } else {
                33 + rng.below(18)
            }
        };
        let (h, w) = (side(&mut rng), side(&mut rng));
        let n = if small { 1 } else { 4 };
        let x = rng.normal(&[n, cin, h, w], 1.0);
        let wt = (rng.normal(&[cout, cin, 3, 3], 1.0) * 0.2).unwrap();
        let (xv, wv) = (
            Var::from_tensor(&x).unwrap(),
            Var::from_tensor(&wt).unwrap(),
        );
        let paths = uses_winograd(&to_nhwc(xv.as_tensor()).unwrap(), wv.as_tensor(), 2, pad);
        let paths = paths.unwrap();
        let what = format!("s2 case {case}: winograd {paths:?} n{n} {cin}->{cout} {h}x{w} p{pad}");
        if winograd_on() {
            assert!(
                paths.weight_grad.is_none(),
                "{what}: stride-2 weight gradients are direct"
            );
            let want = if pad == 1 && h >= 16 && w >= 16 {
                paths.forward
            } else {
                None
            };
            assert_eq!(paths.input_grad, want, "{what}: input gradient path");
            input_grad_cases += paths.input_grad.is_some() as usize;
            assert!(
                paths.forward.is_none() || paths.forward == Some(4),
                "{what}"
            );
            if small {
                assert_eq!(paths.forward, None, "{what}: batch 1 stays direct");
            }
            winograd_cases += paths.forward.is_some() as usize;
        }
        check(&what, &[x, wt], &mut rng, |zsel, t| {
            if zsel {
                to_nchw(&conv2d(&to_nhwc(&t[0])?, &t[1], 2, pad)?)
            } else {
                stock_conv(&t[0], &t[1], 2, pad)
            }
        });
    }
    if winograd_on() {
        assert!(
            winograd_cases >= 6 && input_grad_cases >= 3,
            "only {winograd_cases} cases took the stride-2 Winograd path, {input_grad_cases} \
             its input gradient"
        );
    }
}

/// Stride 2 with plain (cached) weights and at extreme scales keeps the relative error.
#[test]
fn stride2_winograd_cached_and_extreme_scales() {
    let mut rng = Rng(91);
    let x = rng.normal(&[4, 32, 35, 34], 1.0);
    let w = (rng.normal(&[48, 32, 3, 3], 1.0) * 0.2).unwrap();
    let xz = to_nhwc(&x).unwrap();
    if winograd_on() {
        assert_eq!(uses_winograd(&xz, &w, 2, 1).unwrap().forward, Some(4));
    }
    let ours = |w: &Tensor| to_nchw(&conv2d(&xz, w, 2, 1).unwrap()).unwrap();
    let stock = stock_conv(&x, &w, 2, 1).unwrap();
    let (a, b) = (ours(&w), ours(&w));
    common::assert_close("cached stride-2 winograd forward", &a, &stock);
    common::assert_close("cached stride-2 winograd forward, second call", &b, &stock);
    for (sx, sw) in [(1e4, 1e-4), (1e-3, 10.0)] {
        let x = (rng.normal(&[16, 64, 16, 16], 1.0) * sx).unwrap();
        let w = (rng.normal(&[64, 64, 3, 3], 1.0) * sw).unwrap();
        check(
            &format!("stride 2, scales {sx} {sw}"),
            &[x, w],
            &mut rng,
            |zsel, t| {
                if zsel {
                    to_nchw(&conv2d(&to_nhwc(&t[0])?, &t[1], 2, 1)?)
                } else {
                    stock_conv(&t[0], &t[1], 2, 1)
                }
            },
        );
    }
}
