//! Every zsel kernel against the stock candle op it replaces, forward and gradients, on random
//! shapes drawn from a seeded host RNG. Error measure: max |ours − stock| / max |stock| ≤ 1e-4.

use candle_core::{DType, Device, Module, Result, Tensor, Var};
use zsel_kernels::{
    add_relu, avg_pool2d, conv2d, group_norm, group_norm_add_relu, space_to_depth, to_nchw, to_nhwc,
};

mod common;
use common::{assert_close, check, rel_err, stock_conv, Rng};

/// N(0, 1) values (the tests here all draw unit-variance tensors).
fn normal(rng: &mut Rng, shape: &[usize]) -> Tensor {
    rng.normal(shape, 1.0)
}

/// Stock AvgPool(3, 2, pad 1, count_include_pad): candle has no padded pool and no backward for
/// stride ≠ kernel, so write it as a convolution with a fixed 1/9 diagonal kernel.
fn stock_avg_pool_3s2p1(x: &Tensor) -> Result<Tensor> {
    let c = x.dim(1)?;
    let mut w = vec![0f32; c * c * 9];
    for i in 0..c {
        w[(i * c + i) * 9..(i * c + i) * 9 + 9]
            .iter_mut()
            .for_each(|v| *v = 1.0 / 9.0);
    }
    stock_conv(x, &Tensor::from_vec(w, (c, c, 3, 3), &Device::Cpu)?, 2, 1)
}

#[test]
fn conv2d_matches_candle_on_random_shapes() {
    let mut rng = Rng(0x5eed_c0de);
    for case in 0..24 {
        let n = 1 + rng.below(3);
        let cin = rng.pick(&[3, 16, 32, 48, 20]);
        let cout = rng.pick(&[16, 32, 64, 24, 128]);
        let k = rng.pick(&[1, 3]);
        let stride = rng.pick(&[1, 2]);
        let pad = if k == 3 { rng.pick(&[0, 1]) } else { 0 };
        let (h, w) = (k + rng.below(14), k + rng.below(14));
        let x = normal(&mut rng, &[n, cin, h, w]);
        let wt = (normal(&mut rng, &[cout, cin, k, k]) * 0.2).unwrap();
        let what = format!("case {case}: conv2d n{n} {cin}->{cout} {h}x{w} k{k} s{stride} p{pad}");
        check(&what, &[x, wt], &mut rng, |zsel, t| {
            if zsel {
                to_nchw(&conv2d(&to_nhwc(&t[0])?, &t[1], stride, pad)?)
            } else {
                stock_conv(&t[0], &t[1], stride, pad)
            }
        });
    }
}

/// The ResNet9 layer shapes at batch 1 and 2: small maps take the transposed GEMM (fewer pixels
/// than output channels), large ones the direct one.
#[test]
fn conv2d_matches_candle_on_resnet9_shapes() {
    let mut rng = Rng(31);
    for n in [1, 2] {
        for (cin, cout, k, s, side) in [
            (48, 32, 1, 1, 8),
            (64, 128, 3, 2, 8),
            (128, 128, 3, 1, 4),
            (128, 256, 3, 2, 4),
            (256, 256, 3, 1, 2),
            (256, 32, 3, 1, 2),
            (64, 128, 1, 1, 4),
        ] {
            let x = normal(&mut rng, &[n, cin, side, side]);
            let wt = (normal(&mut rng, &[cout, cin, k, k]) * 0.05).unwrap();
            let what = format!("conv2d n{n} {cin}->{cout} {side}x{side} k{k} s{s}");
            check(&what, &[x, wt], &mut rng, |zsel, t| {
                if zsel {
                    to_nchw(&conv2d(&to_nhwc(&t[0])?, &t[1], s, k / 2)?)
                } else {
                    stock_conv(&t[0], &t[1], s, k / 2)
                }
            });
        }
    }
}

/// Plain (cacheable) weights take the direct GEMM with packed weights even on the small maps
/// where `Var` weights take the transposed one; both must match stock candle.
#[test]
fn conv2d_with_plain_weights_matches_candle_on_small_maps() {
    let mut rng = Rng(77);
    for n in [1, 3] {
        for (cin, cout, k, s, side) in [
            (64, 128, 3, 2, 8),
            (128, 256, 3, 1, 2),
            (256, 32, 3, 1, 4),
            (64, 128, 1, 1, 4),
        ] {
            let x = normal(&mut rng, &[n, cin, side, side]);
            let wt = (normal(&mut rng, &[cout, cin, k, k]) * 0.05).unwrap();
            assert!(!wt.track_op());
            let stock = stock_conv(&x, &wt, s, k / 2).unwrap();
            let xz = to_nhwc(&x).unwrap();
            // Twice: the second call uses the cached packing.
            for _ in 0..2 {
                let ours = to_nchw(&conv2d(&xz, &wt, s, k / 2).unwrap()).unwrap();
                assert_close(
                    &format!("plain-weight conv2d n{n} {cin}->{cout} {side}x{side} k{k} s{s}"),
                    &ours,
                    &stock,
                );
            }
        }
    }
}

#[test]
fn group_norm_matches_candle_nn_with_and_without_relu() {
    let mut rng = Rng(42);
    for case in 0..12 {
        let n = 1 + rng.below(3);
        let groups = rng.pick(&[1, 2, 4, 16]);
        let c = groups * rng.pick(&[1, 2, 4]);
        let (h, w) = (1 + rng.below(12), 1 + rng.below(12));
        let relu = case % 2 == 0;
        let x = normal(&mut rng, &[n, c, h, w]).affine(3.0, 0.5).unwrap();
        let gamma = (normal(&mut rng, &[c]) + 1.0).unwrap();
        let beta = normal(&mut rng, &[c]);
        let what = format!("case {case}: group_norm n{n} c{c} g{groups} {h}x{w} relu {relu}");
        check(&what, &[x, gamma, beta], &mut rng, |zsel, t| {
            if zsel {
                to_nchw(&group_norm(
                    &to_nhwc(&t[0])?,
                    &t[1],
                    &t[2],
                    groups,
                    1e-5,
                    relu,
                )?)
            } else {
                let gn = candle_nn::GroupNorm::new(t[1].clone(), t[2].clone(), c, groups, 1e-5)?;
                let y = gn.forward(&t[0])?;
                if relu {
                    y.relu()
                } else {
                    Ok(y)
                }
            }
        });
    }
}

#[test]
fn group_norm_add_relu_matches_candle_nn_then_add_and_relu() {
    let mut rng = Rng(4242);
    for case in 0..10 {
        let n = 1 + rng.below(3);
        let groups = rng.pick(&[1, 2, 4, 16]);
        let c = groups * rng.pick(&[1, 2, 4]);
        let (h, w) = (1 + rng.below(12), 1 + rng.below(12));
        let x = normal(&mut rng, &[n, c, h, w]).affine(3.0, 0.5).unwrap();
        let gamma = (normal(&mut rng, &[c]) + 1.0).unwrap();
        let beta = normal(&mut rng, &[c]);
        let res = normal(&mut rng, &[n, c, h, w]);
        let what = format!("case {case}: group_norm_add_relu n{n} c{c} g{groups} {h}x{w}");
        check(&what, &[x, gamma, beta, res], &mut rng, |zsel, t| {
            if zsel {
                to_nchw(&group_norm_add_relu(
                    &to_nhwc(&t[0])?,
                    &t[1],
                    &t[2],
                    &to_nhwc(&t[3])?,
                    groups,
                    1e-5,
                )?)
            } else {
                let gn = candle_nn::GroupNorm::new(t[1].clone(), t[2].clone(), c, groups, 1e-5)?;
                (gn.forward(&t[0])? + &t[3])?.relu()
            }
        });
    }
}

#[test]
fn avg_pool_3x3_stride2_pad1_matches_stock_reference() {
    let mut rng = Rng(7);
    for case in 0..8 {
        let (n, c) = (1 + rng.below(3), rng.pick(&[3, 16, 32]));
        let (h, w) = (2 + rng.below(15), 2 + rng.below(15));
        let x = normal(&mut rng, &[n, c, h, w]);
        check(
            &format!("case {case}: avg_pool n{n} c{c} {h}x{w}"),
            &[x],
            &mut rng,
            |zsel, t| {
                if zsel {
                    to_nchw(&avg_pool2d(&to_nhwc(&t[0])?, 3, 2, 1)?)
                } else {
                    stock_avg_pool_3s2p1(&t[0])
                }
            },
        );
    }
}

#[test]
fn space_to_depth_matches_reference_reshape() {
    let mut rng = Rng(9);
    for case in 0..6 {
        let (n, c) = (1 + rng.below(2), rng.pick(&[1, 3, 5]));
        let (h, w) = (4 * (1 + rng.below(5)), 4 * (1 + rng.below(5)));
        let x = normal(&mut rng, &[n, c, h, w]);
        check(
            &format!("case {case}: s2d n{n} c{c} {h}x{w}"),
            &[x],
            &mut rng,
            |zsel, t| {
                // Odd cases feed a non-contiguous view (the op's gather path).
                let x = if case % 2 == 1 {
                    t[0].transpose(2, 3)?.contiguous()?.transpose(2, 3)?
                } else {
                    t[0].clone()
                };
                let t = [x];
                if zsel {
                    to_nchw(&space_to_depth(&t[0], 4)?)
                } else {
                    t[0].reshape((n, c, h / 4, 4, w / 4, 4))?
                        .permute((0, 3, 5, 1, 2, 4))?
                        .reshape((n, c * 16, h / 4, w / 4))
                }
            },
        );
    }
}

#[test]
fn add_relu_matches_stock() {
    let mut rng = Rng(11);
    let (a, b) = (
        normal(&mut rng, &[2, 16, 5, 7]),
        normal(&mut rng, &[2, 16, 5, 7]),
    );
    check("add_relu", &[a, b], &mut rng, |zsel, t| {
        if zsel {
            to_nchw(&add_relu(&to_nhwc(&t[0])?, &to_nhwc(&t[1])?)?)
        } else {
            (&t[0] + &t[1])?.relu()
        }
    });
}

/// A BasicBlock-like chain, so our channels-last views feed each other and mix with stock ops.
#[test]
fn chained_block_matches_stock() {
    let mut rng = Rng(13);
    let x = normal(&mut rng, &[2, 3, 32, 32]);
    let w0 = (normal(&mut rng, &[32, 48, 1, 1]) * 0.2).unwrap();
    let w1 = (normal(&mut rng, &[64, 32, 3, 3]) * 0.1).unwrap();
    let w2 = (normal(&mut rng, &[64, 64, 3, 3]) * 0.1).unwrap();
    let wd = (normal(&mut rng, &[64, 32, 1, 1]) * 0.2).unwrap();
    let g = (normal(&mut rng, &[64]) + 1.0).unwrap();
    let b = normal(&mut rng, &[64]);
    check("block", &[x, w0, w1, w2, wd, g, b], &mut rng, |zsel, t| {
        let gn = |x: &Tensor, groups, relu| -> Result<Tensor> {
            let c = if zsel { x.dim(3)? } else { x.dim(1)? };
            let (gg, bb) = (t[5].narrow(0, 0, c)?, t[6].narrow(0, 0, c)?);
            if zsel {
                group_norm(x, &gg, &bb, groups, 1e-5, relu)
            } else {
                let y = candle_nn::GroupNorm::new(gg, bb, c, groups, 1e-5)?.forward(x)?;
                if relu {
                    y.relu()
                } else {
                    Ok(y)
                }
            }
        };
        if zsel {
            let s = space_to_depth(&t[0], 4)?;
            let s = gn(&conv2d(&s, &t[1], 1, 0)?, 16, true)?;
            let a = gn(&conv2d(&s, &t[2], 2, 1)?, 16, true)?;
            let a = gn(&conv2d(&a, &t[3], 1, 1)?, 16, false)?;
            let d = avg_pool2d(&s, 3, 2, 1)?;
            let d = gn(&conv2d(&d, &t[4], 1, 0)?, 16, false)?;
            to_nchw(&add_relu(&a, &d)?)?.flatten_from(1)
        } else {
            let (n, c, h, w) = t[0].dims4()?;
            let s = t[0]
                .reshape((n, c, h / 4, 4, w / 4, 4))?
                .permute((0, 3, 5, 1, 2, 4))?
                .reshape((n, c * 16, h / 4, w / 4))?;
            let s = gn(&stock_conv(&s, &t[1], 1, 0)?, 16, true)?;
            let a = gn(&stock_conv(&s, &t[2], 2, 1)?, 16, true)?;
            let a = gn(&stock_conv(&a, &t[3], 1, 1)?, 16, false)?;
            let d = stock_avg_pool_3s2p1(&s)?;
            let d = gn(&stock_conv(&d, &t[4], 1, 0)?, 16, false)?;
            (a + d)?.relu()?.flatten_from(1)
        }
    });
}

#[test]
fn non_f32_input_is_an_error_not_a_panic() {
    let x = Tensor::zeros((1, 4, 4, 16), DType::F64, &Device::Cpu).unwrap();
    let w = Tensor::zeros((16, 16, 3, 3), DType::F64, &Device::Cpu).unwrap();
    let e = conv2d(&x, &w, 1, 1).unwrap_err().to_string();
    assert!(e.contains("f32"), "{e}");
    let w = Tensor::zeros((16, 8, 3, 3), DType::F32, &Device::Cpu).unwrap();
    let x = x.to_dtype(DType::F32).unwrap();
    let e = conv2d(&x, &w, 1, 1).unwrap_err().to_string();
    assert!(e.contains("channels"), "{e}");
    let g = Tensor::ones(16, DType::F32, &Device::Cpu).unwrap();
    let e = group_norm(&x, &g, &g, 3, 1e-5, true)
        .unwrap_err()
        .to_string();
    assert!(e.contains("num_groups (3)"), "{e}");
}

#[test]
fn fused_adamw_matches_candle_nn_adamw() {
    use candle_nn::Optimizer;
    let mut rng = Rng(17);
    let init = normal(&mut rng, &[3, 40_000]);
    let params = candle_nn::ParamsAdamW {
        lr: 1e-2,
        weight_decay: 0.1,
        ..Default::default()
    };
    let (a, b) = (
        Var::from_tensor(&init).unwrap(),
        Var::from_tensor(&init).unwrap(),
    );
    let mut stock = candle_nn::AdamW::new(vec![a.clone()], params.clone()).unwrap();
    let mut ours = zsel_kernels::AdamW::new(vec![b.clone()], params).unwrap();
    for _ in 0..5 {
        let target = normal(&mut rng, &[3, 40_000]);
        stock
            .backward_step(
                &(a.as_tensor() - &target)
                    .unwrap()
                    .sqr()
                    .unwrap()
                    .sum_all()
                    .unwrap(),
            )
            .unwrap();
        ours.backward_step(
            &(b.as_tensor() - &target)
                .unwrap()
                .sqr()
                .unwrap()
                .sum_all()
                .unwrap(),
        )
        .unwrap();
    }
    assert_close(
        "AdamW parameters after 5 steps",
        b.as_tensor(),
        a.as_tensor(),
    );
    let moved = rel_err(a.as_tensor(), &init);
    assert!(
        moved > 1e-3,
        "the parameters barely moved ({moved:e}), the test would not see a wrong update"
    );
}

/// Packed weights are cached for plain tensors; a weight tensor whose storage changes in place
/// (a detached view of a Var that is then updated) must not be served stale packing.
#[test]
fn conv2d_weight_cache_follows_in_place_updates() {
    let mut rng = Rng(23);
    let x = normal(&mut rng, &[2, 16, 9, 9]);
    let (w0, w1) = (
        normal(&mut rng, &[32, 16, 3, 3]),
        normal(&mut rng, &[32, 16, 3, 3]),
    );
    let var = Var::from_tensor(&w0).unwrap();
    let shared = var.as_detached_tensor();
    let xs = to_nhwc(&x).unwrap();
    let ours = |w: &Tensor| to_nchw(&conv2d(&xs, w, 1, 1).unwrap()).unwrap();
    let stock = |w: &Tensor| stock_conv(&x, w, 1, 1).unwrap();
    assert_close("cached conv, first call", &ours(&shared), &stock(&w0));
    assert_close("cached conv, second call", &ours(&shared), &stock(&w0));
    var.set(&w1).unwrap();
    assert_close(
        "cached conv after the weights changed",
        &ours(&shared),
        &stock(&w1),
    );
}
