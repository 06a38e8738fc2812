//! Can a head tell where the goal lies? The image head's wrong STOPs on validation paths are
//! mostly views 0.8–1.2 m *beside* the goal pose: a last-mile step could walk the rest, if the
//! same features (f_G^I embeddings and the map correlations of a map-comparing head) tell how
//! far ahead and to which side the goal pose is. This probe renders goal poses and views near
//! them in training houses (the reach head's plan: a positive, look-alikes, a near negative),
//! keeps the views within `RADIUS_M` of their goal and `HEADING_DEG` of its heading, and fits
//! two regressors of the reach head's shape (metres ahead, metres to the left of the view) on
//! the frozen features; it prints their held-out error against predicting the mean, and how
//! often the side is right where the goal is ≥ 0.5 m to one side.
//!
//! With OUT, the two regressors are saved there (tensors `ahead.*` and `left.*`) for
//! `stop_diagnosis`'s last-mile rows (`ZSEL_OFFSET_HEADS=OUT`).
//!
//! `cargo run --release -p zsel_train --example offset_probe -- MODEL_DIR [HOUSES] [GOALS] [OUT]`

use std::path::Path;

use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use zsel_msgs::GoalModality;
use zsel_node::model_files::Model;
use zsel_node::nn::{Kernels, ReachHead};
use zsel_sim_bridge::scene::{Pose, SimRng};
use zsel_train::embed::ViewEncoder;
use zsel_train::pipeline::train_houses;
use zsel_train::reach_pairs::{plan_views, pose_goal_inputs, ReachPairs, ViewPlan};
use zsel_train::sim_views::{camera, random_pose, Houses};
use zsel_train::train_reach::logits;

/// Views farther than this (m) from their goal pose are left out: the last mile.
const RADIUS_M: f32 = 2.0;
/// … and views whose heading is farther than this (°) from the goal's.
const HEADING_DEG: f32 = 75.0;
/// Passes over the training pairs.
const EPOCHS: usize = 12;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args
        .get(1)
        .context("usage: offset_probe MODEL_DIR [HOUSES] [GOALS] [OUT]")?;
    let houses: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(300);
    let goals: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(40);
    let out = args.get(4);
    let dev = Device::Cpu;
    let mut model = Model::load(Path::new(dir), Kernels::Zsel, &dev)?;
    model.freeze(Kernels::Zsel, &dev)?;
    let grid = model.manifest.reach_map_grid(GoalModality::Image);
    let encoder = model.goal_encoders[&GoalModality::Image].net.as_ref();
    let view = ViewEncoder {
        view: zsel_node::goal::ReachView::Image,
        encoder,
    };
    let seeds = train_houses(
        &zsel_train::config::SceneSet {
            split: Some("train".into()),
            count: Some(houses),
            seeds: None,
        },
        houses,
    )?;
    let worlds = Houses::generate(&seeds)?;
    let res = model.manifest.architecture.resolution;
    let cam = camera(res)?;
    let plan = ViewPlan {
        look_alikes: 3,
        ..ViewPlan::default()
    };
    let e = model.manifest.architecture.embedding_size;
    let mut pairs = ReachPairs::with_maps(e, grid);
    let mut offsets: Vec<[f32; 2]> = Vec::new();
    let mut house_of: Vec<usize> = Vec::new();
    for (h, world) in worlds.worlds.iter().enumerate() {
        let mut rng = SimRng::new(0x0ff5e7 ^ world.scene.seed());
        let mut goal_poses = Vec::new();
        let mut views = Vec::new();
        for g in 0..goals {
            let goal = random_pose(world, &mut rng)?;
            goal_poses.push(goal);
            for (p, positive) in plan_views(world, goal, plan, &mut rng)? {
                let off = goal_offset(goal, p);
                let turn = zsel_sim_bridge::metrics::heading_difference(p.heading, goal.heading);
                if (off[0].hypot(off[1])) <= RADIUS_M && turn <= HEADING_DEG.to_radians() {
                    views.push((g, p, positive));
                    offsets.push(off);
                    house_of.push(h);
                }
            }
        }
        let goal_inputs = pose_goal_inputs(world, &cam, &goal_poses, encoder)?;
        pairs.push_house(world, &cam, view, encoder, &goal_inputs, &views)?;
        if h % 50 == 49 {
            eprintln!("{} houses, {} pairs", h + 1, pairs.len());
        }
    }
    // Generation drops unhealthy houses: split what is there.
    let built = worlds.worlds.len();
    let held_from = built - built / 5;
    let (train, held): (Vec<u32>, Vec<u32>) =
        (0..pairs.len() as u32).partition(|&i| house_of[i as usize] < held_from);
    println!(
        "offset probe: {} pairs within {RADIUS_M} m and {HEADING_DEG}° of their goal, {} training, \
         {} held out (the last {} houses)",
        pairs.len(),
        train.len(),
        held.len(),
        built - held_from
    );
    let mut predicted = Vec::new();
    let vm = VarMap::new();
    for (axis, name) in ["ahead", "left"].iter().enumerate() {
        let target: Vec<f32> = offsets.iter().map(|o| o[axis]).collect();
        let vb = zsel_node::nn::init::seeded_var_builder(&vm, axis as u64 + 11, &dev).pp(*name);
        let head = ReachHead::new(e, grid, vb)?;
        let own: Vec<candle_core::Var> = vm
            .data()
            .lock()
            .expect("var map lock")
            .iter()
            .filter(|(k, _)| k.starts_with(&format!("{name}.")))
            .map(|(_, v)| v.clone())
            .collect();
        fit(&head, own, &pairs, &target, &train, axis as u64, &dev)?;
        let p = predict(&head, &pairs, &held, &dev)?;
        let y: Vec<f32> = held.iter().map(|&i| target[i as usize]).collect();
        let mean = train.iter().map(|&i| target[i as usize]).sum::<f32>() / train.len() as f32;
        let rmse = |p: &dyn Fn(usize) -> f32| {
            (y.iter()
                .enumerate()
                .map(|(k, v)| (p(k) - v).powi(2))
                .sum::<f32>()
                / y.len() as f32)
                .sqrt()
        };
        let (head_rmse, mean_rmse) = (rmse(&|k| p[k]), rmse(&|_| mean));
        println!(
            "{name}: held-out RMSE {head_rmse:.3} m (predicting the mean: {mean_rmse:.3} m), R² {:.3}",
            1.0 - (head_rmse / mean_rmse).powi(2)
        );
        predicted.push(p);
    }
    let sided: Vec<usize> = (0..held.len())
        .filter(|&k| offsets[held[k] as usize][1].abs() >= 0.5)
        .collect();
    let right_side = sided
        .iter()
        .filter(|&&k| (predicted[1][k] > 0.0) == (offsets[held[k] as usize][1] > 0.0))
        .count();
    if let Some(out) = out {
        // Both regressors' variables were made in `vm`; each fit trained only its own.
        vm.save(out)?;
        println!("saved the regressors to {out}");
    }
    println!(
        "side: right for {right_side} of {} held-out views with the goal ≥ 0.5 m to one side ({:.1} %)",
        sided.len(),
        100.0 * right_side as f64 / sided.len().max(1) as f64
    );
    Ok(())
}

/// The goal pose's position seen from `view`: [metres ahead, metres to the left].
fn goal_offset(goal: Pose, view: Pose) -> [f32; 2] {
    let d = goal.position - view.position;
    let (sin, cos) = view.heading.sin_cos();
    [d.x * cos + d.y * sin, -d.x * sin + d.y * cos]
}

/// Fits `head` (a fresh head of the reach head's shape, whose variables are `vars`) by mean
/// squared error to `target`.
fn fit(
    head: &ReachHead,
    vars: Vec<candle_core::Var>,
    pairs: &ReachPairs,
    target: &[f32],
    train: &[u32],
    seed: u64,
    dev: &Device,
) -> Result<()> {
    let mut opt = AdamW::new(
        vars,
        ParamsAdamW {
            lr: 1e-3,
            weight_decay: 1e-4,
            ..Default::default()
        },
    )?;
    let mut order = train.to_vec();
    let mut rng = StdRng::seed_from_u64(seed);
    for epoch in 0..EPOCHS {
        order.shuffle(&mut rng);
        let mut total = 0.0;
        for b in order.chunks(256) {
            let y: Vec<f32> = b.iter().map(|&i| target[i as usize]).collect();
            let y = Tensor::from_vec(y, b.len(), dev)?;
            let loss = candle_nn::loss::mse(&logits(head, pairs, b, dev)?, &y)?;
            opt.backward_step(&loss)?;
            total += loss.to_scalar::<f32>()? as f64 * b.len() as f64;
        }
        eprintln!(
            "axis {seed} epoch {epoch}: training MSE {:.4}",
            total / order.len() as f64
        );
    }
    Ok(())
}

/// The head's outputs for pairs `idx`, in chunks.
fn predict(head: &ReachHead, pairs: &ReachPairs, idx: &[u32], dev: &Device) -> Result<Vec<f32>> {
    let mut out = Vec::with_capacity(idx.len());
    for chunk in idx.chunks(2048) {
        out.extend(logits(head, pairs, chunk, dev)?.to_vec1::<f32>()?);
    }
    Ok(out)
}
