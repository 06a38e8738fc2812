//! ResNet9 speed with stock candle ops against zsel_kernels, side by side in one run: forward
//! latency at batch 1, forward throughput at batch 16 and training throughput at batch 32
//! (forward + backward + AdamW) at 128×128 and 64×64, plus the ratio of each pair.
//! Runs on RAYON_NUM_THREADS threads (2 unless set). Each implementation runs in a child process
//! so each gets its own thread-pool settings: stock candle its defaults, zsel the recommended
//! `CANDLE_NUM_THREADS=1` (our kernels use rayon; candle's spinning pool would compete with it).
//! Zsel trains with `zsel_kernels::AdamW`, stock with `candle_nn::AdamW` (same update). Forward
//! figures use plain weight tensors (as loaded from a model file), training uses `Var`s.
//! Also prints the stock-vs-zsel agreement of the shipped model's observation features
//! (models/zsel-default). Forward figures are repeated with zsel's bf16 inference convolutions
//! (on CPUs with AVX512-BF16; timed in turns with f32 in the zsel child, so load from other
//! processes hits both alike) and training with mixed-precision convolutions, with their
//! ratios to stock and to zsel f32, and the bf16-vs-f32 embedding cosine (worst image) of the bench
//! network and the shipped model. Prints `BENCH <name> <value> <unit>` lines.
//! `ZSEL_BENCH_QUICK=1` shortens every measurement (for smoke runs); `ZSEL_BENCH_SKIP_STOCK=1`
//! times only ours (for profiling).

use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};
use std::time::{Duration, Instant};
use zsel_kernels::{with_inference_precision, with_training_precision, Precision};
use zsel_node::nn::{seeded_var_builder, Kernels, ResNet9, ResNet9Config};

/// A deterministic image batch of 0..255 pixel values.
fn batch(n: usize, res: usize) -> Result<Tensor> {
    let len = n * 3 * res * res;
    let v: Vec<f32> = (0..len)
        .map(|i| ((i * 2_654_435_761usize) >> 7 & 255) as f32)
        .collect();
    Ok(Tensor::from_vec(v, (n, 3, res, res), &Device::Cpu)?)
}

fn network(kernels: Kernels, res: usize) -> Result<(ResNet9, VarMap)> {
    let vm = VarMap::new();
    let config = ResNet9Config {
        resolution: res,
        kernels,
        ..ResNet9Config::reference()
    };
    let net = ResNet9::new(config, seeded_var_builder(&vm, 7, &Device::Cpu))?;
    Ok((net, vm))
}

/// The same network with its weights as plain tensors, as loaded from a model file for inference
/// (zsel_kernels then keeps packed weights across calls).
fn frozen(kernels: Kernels, res: usize, vm: &VarMap) -> Result<ResNet9> {
    let tensors = vm
        .data()
        .lock()
        .map_err(|_| anyhow::anyhow!("VarMap lock poisoned"))?
        .iter()
        // `detach` first: a copy of a Var's tensor would still record the Var as its source.
        .map(|(k, v)| Ok((k.clone(), v.as_tensor().detach().copy()?)))
        .collect::<Result<std::collections::HashMap<_, _>>>()?;
    let config = ResNet9Config {
        resolution: res,
        kernels,
        ..ResNet9Config::reference()
    };
    let vb = candle_nn::VarBuilder::from_tensors(tensors, candle_core::DType::F32, &Device::Cpu);
    Ok(ResNet9::new(config, vb)?)
}

#[derive(Clone)]
struct Figures {
    fwd_b1_ms: f64,
    fwd_b16_ips: f64,
    train_b32_ips: Option<f64>,
}

/// Median seconds per call of each of `fs`, timed in turns (one call of each per round) so
/// that other load on the machine hits them alike; at least `min_iters` rounds or `budget`.
fn time_medians(
    min_iters: usize,
    budget: Duration,
    fs: &mut [Box<dyn FnMut() -> Result<()> + '_>],
) -> Result<Vec<f64>> {
    for f in fs.iter_mut() {
        f()?;
        f()?;
    }
    let mut times = vec![Vec::new(); fs.len()];
    let start = Instant::now();
    while times[0].len() < min_iters || (start.elapsed() < budget && times[0].len() < 1000) {
        for (f, t) in fs.iter_mut().zip(&mut times) {
            let s = Instant::now();
            f()?;
            t.push(s.elapsed().as_secs_f64());
        }
    }
    Ok(times
        .into_iter()
        .map(|mut t| {
            t.sort_by(|a, b| a.total_cmp(b));
            t[t.len() / 2]
        })
        .collect())
}

/// Figures of one implementation in each of `precisions` (bf16: inference in bf16, training in
/// mixed precision), measured in turns.
fn measure(
    kernels: Kernels,
    res: usize,
    quick: bool,
    precisions: &[Precision],
) -> Result<Vec<Figures>> {
    let (net, vm) = network(kernels, res)?;
    let inference = frozen(kernels, res, &vm)?;
    let budget = Duration::from_secs_f64(if quick { 0.2 } else { 2.0 });
    let min = if quick { 2 } else { 5 };
    let fwd = |x: &Tensor| -> Result<Vec<f64>> {
        let mut fs: Vec<Box<dyn FnMut() -> Result<()> + '_>> = precisions
            .iter()
            .map(|&p| {
                let inference = &inference;
                Box::new(move || {
                    with_inference_precision(p, || inference.forward(x))?;
                    Ok(())
                }) as Box<dyn FnMut() -> Result<()>>
            })
            .collect();
        time_medians(min, budget, &mut fs)
    };
    let fwd_b1 = fwd(&batch(1, res)?)?;
    let fwd_b16 = fwd(&batch(16, res)?)?;
    let params = ParamsAdamW {
        lr: 1e-4,
        ..Default::default()
    };
    let train = match kernels {
        Kernels::Zsel => train_step_times(
            &net,
            zsel_kernels::AdamW::new(vm.all_vars(), params)?,
            res,
            min,
            budget,
            precisions,
        ),
        _ => train_step_times(
            &net,
            AdamW::new(vm.all_vars(), params)?,
            res,
            min,
            budget,
            precisions,
        ),
    };
    let train = match train {
        Ok(t) => t.into_iter().map(|t| Some(32.0 / t)).collect(),
        Err(e) => {
            eprintln!(
                "kernels bench: {} training step at {res}×{res} failed: {}",
                kernels.name(),
                e.to_string().lines().next().unwrap_or("")
            );
            vec![None; precisions.len()]
        }
    };
    Ok((0..precisions.len())
        .map(|i| Figures {
            fwd_b1_ms: fwd_b1[i] * 1e3,
            fwd_b16_ips: 16.0 / fwd_b16[i],
            train_b32_ips: train[i],
        })
        .collect())
}

/// Seconds per training step at batch 32 (forward, loss, backward and the optimizer update)
/// in each training precision, the steps taken in turns on the same network.
fn train_step_times(
    net: &ResNet9,
    opt: impl Optimizer,
    res: usize,
    min: usize,
    budget: Duration,
    precisions: &[Precision],
) -> Result<Vec<f64>> {
    let x32 = batch(32, res)?;
    let opt = std::cell::RefCell::new(opt);
    let mut fs: Vec<Box<dyn FnMut() -> Result<()> + '_>> = precisions
        .iter()
        .map(|&p| {
            let (opt, x32) = (&opt, &x32);
            Box::new(move || {
                with_training_precision(p, || -> Result<()> {
                    let loss = net.forward(x32)?.sqr()?.mean_all()?;
                    opt.borrow_mut().backward_step(&loss)?;
                    Ok(())
                })
            }) as Box<dyn FnMut() -> Result<()>>
        })
        .collect();
    time_medians(min.min(3), budget, &mut fs)
}

/// Checks the two implementations agree on the benchmark network before timing them.
fn agreement(res: usize) -> Result<f32> {
    let x = batch(2, res)?;
    let (stock, _) = network(Kernels::Stock, res)?;
    let (zsel, _) = network(Kernels::Zsel, res)?;
    let (a, b) = (stock.forward(&x)?, zsel.forward(&x)?);
    let diff = (&a - &b)?
        .abs()?
        .flatten_all()?
        .max(0)?
        .to_scalar::<f32>()?;
    let scale = a.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?;
    Ok(diff / scale.max(1e-12))
}

/// Relative difference of the shipped model's observation features (models/zsel-default, when
/// present) between stock and zsel kernels, on a fixed batch of 4 images; `None` without a model.
fn shipped_model_agreement() -> Result<Option<f32>> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(zsel_node::model_files::DEFAULT_MODEL_DIR);
    if !dir.join(zsel_node::model_files::MANIFEST_FILE).exists() {
        return Ok(None);
    }
    let features = |k: Kernels| -> Result<(Tensor, usize)> {
        let m = zsel_node::model_files::Model::load(&dir, k, &Device::Cpu)?;
        let res = m.manifest.architecture.resolution;
        Ok((m.observation.net.forward(&batch(4, res)?)?, res))
    };
    let ((a, _), (b, _)) = (features(Kernels::Stock)?, features(Kernels::Zsel)?);
    let diff = (&a - &b)?
        .abs()?
        .flatten_all()?
        .max(0)?
        .to_scalar::<f32>()?;
    let scale = a.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?;
    Ok(Some(diff / scale.max(1e-12)))
}

/// `ZSEL_BENCH_PROFILE=fwd1|fwd16|train` (with `ZSEL_BENCH_RES`, default 128): repeats that
/// one zsel workload for `ZSEL_BENCH_SECS` (default 10) seconds, for running under a profiler
/// or for A/B runs; prints to stderr the forward / backward wall time per iteration, the
/// fastest iteration (the figure least disturbed by other processes) and CPU time per
/// iteration.
fn profile_loop(what: &str) -> Result<()> {
    let res: usize = std::env::var("ZSEL_BENCH_RES").map_or(Ok(128), |r| r.parse())?;
    let (net, vm) = network(Kernels::Zsel, res)?;
    let net = if what == "train" {
        net
    } else {
        frozen(Kernels::Zsel, res, &vm)?
    };
    let n = match what {
        "fwd1" => 1,
        "fwd16" => 16,
        "train" => 32,
        other => anyhow::bail!("ZSEL_BENCH_PROFILE must be fwd1, fwd16 or train, got {other}"),
    };
    let x = batch(n, res)?;
    let mut opt = zsel_kernels::AdamW::new(vm.all_vars(), ParamsAdamW::default())?;
    let (start, cpu0, mut iters) = (Instant::now(), process_cpu_s(), 0usize);
    let secs: f64 = std::env::var("ZSEL_BENCH_SECS").map_or(Ok(10.0), |r| r.parse())?;
    let (mut tf, mut tb, mut fastest) = (0f64, 0f64, f64::INFINITY);
    while start.elapsed() < Duration::from_secs_f64(secs) {
        let it = Instant::now();
        let y = net.forward(&x)?;
        tf += it.elapsed().as_secs_f64();
        if what == "train" {
            let s = Instant::now();
            let loss = y.sqr()?.mean_all()?;
            let g = loss.backward()?;
            tb += s.elapsed().as_secs_f64();
            opt.step(&g)?;
        }
        fastest = fastest.min(it.elapsed().as_secs_f64());
        iters += 1;
    }
    eprintln!(
        "profile {what} {res}: forward {:.3} ms, backward {:.3} ms wall per iteration; fastest \
         iteration {:.3} ms",
        tf * 1e3 / iters as f64,
        tb * 1e3 / iters as f64,
        fastest * 1e3
    );
    // CPU seconds per iteration are robust to other processes sharing the cores.
    eprintln!(
        "profile {what} {res}: {iters} iterations, {:.3} ms wall, {:.3} ms cpu per iteration",
        start.elapsed().as_secs_f64() * 1e3 / iters as f64,
        (process_cpu_s() - cpu0) * 1e3 / iters as f64
    );
    Ok(())
}

/// User + system CPU seconds of this process (all threads), from /proc/self/stat.
fn process_cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let tick = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (tick(11) + tick(12)) / 100.0
}

/// Worst (smallest) per-image cosine between the embeddings of `f` in f32 and in bf16.
fn bf16_cosine(f: impl Fn() -> Result<Tensor>) -> Result<f32> {
    let a = with_inference_precision(Precision::F32, &f)?;
    let b = with_inference_precision(Precision::Bf16, &f)?;
    let norm = |t: &Tensor| -> Result<Tensor> { Ok(t.sqr()?.sum(1)?.sqrt()?) };
    let cos = ((&a * &b)?.sum(1)? / (norm(&a)? * norm(&b)?)?)?;
    Ok(cos.min(0)?.to_scalar::<f32>()?)
}

/// bf16-vs-f32 cosine of the bench network's embeddings (frozen weights, batch 4).
fn bf16_agreement(res: usize) -> Result<f32> {
    let (_, vm) = network(Kernels::Zsel, res)?;
    let net = frozen(Kernels::Zsel, res, &vm)?;
    let x = batch(4, res)?;
    bf16_cosine(|| Ok(net.forward(&x)?))
}

/// bf16-vs-f32 cosine of the shipped model's observation features; `None` without a model.
fn shipped_model_bf16_agreement() -> Result<Option<f32>> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(zsel_node::model_files::DEFAULT_MODEL_DIR);
    if !dir.join(zsel_node::model_files::MANIFEST_FILE).exists() {
        return Ok(None);
    }
    let mut m = zsel_node::model_files::Model::load(&dir, Kernels::Zsel, &Device::Cpu)?;
    // Frozen as `Agent::load` runs it: only plain weights take the bf16 path.
    m.freeze(Kernels::Zsel, &Device::Cpu)?;
    let x = batch(4, m.manifest.architecture.resolution)?;
    Ok(Some(bf16_cosine(|| Ok(m.observation.net.forward(&x)?))?))
}

/// Runs one implementation in a child process (each with its own thread-pool settings) and
/// parses the figures it prints; `bf16` runs inference in bf16 and training in mixed precision.
fn run_child(kernels: Kernels) -> Result<Vec<(usize, Precision, Figures)>> {
    let mut cmd = std::process::Command::new(std::env::current_exe()?);
    cmd.env(CHILD_ENV, kernels.name())
        .env_remove(zsel_kernels::PRECISION_ENV)
        .env_remove(zsel_kernels::TRAIN_PRECISION_ENV);
    if kernels == Kernels::Zsel && std::env::var("CANDLE_NUM_THREADS").is_err() {
        // Our kernels run on rayon; candle's own spinning pool is then best kept to the caller
        // thread (the recommended setting for processes using Kernels::Zsel).
        cmd.env("CANDLE_NUM_THREADS", "1");
    }
    let out = cmd.output()?;
    anyhow::ensure!(
        out.status.success(),
        "{} child failed: {}",
        kernels.name(),
        String::from_utf8_lossy(&out.stderr)
    );
    eprint!("{}", String::from_utf8_lossy(&out.stderr));
    let mut figs = Vec::new();
    for line in String::from_utf8(out.stdout)?.lines() {
        let v: Vec<&str> = line.split_whitespace().collect();
        if let [res, precision, b1, b16, train] = v[..] {
            let train: f64 = train.parse()?;
            figs.push((
                res.parse()?,
                Precision::parse(precision)?,
                Figures {
                    fwd_b1_ms: b1.parse()?,
                    fwd_b16_ips: b16.parse()?,
                    train_b32_ips: train.is_finite().then_some(train),
                },
            ));
        }
    }
    Ok(figs)
}

const CHILD_ENV: &str = "ZSEL_KERNELS_BENCH_CHILD";
const RESOLUTIONS: [usize; 2] = [128, 64];

fn main() -> Result<()> {
    if std::env::var("RAYON_NUM_THREADS").is_err() {
        std::env::set_var("RAYON_NUM_THREADS", "2");
    }
    let threads: usize = std::env::var("RAYON_NUM_THREADS")?
        .parse()
        .context("RAYON_NUM_THREADS")?;
    let quick = std::env::var("ZSEL_BENCH_QUICK").is_ok();
    if let Ok(what) = std::env::var("ZSEL_BENCH_PROFILE") {
        return profile_loop(&what);
    }
    if let Ok(name) = std::env::var(CHILD_ENV) {
        let kernels = *Kernels::ALL
            .iter()
            .find(|k| k.name() == name)
            .context("unknown kernels")?;
        // Zsel times bf16 (inference and mixed-precision training) in turns with f32.
        let precisions: &[Precision] = if kernels == Kernels::Zsel && zsel_kernels::has_bf16() {
            &[Precision::F32, Precision::Bf16]
        } else {
            &[Precision::F32]
        };
        for res in RESOLUTIONS {
            for (p, f) in precisions
                .iter()
                .zip(measure(kernels, res, quick, precisions)?)
            {
                println!(
                    "{res} {} {} {} {}",
                    p.name(),
                    f.fwd_b1_ms,
                    f.fwd_b16_ips,
                    f.train_b32_ips.unwrap_or(f64::NAN)
                );
            }
        }
        return Ok(());
    }
    println!("BENCH kernels.threads {threads} threads");
    // Other processes on the same cores slow every figure; the 1-minute load puts them in context.
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "BENCH kernels.loadavg_1min {} load",
        load.split_whitespace().next().unwrap_or("NaN")
    );
    println!(
        "BENCH kernels.avx512 {} bool",
        zsel_kernels::has_avx512() as u8
    );
    for res in RESOLUTIONS {
        println!(
            "BENCH kernels.resnet9.agreement.{res} {:.2e} rel_err",
            agreement(res)?
        );
    }
    match shipped_model_agreement() {
        Ok(Some(e)) => println!("BENCH kernels.shipped_model.agreement {e:.2e} rel_err"),
        Ok(None) => {}
        Err(e) => eprintln!("kernels bench: shipped model not compared: {e}"),
    }
    let bf16 = zsel_kernels::has_bf16();
    println!("BENCH kernels.avx512_bf16 {} bool", bf16 as u8);
    if bf16 {
        for res in RESOLUTIONS {
            println!(
                "BENCH kernels.resnet9.bf16_cosine.{res} {:.6} cosine",
                bf16_agreement(res)?
            );
        }
        match shipped_model_bf16_agreement() {
            Ok(Some(c)) => println!("BENCH kernels.shipped_model.bf16_cosine {c:.6} cosine"),
            Ok(None) => {}
            Err(e) => eprintln!("kernels bench: shipped model bf16 not compared: {e}"),
        }
    }
    // ZSEL_BENCH_SKIP_STOCK=1 times only ours (for profiling); ratios then read NaN.
    let stock = if std::env::var("ZSEL_BENCH_SKIP_STOCK").is_ok() {
        Vec::new()
    } else {
        run_child(Kernels::Stock)?
    };
    let zsel_all = run_child(Kernels::Zsel)?;
    let of = |figs: &[(usize, Precision, Figures)], p: Precision| -> Vec<(usize, Figures)> {
        figs.iter()
            .filter(|f| f.1 == p)
            .map(|(r, _, f)| (*r, f.clone()))
            .collect()
    };
    let (stock, zsel, zsel_bf16) = (
        of(&stock, Precision::F32),
        of(&zsel_all, Precision::F32),
        of(&zsel_all, Precision::Bf16),
    );
    let nan = Figures {
        fwd_b1_ms: f64::NAN,
        fwd_b16_ips: f64::NAN,
        train_b32_ips: None,
    };
    for (res, z) in &zsel {
        let s = stock
            .iter()
            .find(|(r, _)| r == res)
            .map(|(_, f)| f)
            .unwrap_or(&nan);
        let pr = |what: &str, unit: &str, s: f64, z: f64, lower_is_better: bool| {
            println!("BENCH kernels.resnet9.{what}.{res}.stock {s:.3} {unit}");
            println!("BENCH kernels.resnet9.{what}.{res}.zsel {z:.3} {unit}");
            let ratio = if lower_is_better { s / z } else { z / s };
            println!("BENCH kernels.resnet9.{what}.{res}.speedup {ratio:.2} x");
        };
        pr("fwd.b1", "ms", s.fwd_b1_ms, z.fwd_b1_ms, true);
        pr("fwd.b16", "img/s", s.fwd_b16_ips, z.fwd_b16_ips, false);
        if let Some((_, b)) = zsel_bf16.iter().find(|(r, _)| r == res) {
            let prb = |what: &str, unit: &str, s: f64, z: f64, b: f64, lower_is_better: bool| {
                println!("BENCH kernels.resnet9.{what}.{res}.zsel_bf16 {b:.3} {unit}");
                let (vs_s, vs_z) = if lower_is_better {
                    (s / b, z / b)
                } else {
                    (b / s, b / z)
                };
                println!("BENCH kernels.resnet9.{what}.{res}.bf16_speedup_vs_stock {vs_s:.2} x");
                println!("BENCH kernels.resnet9.{what}.{res}.bf16_speedup_vs_zsel {vs_z:.2} x");
            };
            prb("fwd.b1", "ms", s.fwd_b1_ms, z.fwd_b1_ms, b.fwd_b1_ms, true);
            prb(
                "fwd.b16",
                "img/s",
                s.fwd_b16_ips,
                z.fwd_b16_ips,
                b.fwd_b16_ips,
                false,
            );
            if let Some(bt) = b.train_b32_ips {
                let (st, zt) = (
                    s.train_b32_ips.unwrap_or(f64::NAN),
                    z.train_b32_ips.unwrap_or(f64::NAN),
                );
                prb("train.b32", "img/s", st, zt, bt, false);
            }
        }
        match (s.train_b32_ips, z.train_b32_ips) {
            (Some(s), Some(z)) => pr("train.b32", "img/s", s, z, false),
            (s, z) => {
                for (name, v) in [("stock", s), ("zsel", z)] {
                    match v {
                        Some(v) => {
                            println!("BENCH kernels.resnet9.train.b32.{res}.{name} {v:.3} img/s")
                        }
                        None => println!("BENCH kernels.resnet9.train.b32.{res}.{name} failed -"),
                    }
                }
            }
        }
    }
    Ok(())
}
