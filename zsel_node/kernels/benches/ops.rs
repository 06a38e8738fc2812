//! Per-op speed of zsel_kernels on the ResNet9 (128×128, 32 planes) layer shapes: convolution
//! forward, input gradient and weight gradient in GFLOP/s, against stock candle's forward conv,
//! and the bf16 inference forward (AVX512-BF16 CPUs; NaN elsewhere).
//! Prints `BENCH <name> <value> <unit>` lines; RAYON_NUM_THREADS threads (2 unless set).
//! `ZSEL_OPS_LAYERS` / `ZSEL_OPS_BATCHES` (comma lists; batches 1 and 16 by default) choose
//! what runs; `ZSEL_OPS_ONLY_ZSEL`
//! skips stock candle, `ZSEL_OPS_FWD_ONLY` the gradients, `ZSEL_OPS_MIN` reports fastest runs
//! instead of medians (for A/B runs on a loaded machine, e.g. with `ZSEL_KERNELS_NO_WINOGRAD`).

use candle_core::{Device, Result, Tensor, Var};
use std::time::{Duration, Instant};

fn median(mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    f()?;
    let mut t = Vec::new();
    let start = Instant::now();
    while t.len() < 5 || (start.elapsed() < Duration::from_millis(400) && t.len() < 2000) {
        let s = Instant::now();
        f()?;
        t.push(s.elapsed().as_secs_f64());
    }
    t.sort_by(|a, b| a.total_cmp(b));
    // `ZSEL_OPS_MIN`: the fastest run instead, which other processes on the cores disturb less.
    Ok(if std::env::var_os("ZSEL_OPS_MIN").is_some() {
        t[0]
    } else {
        t[t.len() / 2]
    })
}

fn main() -> Result<()> {
    if std::env::var("RAYON_NUM_THREADS").is_err() {
        std::env::set_var("RAYON_NUM_THREADS", "2");
    }
    // (name, cin, cout, k, stride, input side)
    let layers = [
        ("stem", 48, 32, 1, 1, 32),
        ("l1", 32, 32, 3, 1, 32),
        ("l2c1", 32, 64, 3, 2, 32),
        ("l2c2", 64, 64, 3, 1, 16),
        ("l3c1", 64, 128, 3, 2, 16),
        ("l3c2", 128, 128, 3, 1, 8),
        ("l4c1", 128, 256, 3, 2, 8),
        ("l4c2", 256, 256, 3, 1, 4),
        ("comp", 256, 32, 3, 1, 4),
    ];
    let dev = Device::Cpu;
    let only_zsel = std::env::var("ZSEL_OPS_ONLY_ZSEL").is_ok();
    let fwd_only = std::env::var("ZSEL_OPS_FWD_ONLY").is_ok();
    // `ZSEL_OPS_LAYERS=l3c2,comp` / `ZSEL_OPS_BATCHES=16`: time only those (for tuning).
    let pick = |var: &str, item: &str| {
        std::env::var(var).map_or(true, |v| v.split(',').any(|s| s.trim() == item))
    };
    // Batches 1 and 16 unless `ZSEL_OPS_BATCHES` lists others (e.g. 32, the training batch).
    let batches: Vec<usize> = match std::env::var("ZSEL_OPS_BATCHES") {
        Ok(v) => v.split(',').filter_map(|s| s.trim().parse().ok()).collect(),
        Err(_) => vec![1, 16],
    };
    for n in batches {
        let mut tot = [0f64; 4];
        for &(name, cin, cout, k, s, side) in &layers {
            if !pick("ZSEL_OPS_LAYERS", name) {
                continue;
            }
            let x = Tensor::randn(0f32, 1., (n, cin, side, side), &dev)?;
            let w = Tensor::randn(0f32, 0.1, (cout, cin, k, k), &dev)?;
            let p = k / 2;
            let ho = (side + 2 * p - k) / s + 1;
            let flop = 2.0 * (n * ho * ho * cout * cin * k * k) as f64;
            let xz = zsel_kernels::to_nhwc(&x)?;
            let zf = median(|| zsel_kernels::conv2d(&xz, &w, s, p).map(|_| ()))?;
            let bf = if zsel_kernels::has_bf16() {
                zsel_kernels::with_inference_precision(zsel_kernels::Precision::Bf16, || {
                    median(|| zsel_kernels::conv2d(&xz, &w, s, p).map(|_| ()))
                })?
            } else {
                f64::NAN
            };
            let sf = if only_zsel {
                f64::NAN
            } else {
                median(|| x.conv2d(&w, p, s, 1, 1).map(|_| ()))?
            };
            let (xv, wv) = (Var::from_tensor(&xz)?, Var::from_tensor(&w)?);
            // Forward + backward of Σ y (candle seeds the root gradient with ones), for the
            // input gradient only and the weight gradient only; includes candle's gradient
            // accumulation (zeros + grad) for the one variable.
            // `ZSEL_OPS_FWD_ONLY` skips them (NaN).
            let (fbx, fbw) = if fwd_only {
                (f64::NAN, f64::NAN)
            } else {
                (
                    median(|| {
                        zsel_kernels::conv2d(xv.as_tensor(), &w, s, p)?
                            .backward()
                            .map(|_| ())
                    })?,
                    median(|| {
                        zsel_kernels::conv2d(&xz, wv.as_tensor(), s, p)?
                            .backward()
                            .map(|_| ())
                    })?,
                )
            };
            let (bx, bw) = (fbx - zf, fbw - zf);
            let fb = zf + bx + bw;
            let b = n;
            println!(
                "BENCH ops.conv.{name}.b{b}.zsel.fwd {:.1} GFLOP/s",
                flop / zf * 1e-9
            );
            println!(
                "BENCH ops.conv.{name}.b{b}.stock.fwd {:.1} GFLOP/s",
                flop / sf * 1e-9
            );
            println!(
                "BENCH ops.conv.{name}.b{b}.zsel.bwd_input {:.1} GFLOP/s",
                flop / bx * 1e-9
            );
            println!(
                "BENCH ops.conv.{name}.b{b}.zsel.bwd_weight {:.1} GFLOP/s",
                flop / bw * 1e-9
            );
            println!("BENCH ops.conv.{name}.b{b}.zsel.fwd_us {:.1} us", zf * 1e6);
            println!(
                "BENCH ops.conv.{name}.b{b}.zsel_bf16.fwd {:.1} GFLOP/s",
                flop / bf * 1e-9
            );
            println!(
                "BENCH ops.conv.{name}.b{b}.zsel_bf16.fwd_us {:.1} us",
                bf * 1e6
            );
            tot[0] += zf;
            tot[3] += bf;
            tot[1] += sf;
            tot[2] += fb;
        }
        println!("BENCH ops.conv.all.b{n}.zsel.fwd {:.3} ms", tot[0] * 1e3);
        println!("BENCH ops.conv.all.b{n}.stock.fwd {:.3} ms", tot[1] * 1e3);
        println!(
            "BENCH ops.conv.all.b{n}.zsel_bf16.fwd {:.3} ms",
            tot[3] * 1e3
        );
        println!(
            "BENCH ops.conv.all.b{n}.zsel.fwd_bwd {:.3} ms",
            tot[2] * 1e3
        );
        let x = Tensor::randn(0f32, 1., (n, 32, 32, 32), &dev)?;
        let xz = zsel_kernels::to_nhwc(&x)?;
        let g = Tensor::ones(32, candle_core::DType::F32, &dev)?;
        let t = median(|| zsel_kernels::group_norm(&xz, &g, &g, 16, 1e-5, true).map(|_| ()))?;
        println!("BENCH ops.gn_relu.32x32x32.b{n}.zsel {:.1} us", t * 1e6);
        let t = median(|| zsel_kernels::add_relu(&xz, &xz).map(|_| ()))?;
        println!("BENCH ops.add_relu.32x32x32.b{n}.zsel {:.1} us", t * 1e6);
        let t = median(|| zsel_kernels::avg_pool2d(&xz, 3, 2, 1).map(|_| ()))?;
        println!("BENCH ops.avg_pool.32x32x32.b{n}.zsel {:.1} us", t * 1e6);
    }
    Ok(())
}
