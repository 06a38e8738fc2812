//! Agent benchmark: `agent.step` latency (goal embedding cached) at 128×128 on 1 and 2 threads,
//! goal-encoding time per modality, batched encoder throughput and frame conversion time.
//! Candle's CPU ops read RAYON_NUM_THREADS on every call, so each thread count runs in a child
//! process of this binary with that variable set. Prints `BENCH <name> <value> <unit>` lines.

use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
use std::time::Instant;
use zsel_msgs::GoalModality;
use zsel_node::agent::Agent;
use zsel_node::frame::{Frame, PixelEncoding};
use zsel_node::goal::{AudioClip, Goal, ReachView};
use zsel_node::model_files::{
    build_goal_offset_head, build_reach_head, Manifest, Model, StopSource,
};
use zsel_node::nn::{Kernels, SplitMix64};

const THREADS_ENV: &str = "ZSEL_BENCH_THREADS";
const STEPS: usize = 300;
const WARMUP: usize = 10;

fn main() -> Result<()> {
    match std::env::var(THREADS_ENV) {
        Ok(t) => run_child(t.parse().context("ZSEL_BENCH_THREADS must be a number")?),
        Err(_) => {
            for threads in [1usize, 2] {
                let status = std::process::Command::new(std::env::current_exe()?)
                    .env(THREADS_ENV, threads.to_string())
                    .env("RAYON_NUM_THREADS", threads.to_string())
                    .status()?;
                anyhow::ensure!(
                    status.success(),
                    "benchmark child with {threads} threads failed: {status}"
                );
            }
            Ok(())
        }
    }
}

fn percentile(samples: &mut [f64], p: f64) -> f64 {
    samples.sort_by(|a, b| a.total_cmp(b));
    let i = ((samples.len() as f64 - 1.0) * p).round() as usize;
    samples[i]
}

fn time_ms(mut f: impl FnMut() -> Result<()>, warmup: usize, runs: usize) -> Result<Vec<f64>> {
    for _ in 0..warmup {
        f()?;
    }
    (0..runs)
        .map(|_| {
            let t = Instant::now();
            f()?;
            Ok(t.elapsed().as_secs_f64() * 1e3)
        })
        .collect()
}

fn random_frame(w: u32, h: u32, seed: u64) -> Frame<'static> {
    let mut rng = SplitMix64::new(seed);
    let data: Vec<u8> = (0..w * h * 3)
        .map(|_| (rng.next_u64() % 256) as u8)
        .collect();
    Frame::packed(w, h, PixelEncoding::Rgb8, data).expect("valid frame")
}

fn goal_of(modality: GoalModality, frame: &Frame<'static>) -> Goal<'static> {
    match modality {
        GoalModality::Image => Goal::Image(frame.clone()),
        GoalModality::Sketch => Goal::Sketch(frame.clone()),
        GoalModality::Edgemap => Goal::Edgemap(frame.clone()),
        GoalModality::Label => Goal::Label("potted plant".into()),
        GoalModality::Audio => Goal::Audio(AudioClip {
            samples: (0..16_000).map(|i| (i as f32 * 0.07).sin() * 0.5).collect(),
            sample_rate: 16_000,
        }),
    }
}

fn run_child(threads: usize) -> Result<()> {
    let t = format!("t{threads}");
    let frame = random_frame(128, 128, 1);
    for &kernels in Kernels::ALL {
        let tag = if kernels == Kernels::Stock {
            String::new()
        } else {
            format!(".{}", kernels.name())
        };
        let model = Model::init(Manifest::reference(128), 7, kernels, &Device::Cpu)?;
        let mut agent = Agent::from_model(model)?;
        agent.reset(&Goal::Label("chair".into()))?;
        let mut steps = time_ms(|| agent.step(&frame).map(|_| ()), WARMUP, STEPS)?;
        println!(
            "BENCH agent.step{tag}.{t}.p50 {:.3} ms",
            percentile(&mut steps, 0.50)
        );
        println!(
            "BENCH agent.step{tag}.{t}.p99 {:.3} ms",
            percentile(&mut steps, 0.99)
        );
        if kernels != Kernels::Stock {
            // As `Agent::load` builds it: frozen nets, so packed weights are cached.
            let mut model = Model::init(Manifest::reference(128), 7, kernels, &Device::Cpu)?;
            model.freeze(kernels, &Device::Cpu)?;
            let mut agent = Agent::from_model(model)?;
            agent.reset(&Goal::Label("chair".into()))?;
            let mut steps = time_ms(|| agent.step(&frame).map(|_| ()), WARMUP, STEPS)?;
            println!(
                "BENCH agent.step{tag}.frozen.{t}.p50 {:.3} ms",
                percentile(&mut steps, 0.50)
            );
            println!(
                "BENCH agent.step{tag}.frozen.{t}.p99 {:.3} ms",
                percentile(&mut steps, 0.99)
            );
            // An image goal whose STOP comes from the reach head: one more ResNet9 pass (f_G^I).
            // With homing, the goal-offset head also steers every step (it never STOPs).
            for (maps, homing) in [(false, false), (true, false), (true, true)] {
                let mut model = Model::init(Manifest::reference(128), 7, kernels, &Device::Cpu)?;
                model.manifest.reach_head = Some("reach_head.safetensors".into());
                if maps {
                    // The image head that also compares third-block maps (8×8 cells at 128²).
                    model.manifest.reach_head_sees_maps.insert("image".into());
                    for m in ["label", "sketch", "audio", "edgemap"] {
                        model.manifest.goal_encoders.remove(m);
                    }
                    model.goal_encoders.retain(|m, _| *m == GoalModality::Image);
                }
                model.reach_head = Some(build_reach_head(
                    &model.manifest,
                    GoalModality::Image,
                    8,
                    &Device::Cpu,
                )?);
                let decoding = &mut model.manifest.decoding;
                decoding.set_stop_source_for(GoalModality::Image, StopSource::ReachHead);
                if homing {
                    decoding.set_stop_threshold_for(GoalModality::Image, Some(1.0));
                    decoding
                        .last_mile_side_by_modality
                        .insert("image".into(), 0.5);
                    decoding.homing_from_by_modality.insert("image".into(), 0.0);
                    model
                        .manifest
                        .goal_offset_head_by_modality
                        .insert("image".into(), "goal_offset_image.safetensors".into());
                    let head = build_goal_offset_head(
                        &model.manifest,
                        GoalModality::Image,
                        9,
                        &Device::Cpu,
                    )?;
                    model.goal_offset_heads.insert(GoalModality::Image, head);
                }
                model.freeze(kernels, &Device::Cpu)?;
                let mut agent = Agent::from_model(model)?;
                agent.reset(&Goal::Image(frame.clone()))?;
                let mut steps = time_ms(|| agent.step(&frame).map(|_| ()), WARMUP, STEPS)?;
                println!(
                    "BENCH agent.step{tag}.frozen.reach_head{}{}.{t}.p50 {:.3} ms",
                    if maps { "_maps" } else { "" },
                    if homing { "_homing" } else { "" },
                    percentile(&mut steps, 0.50)
                );
            }
            // An edgemap goal whose head sees the frame's edgemap: Canny, then f_G^E.
            let mut model = Model::init(Manifest::reference(128), 7, kernels, &Device::Cpu)?;
            model
                .manifest
                .reach_head_by_modality
                .insert("edgemap".into(), "reach_head_edgemap.safetensors".into());
            model
                .manifest
                .reach_view_by_modality
                .insert("edgemap".into(), ReachView::Edgemap);
            model.reach_heads_by_modality.insert(
                GoalModality::Edgemap,
                build_reach_head(&model.manifest, GoalModality::Edgemap, 9, &Device::Cpu)?,
            );
            model
                .manifest
                .decoding
                .set_stop_source_for(GoalModality::Edgemap, StopSource::ReachHead);
            model.freeze(kernels, &Device::Cpu)?;
            let mut agent = Agent::from_model(model)?;
            agent.reset(&Goal::Edgemap(frame.clone()))?;
            let mut steps = time_ms(|| agent.step(&frame).map(|_| ()), WARMUP, STEPS)?;
            println!(
                "BENCH agent.step{tag}.frozen.reach_head_edgemap_view.{t}.p50 {:.3} ms",
                percentile(&mut steps, 0.50)
            );
        }

        let model = Model::init(Manifest::reference(128), 7, kernels, &Device::Cpu)?;
        for (modality, part) in &model.goal_encoders {
            let goal = goal_of(*modality, &frame);
            let mut s = time_ms(|| part.net.encode(&goal).map(|_| ()), 3, 30)?;
            println!(
                "BENCH goal.encode{tag}.{}.{t}.p50 {:.3} ms",
                modality.name(),
                percentile(&mut s, 0.5)
            );
        }

        let policy = &model.policy.net;
        let obs = Tensor::zeros((1, 128), candle_core::DType::F32, &Device::Cpu)?;
        let prev = Tensor::new(&[1u32], &Device::Cpu)?;
        let mask = Tensor::new(&[1f32], &Device::Cpu)?;
        let hidden = policy.zero_state(1, &Device::Cpu)?;
        let mut s = time_ms(
            || {
                let out = policy.forward_step(&obs, &obs, &prev, &mask, &hidden)?;
                out.logits.to_vec2::<f32>()?;
                Ok(())
            },
            WARMUP,
            STEPS,
        )?;
        if kernels == Kernels::Stock {
            // The policy uses no encoder kernels: one line is enough.
            println!(
                "BENCH policy.step.{t}.p50 {:.3} ms",
                percentile(&mut s, 0.5)
            );
        }

        let batch = Tensor::stack(&vec![frame.to_tensor(128, &Device::Cpu)?; 16], 0)?;
        let encoder = &model.observation.net;
        let s = time_ms(
            || encoder.forward(&batch).map(|_| ()).map_err(Into::into),
            2,
            10,
        )?;
        let mean = s.iter().sum::<f64>() / s.len() as f64;
        println!(
            "BENCH encoder.batch16{tag}.{t} {:.1} img/s",
            16.0 * 1e3 / mean
        );
    }
    let mut s = time_ms(|| frame.to_rgb_chw(128).map(|_| ()), 5, 100)?;
    println!(
        "BENCH frame.convert.128x128.{t}.p50 {:.3} ms",
        percentile(&mut s, 0.5)
    );
    let camera = random_frame(640, 480, 2);
    let mut s = time_ms(|| camera.to_rgb_chw(128).map(|_| ()), 5, 100)?;
    println!(
        "BENCH frame.convert.640x480_to_128.{t}.p50 {:.3} ms",
        percentile(&mut s, 0.5)
    );
    Ok(())
}
