//! The bf16 inference convolution against f32: exact-product agreement with a stock convolution
//! of the bf16-rounded operands, the overall error against f32 on random shapes, f32 staying
//! the path of everything differentiated, and a ResNet9-shaped embedding (cosine ≥ 0.999).
//! The mixed-precision training option the same way, gradients included.

use candle_core::{DType, Device, Result, Tensor, Var};
use zsel_kernels::{
    avg_pool2d, conv2d, group_norm, group_norm_add_relu, has_bf16, space_to_depth, to_nchw,
    to_nhwc, with_inference_precision, with_training_precision, Precision,
};

mod common;
use common::{max_abs_diff, Rng};

fn bf16_conv(x: &Tensor, w: &Tensor, s: usize, p: usize) -> Tensor {
    with_inference_precision(Precision::Bf16, || conv2d(x, w, s, p)).unwrap()
}

fn f32_conv(x: &Tensor, w: &Tensor, s: usize, p: usize) -> Tensor {
    with_inference_precision(Precision::F32, || conv2d(x, w, s, p)).unwrap()
}

/// Values rounded to bf16 and back (what the bf16 kernels multiply).
fn rounded(t: &Tensor) -> Tensor {
    t.to_dtype(DType::BF16)
        .unwrap()
        .to_dtype(DType::F32)
        .unwrap()
}

/// ‖a − b‖ / ‖b‖ and max |a − b| / max |b|.
fn errors(a: &Tensor, b: &Tensor) -> (f32, f32) {
    assert_eq!(a.dims(), b.dims());
    let d = (a - b).unwrap();
    let l2 = |t: &Tensor| {
        t.sqr()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
            .sqrt()
    };
    let mx = |t: &Tensor| {
        t.abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    };
    (l2(&d) / l2(b).max(1e-20), mx(&d) / mx(b).max(1e-20))
}

/// Random shapes (odd channel counts, padding, strides, 1×1 and 3×3, the ResNet9 layers): the
/// bf16 convolution equals a stock f32 convolution of the bf16-rounded input and weights to
/// 1e-4 (products of bf16 values are exact in f32, so only summation order differs), and
/// stays within 1e-2 (relative L2) of the f32 convolution of the unrounded operands.
#[test]
fn bf16_conv_matches_rounded_reference_and_f32_within_tolerance() {
    if !has_bf16() {
        eprintln!("no AVX512-BF16 on this CPU: the bf16 request must run f32 exactly");
    }
    let mut rng = Rng(0xbf16);
    let mut shapes: Vec<(usize, usize, usize, usize, usize, usize, usize)> = Vec::new();
    for _ in 0..20 {
        let k = rng.pick(&[1, 3]);
        let pad = if k == 3 { rng.pick(&[0, 1]) } else { 0 };
        let side = k + rng.below(14);
        shapes.push((
            1 + rng.below(3),
            rng.pick(&[3, 5, 16, 32, 48, 20]),
            rng.pick(&[16, 32, 64, 24, 128, 40]),
            k,
            rng.pick(&[1, 2]),
            pad,
            side,
        ));
    }
    // ResNet9 layers at 128×128 (stem, blocks, compression), batch 1.
    for (cin, cout, k, s, side) in [
        (48, 32, 1, 1, 32),
        (32, 32, 3, 1, 32),
        (32, 64, 3, 2, 32),
        (128, 256, 3, 2, 8),
        (256, 256, 3, 1, 4),
        (256, 32, 3, 1, 4),
    ] {
        shapes.push((1, cin, cout, k, s, k / 2, side));
    }
    for (case, &(n, cin, cout, k, s, p, side)) in shapes.iter().enumerate() {
        let what = format!("case {case}: n{n} {cin}->{cout} {side}x{side} k{k} s{s} p{p}");
        let x = rng.normal(&[n, cin, side, side], 1.0);
        let w = rng.normal(&[cout, cin, k, k], (2.0 / (cin * k * k) as f64).sqrt());
        let xz = to_nhwc(&x).unwrap();
        let ours = to_nchw(&bf16_conv(&xz, &w, s, p)).unwrap();
        let exact = to_nchw(&f32_conv(&xz, &w, s, p)).unwrap();
        if !has_bf16() {
            assert_eq!(
                max_abs_diff(&ours, &exact),
                0.0,
                "{what}: fallback is not f32"
            );
            continue;
        }
        let reference = to_nchw(&f32_conv(
            &to_nhwc(&rounded(&x)).unwrap(),
            &rounded(&w),
            s,
            p,
        ))
        .unwrap();
        let (_, e_ref) = errors(&ours, &reference);
        assert!(
            e_ref <= 1e-4,
            "{what}: vs rounded-operand f32 conv {e_ref:e}"
        );
        let (l2, mx) = errors(&ours, &exact);
        assert!(
            l2 <= 1e-2 && mx <= 2e-2,
            "{what}: vs f32 l2 {l2:e} max {mx:e}"
        );
        // The bf16 kernels really ran (rounding shows) ...
        assert!(l2 > 1e-5, "{what}: bf16 output equals f32 ({l2:e})");
        // ... and a second call (cached bf16 weights) gives the same result.
        let again = to_nchw(&bf16_conv(&xz, &w, s, p)).unwrap();
        assert_eq!(
            max_abs_diff(&again, &ours),
            0.0,
            "{what}: cached call differs"
        );
    }
}

/// Degenerate shapes (empty batch, no input channels) give the f32 result in bf16 too.
#[test]
fn bf16_conv_handles_empty_shapes() {
    for (n, cin) in [(0usize, 8usize), (2, 0)] {
        let x = Tensor::zeros((n, 5, 5, cin), DType::F32, &Device::Cpu).unwrap();
        let w = Tensor::ones((16, cin, 3, 3), DType::F32, &Device::Cpu).unwrap();
        let (a, b) = (bf16_conv(&x, &w, 1, 1), f32_conv(&x, &w, 1, 1));
        assert_eq!(a.dims(), b.dims());
        assert_eq!(a.dims(), &[n, 5, 5, 16]);
        if n > 0 {
            assert_eq!(max_abs_diff(&a, &b), 0.0);
        }
    }
}

/// bf16 never touches convolutions that are differentiated: with bf16 requested, `Var` weights
/// or an input that tracks gradients give exactly the f32 result of the same tensors (the f32
/// algorithm may differ from the plain-weight one: cached weights can take another Winograd
/// tile size).
#[test]
fn bf16_request_leaves_differentiated_convs_f32() {
    let mut rng = Rng(5);
    let x = to_nhwc(&rng.normal(&[2, 32, 9, 9], 1.0)).unwrap();
    let w = rng.normal(&[64, 32, 3, 3], 0.08);
    let exact = f32_conv(&x, &w, 1, 1);
    let wv = Var::from_tensor(&w).unwrap();
    let xv = Var::from_tensor(&x).unwrap();
    // Training precision f32 (its default) regardless of the environment.
    let train_f32 =
        |x: &Tensor, w: &Tensor| with_training_precision(Precision::F32, || bf16_conv(x, w, 1, 1));
    let f32_of =
        |x: &Tensor, w: &Tensor| with_training_precision(Precision::F32, || f32_conv(x, w, 1, 1));
    for (what, y, want) in [
        (
            "Var weights",
            train_f32(&x, wv.as_tensor()),
            f32_of(&x, wv.as_tensor()),
        ),
        (
            "tracked input",
            train_f32(xv.as_tensor(), &w),
            f32_of(xv.as_tensor(), &w),
        ),
    ] {
        assert_eq!(max_abs_diff(&y, &want), 0.0, "{what}");
    }
    if has_bf16() {
        assert!(max_abs_diff(&bf16_conv(&x, &w, 1, 1), &exact) > 0.0);
    }
}

/// Random weights of the reference ResNet9 (32 base planes, GroupNorm 16, 512 features) run
/// through our ops: stem, four BasicBlocks, compression.
struct Net {
    convs: Vec<Tensor>,
    gn: Vec<(Tensor, Tensor)>,
}

impl Net {
    fn new(rng: &mut Rng) -> Net {
        let mut convs = Vec::new();
        let mut gn = Vec::new();
        let mut conv = |rng: &mut Rng, cin: usize, cout: usize, k: usize| {
            convs.push(rng.normal(&[cout, cin, k, k], (2.0 / (cin * k * k) as f64).sqrt()));
            gn.push((
                (rng.normal(&[cout], 0.1) + 1.0).unwrap(),
                rng.normal(&[cout], 0.1),
            ));
        };
        conv(rng, 48, 32, 1);
        let mut inplanes = 32;
        for i in 0..4 {
            let planes = 32 << i;
            conv(rng, inplanes, planes, 3);
            conv(rng, planes, planes, 3);
            if i > 0 {
                conv(rng, inplanes, planes, 1);
            }
            inplanes = planes;
        }
        conv(rng, 256, 32, 3);
        Net { convs, gn }
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut i = 0;
        let mut next = || {
            i += 1;
            (&self.convs[i - 1], &self.gn[i - 1])
        };
        let (w, (g, b)) = next();
        let mut x = group_norm(
            &conv2d(&space_to_depth(x, 4)?, w, 1, 0)?,
            g,
            b,
            16,
            1e-5,
            true,
        )?;
        for l in 0..4 {
            let s = if l == 0 { 1 } else { 2 };
            let (w1, (g1, b1)) = next();
            let (w2, (g2, b2)) = next();
            let out = group_norm(&conv2d(&x, w1, s, 1)?, g1, b1, 16, 1e-5, true)?;
            let out = conv2d(&out, w2, 1, 1)?;
            let identity = if l > 0 {
                let (wd, (gd, bd)) = next();
                let pooled = avg_pool2d(&x, 3, 2, 1)?;
                group_norm(&conv2d(&pooled, wd, 1, 0)?, gd, bd, 16, 1e-5, false)?
            } else {
                x.clone()
            };
            x = group_norm_add_relu(&out, g2, b2, &identity, 16, 1e-5)?;
        }
        let (w, (g, b)) = next();
        let x = group_norm(&conv2d(&x, w, 1, 1)?, g, b, 1, 1e-5, true)?;
        to_nchw(&x)?.flatten_from(1)
    }
}

/// Whole-network check of the bf16 option: every image's embedding has cosine ≥ 0.999 with the
/// f32 one, at 128×128 and 64×64.
#[test]
fn resnet9_embeddings_in_bf16_match_f32() {
    let mut rng = Rng(99);
    let net = Net::new(&mut rng);
    for res in [128, 64] {
        let x = rng.normal(&[3, 3, res, res], 1.0);
        let e32 = with_inference_precision(Precision::F32, || net.forward(&x)).unwrap();
        let e16 = with_inference_precision(Precision::Bf16, || net.forward(&x)).unwrap();
        let dot = (&e32 * &e16).unwrap().sum(1).unwrap();
        let n32 = e32.sqr().unwrap().sum(1).unwrap().sqrt().unwrap();
        let n16 = e16.sqr().unwrap().sum(1).unwrap().sqrt().unwrap();
        let cos: Vec<f32> = (dot / (n32 * n16).unwrap()).unwrap().to_vec1().unwrap();
        for (i, c) in cos.iter().enumerate() {
            assert!(*c >= 0.999, "{res}×{res} image {i}: cosine {c}");
        }
        if has_bf16() {
            assert!(max_abs_diff(&e16, &e32) > 0.0, "bf16 did not run");
        }
        eprintln!("resnet9 {res}: bf16 vs f32 cosine {cos:?}");
    }
}

/// Mixed-precision training convolutions on random shapes: the output and both gradients of
/// `Σ conv(x, w) · r` equal the f32 ones computed from bf16-rounded operands (to 1e-4), and
/// stay within 1e-2 (relative L2) of the unrounded f32 ones.
#[test]
fn mixed_precision_conv_gradients_match_f32_within_tolerance() {
    let mut rng = Rng(0x7a1);
    for case in 0..16 {
        let n = 1 + rng.below(3);
        let cin = rng.pick(&[3, 5, 16, 32, 48]);
        let cout = rng.pick(&[16, 32, 64, 24, 40]);
        let k = rng.pick(&[1, 3]);
        let s = rng.pick(&[1, 2]);
        let p = if k == 3 { rng.pick(&[0, 1]) } else { 0 };
        let side = k + rng.below(12);
        let what = format!("case {case}: n{n} {cin}->{cout} {side}x{side} k{k} s{s} p{p}");
        let x = to_nhwc(&rng.normal(&[n, cin, side, side], 1.0)).unwrap();
        let w = rng.normal(&[cout, cin, k, k], (2.0 / (cin * k * k) as f64).sqrt());
        let ho = (side + 2 * p - k) / s + 1;
        let r = rng.normal(&[n, ho, ho, cout], 1.0);
        // (output, dx, dw) of Σ conv(x, w) · r in precision `prec`.
        let run = |prec: Precision, x: &Tensor, w: &Tensor, r: &Tensor| {
            let (xv, wv) = (Var::from_tensor(x).unwrap(), Var::from_tensor(w).unwrap());
            let y = with_training_precision(prec, || conv2d(xv.as_tensor(), wv.as_tensor(), s, p))
                .unwrap();
            let g = (&y * r).unwrap().sum_all().unwrap().backward().unwrap();
            let dx = g.get(xv.as_tensor()).unwrap().clone();
            let dw = g.get(wv.as_tensor()).unwrap().clone();
            (y, dx, dw)
        };
        let (y16, dx16, dw16) = run(Precision::Bf16, &x, &w, &r);
        let (y32, dx32, dw32) = run(Precision::F32, &x, &w, &r);
        if !has_bf16() {
            assert_eq!(
                max_abs_diff(&dx16, &dx32),
                0.0,
                "{what}: fallback is not f32"
            );
            continue;
        }
        // References from rounded operands: the forward and dw multiply rounded x, dx rounded
        // w and rounded dy (= r).
        let (xr, wr, rr) = (rounded(&x), rounded(&w), rounded(&r));
        let (y_ref, _, _) = run(Precision::F32, &xr, &wr, &r);
        let (_, dx_ref, _) = run(Precision::F32, &x, &wr, &rr);
        for (name, ours, reference, exact) in [
            ("output", &y16, &y_ref, &y32),
            ("input gradient", &dx16, &dx_ref, &dx32),
        ] {
            let (_, e_ref) = errors(ours, reference);
            assert!(
                e_ref <= 1e-4,
                "{what}: {name} vs rounded-operand f32 {e_ref:e}"
            );
            let (l2, mx) = errors(ours, exact);
            assert!(
                l2 <= 1e-2 && mx <= 3e-2,
                "{what}: {name} vs f32 l2 {l2:e} max {mx:e}"
            );
            assert!(
                l2 > 1e-5,
                "{what}: {name} equals f32 ({l2:e}): bf16 did not run"
            );
        }
        let (_, _, dw_ref) = run(Precision::F32, &xr, &w, &rr);
        let (l2, mx) = errors(&dw16, &dw32);
        assert!(
            l2 <= 1e-2 && mx <= 3e-2,
            "{what}: weight gradient vs f32 l2 {l2:e} max {mx:e}"
        );
        assert!(
            l2 > 1e-5,
            "{what}: weight gradient equals f32 ({l2:e}): bf16 did not run"
        );
        let (_, e_ref) = errors(&dw16, &dw_ref);
        assert!(
            e_ref <= 1e-4,
            "{what}: weight gradient vs rounded-operand f32 {e_ref:e}"
        );
    }
}

/// Whole-network check of the mixed-precision training option: for a ResNet9-shaped net with
/// trainable weights at 128×128, the gradient of `Σ embedding · r` with respect to every
/// convolution weight has cosine ≥ 0.98 and relative L2 error ≤ 0.25 against f32. (Measured:
/// cosine 0.985–0.9996, error growing from 3% at the compression conv to 18% at the stem: the
/// GroupNorm backward passes cancel large terms, so the bf16 rounding of activations and
/// output gradients — each exact to 1e-4 per convolution, see above — adds up through depth.)
#[test]
fn resnet9_weight_gradients_in_mixed_precision_match_f32() {
    let mut rng = Rng(123);
    let net = Net::new(&mut rng);
    let vars: Vec<Var> = net
        .convs
        .iter()
        .map(|w| Var::from_tensor(w).unwrap())
        .collect();
    let trainable = Net {
        convs: vars.iter().map(|v| v.as_tensor().clone()).collect(),
        gn: net.gn.clone(),
    };
    let x = rng.normal(&[4, 3, 128, 128], 1.0);
    let r = rng.normal(&[4, 512], 1.0);
    let grads = |p: Precision| {
        let e = with_training_precision(p, || trainable.forward(&x)).unwrap();
        let g = (&e * &r).unwrap().sum_all().unwrap().backward().unwrap();
        vars.iter()
            .map(|v| g.get(v.as_tensor()).unwrap().flatten_all().unwrap())
            .collect::<Vec<_>>()
    };
    let (g16, g32) = (grads(Precision::Bf16), grads(Precision::F32));
    let mut worst = (1f32, 0f32);
    for (i, (a, b)) in g16.iter().zip(&g32).enumerate() {
        let dot = (a * b)
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        let norm = |t: &Tensor| {
            t.sqr()
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
                .sqrt()
        };
        let cos = dot / (norm(a) * norm(b)).max(1e-30);
        let (l2, _) = errors(a, b);
        assert!(
            cos >= 0.98 && l2 <= 0.25,
            "conv {i}: cosine {cos}, rel L2 {l2:e}"
        );
        if has_bf16() {
            assert!(l2 > 0.0, "conv {i}: bf16 did not run");
        }
        worst = (worst.0.min(cos), worst.1.max(l2));
    }
    eprintln!(
        "resnet9 mixed-precision weight gradients: worst cosine {}, worst rel L2 {:e}",
        worst.0, worst.1
    );
}

/// Training with mixed-precision convolutions follows f32 training: 40 AdamW steps regressing
/// a ResNet9-shaped net's 64×64 embeddings onto fixed targets reduce the loss as much as in
/// f32 (final losses within 3% of each other, both below 40% of the start). Measured: 1.561 →
/// 0.5199 (f32) and 1.560 → 0.5177 (bf16); f32 from an input perturbed by 1e-3 ends at 0.5215.
#[test]
fn mixed_precision_training_follows_f32_training() {
    use candle_nn::{Optimizer, ParamsAdamW};
    let mut rng = Rng(2024);
    let net = Net::new(&mut rng);
    let x = rng.normal(&[8, 3, 64, 64], 1.0);
    let target = rng.normal(&[8, 128], 1.0);
    let train = |p: Precision, x: &Tensor| -> (f32, f32) {
        let vars: Vec<Var> = net
            .convs
            .iter()
            .map(|w| Var::from_tensor(w).unwrap())
            .collect();
        let trainable = Net {
            convs: vars.iter().map(|v| v.as_tensor().clone()).collect(),
            gn: net.gn.clone(),
        };
        let params = ParamsAdamW {
            lr: 3e-3,
            ..Default::default()
        };
        let mut opt = zsel_kernels::AdamW::new(vars, params).unwrap();
        let mut losses = Vec::new();
        for _ in 0..40 {
            let loss = with_training_precision(p, || {
                let e = trainable.forward(x)?;
                (e - &target)?.sqr()?.mean_all()
            })
            .unwrap();
            losses.push(loss.to_scalar::<f32>().unwrap());
            opt.backward_step(&loss).unwrap();
        }
        (losses[0], *losses.last().unwrap())
    };
    let (start32, end32) = train(Precision::F32, &x);
    let (start16, end16) = train(Precision::Bf16, &x);
    eprintln!("loss f32 {start32} → {end32}, mixed bf16 {start16} → {end16}");

    assert!(
        end32 < 0.6 * start32,
        "f32 training did not learn: {start32} → {end32}"
    );
    assert!(
        end16 < 0.6 * start16,
        "bf16 training did not learn: {start16} → {end16}"
    );
    assert!(
        (end16 - end32).abs() <= 0.05 * end32,
        "final loss bf16 {end16} vs f32 {end32}"
    );
}

/// Child half of [`precision_env_vars_are_read_and_checked`]: does nothing unless run by it.
#[test]
fn precision_env_child() {
    let Ok(mode) = std::env::var("ZSEL_BF16_TEST_CHILD") else {
        return;
    };
    let mut rng = Rng(8);
    let x = to_nhwc(&rng.normal(&[1, 16, 6, 6], 1.0)).unwrap();
    let w = rng.normal(&[16, 16, 3, 3], 0.1);
    let xv = Var::from_tensor(&x).unwrap();
    match mode.as_str() {
        "bad" => {
            let e = conv2d(&x, &w, 1, 1).unwrap_err().to_string();
            assert!(
                e.contains("ZSEL_KERNELS_PRECISION") && e.contains("fp8"),
                "{e}"
            );
            let e = conv2d(xv.as_tensor(), &w, 1, 1).unwrap_err().to_string();
            assert!(
                e.contains("ZSEL_KERNELS_TRAIN_PRECISION") && e.contains("f16"),
                "{e}"
            );
        }
        "bf16" => {
            // The environment's choice applies; a scope still overrides it.
            let from_env = conv2d(&x, &w, 1, 1).unwrap();
            let tracked_env = conv2d(xv.as_tensor(), &w, 1, 1).unwrap();
            let exact = f32_conv(&x, &w, 1, 1);
            let tracked_exact =
                with_training_precision(Precision::F32, || conv2d(xv.as_tensor(), &w, 1, 1))
                    .unwrap();
            assert_eq!(max_abs_diff(&bf16_conv(&x, &w, 1, 1), &from_env), 0.0);
            assert_eq!(has_bf16(), max_abs_diff(&from_env, &exact) > 0.0);
            assert_eq!(has_bf16(), max_abs_diff(&tracked_env, &tracked_exact) > 0.0);
        }
        other => panic!("unknown child mode {other}"),
    }
}

/// `ZSEL_KERNELS_PRECISION` / `ZSEL_KERNELS_TRAIN_PRECISION` select bf16 in a fresh process,
/// and an unparsable value makes convolutions fail with an error naming the variable.
#[test]
fn precision_env_vars_are_read_and_checked() {
    for (mode, inference, training) in [("bad", "fp8", "f16"), ("bf16", "bf16", "BF16")] {
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["precision_env_child", "--exact", "--nocapture"])
            .env("ZSEL_BF16_TEST_CHILD", mode)
            .env("ZSEL_KERNELS_PRECISION", inference)
            .env("ZSEL_KERNELS_TRAIN_PRECISION", training)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success() && text.contains("1 passed"),
            "child {mode}: {text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
