//! `zsel_train train-goal-offset`: fits a model's goal-offset head (`zsel_node::nn::goal_offset`:
//! metres ahead and to the left of the view where the goal pose lies) on the features its image
//! reach head compares, with f_G^I frozen, and writes it into the model folder
//! (`goal_offset_image.safetensors`, the manifest's `goal_offset_head_by_modality`, and
//! `goal_offset_image.json` saying how it was trained and how well it does on held-out houses).
//!
//! The pairs are the reach head's kind of views (a positive, three look-alikes, a near negative
//! per goal pose; `reach_pairs::plan_views`) kept within `RADIUS_M` and `HEADING_DEG` of their
//! goal: the last mile, where the head fires. Each regressor is fitted alone by mean squared
//! error. The decoding changes only with `--last-mile-side`, a choice made on validation houses.

use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};
use glam::Vec2;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::Serialize;
use zsel_msgs::GoalModality;
use zsel_node::goal::ReachView;
use zsel_node::model_files::{save_vars, Manifest, Model};
use zsel_node::nn::init::seeded_var_builder;
use zsel_node::nn::{Kernels, ReachHead};
use zsel_sim_bridge::metrics::heading_difference;
use zsel_sim_bridge::scene::{Pose, SimRng};
use zsel_sim_bridge::task::World;

use crate::embed::ViewEncoder;
use crate::pipeline::{first_train_houses, log};
use crate::reach_pairs::{plan_views, pose_goal_inputs, ReachPairs, ViewPlan};
use crate::sim_views::{camera, random_pose, Houses};
use crate::train_reach::{logits, write_report};

/// File the image goals' offset head is written to inside the model folder.
pub const GOAL_OFFSET_FILE: &str = "goal_offset_image.safetensors";
/// Views farther than this (m) from their goal pose are left out: the last mile.
pub const RADIUS_M: f32 = 2.0;
/// … and views whose heading is farther than this (°) from the goal's.
pub const HEADING_DEG: f32 = 75.0;
/// Sighted views (`--sighted-views`) lie at most this far (m) from their goal position …
pub const SIGHT_RADIUS_M: f32 = 4.5;
/// … and at least this far: nearer ones are the last mile's.
const SIGHT_MIN_M: f32 = 1.0;
/// … with the goal position within this angle (°) of the view's axis (the camera sees ±45°).
const SIGHT_BEARING_DEG: f32 = 35.0;
/// Gate views (`--gate-views`) lie within this distance (m) of their goal position, at any
/// heading: where the decoding asks the head.
pub const GATE_RADIUS_M: f32 = 3.0;
/// The gate's positives: views within `GATE_RADIUS_M` facing within this angle (°) of the goal
/// view, where the offsets mean something (facing away, they are guesses about what is out
/// of view).
pub const GATE_HEADING_DEG: f32 = 45.0;
/// Look-alike views per goal pose (with the positive and the near negative).
const LOOK_ALIKES: usize = 3;
/// Pairs per AdamW step.
const BATCH: usize = 256;
/// The side is scored on held-out views at least this far (m) to one side of the goal.
const SIDED_M: f32 = 0.5;

/// How to fit the head.
#[derive(Clone, Debug, Serialize)]
pub struct GoalOffsetTraining {
    /// Training houses: the first N of the train split (the last fifth are held out).
    pub houses: usize,
    /// Goal poses per house.
    pub goals_per_house: usize,
    /// Passes over the training pairs.
    pub epochs: usize,
    /// AdamW learning rate.
    pub lr: f64,
    /// Written into the manifest's `decoding.last_mile_side_by_modality.image` when set.
    pub last_mile_side: Option<f32>,
    /// Per goal pose, this many more views from which the goal position is in sight, 1 to
    /// `SIGHT_RADIUS_M` away (`sighted_pose`), so that homing can steer from across a room.
    #[serde(default)]
    pub sighted_views: usize,
    /// Per goal pose, this many more views anywhere within `GATE_RADIUS_M`, at any heading,
    /// for a third regressor (`gate.*`): the probability that the view faces within
    /// `GATE_HEADING_DEG` of the goal view there (`gate_label`). They do not train the offsets.
    #[serde(default)]
    pub gate_views: usize,
    /// The backbone block whose maps the head correlates (None: the image reach head's).
    #[serde(default)]
    pub map_block: Option<usize>,
}

/// How one regressor does on the held-out houses.
#[derive(Clone, Debug, Serialize)]
pub struct AxisScore {
    /// Root mean squared error (m).
    pub rmse_m: f64,
    /// The same when predicting the training mean (m).
    pub mean_rmse_m: f64,
    /// 1 − (rmse / mean_rmse)².
    pub r2: f64,
}

#[derive(Serialize)]
struct GoalOffsetReport {
    settings: GoalOffsetTraining,
    train_pairs: usize,
    held_out_pairs: usize,
    held_out_houses: usize,
    ahead: AxisScore,
    left: AxisScore,
    /// Share of held-out views ≥ `SIDED_M` to one side of the goal whose side is right.
    side_right: f64,
    /// The gate on held-out views (with `gate_views`).
    gate: Option<GateScore>,
    /// The offsets on the held-out gate views that are the gate's positives (within
    /// `GATE_RADIUS_M`, facing within `GATE_HEADING_DEG`): where a gated decoding uses them.
    /// No such view trains the offsets.
    gate_positive_offsets: Option<OffsetScore>,
    data_seconds: f64,
    train_seconds: f64,
}

/// The goal pose's position seen from `view`: [metres ahead, metres to the left].
pub fn goal_offset(goal: Pose, view: Pose) -> [f32; 2] {
    let d = goal.position - view.position;
    let (sin, cos) = view.heading.sin_cos();
    [d.x * cos + d.y * sin, -d.x * sin + d.y * cos]
}

/// How the gate does on the held-out houses' views.
#[derive(Clone, Debug, Serialize)]
pub struct GateScore {
    /// Binary cross-entropy.
    pub bce: f64,
    /// Right at 0.5.
    pub accuracy: f64,
    /// Share of held-out views that are positives.
    pub positive_share: f64,
}

/// How the offsets do on a set of held-out views.
#[derive(Clone, Debug, Serialize)]
pub struct OffsetScore {
    /// Views.
    pub views: usize,
    /// Median distance from the view to the goal (m).
    pub median_distance_m: f64,
    /// Median distance from the guess to the goal (m).
    pub median_error_m: f64,
    /// Median of error / distance.
    pub median_relative_error: f64,
    /// Share of views whose guess is within half the distance.
    pub within_half_distance: f64,
}

/// `OffsetScore` of guesses `predicted` for true offsets `truth`.
pub fn offset_score(predicted: &[[f32; 2]], truth: &[[f32; 2]]) -> OffsetScore {
    let median = |mut v: Vec<f64>| -> f64 {
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    let d: Vec<f64> = truth.iter().map(|t| t[0].hypot(t[1]) as f64).collect();
    let e: Vec<f64> = predicted
        .iter()
        .zip(truth)
        .map(|(p, t)| (p[0] - t[0]).hypot(p[1] - t[1]) as f64)
        .collect();
    let rel: Vec<f64> = e.iter().zip(&d).map(|(e, d)| e / d.max(0.05)).collect();
    OffsetScore {
        views: truth.len(),
        median_distance_m: median(d),
        median_error_m: median(e),
        within_half_distance: rel.iter().filter(|&&r| r <= 0.5).count() as f64
            / rel.len().max(1) as f64,
        median_relative_error: median(rel),
    }
}

/// The gate's label: `view` lies within `GATE_RADIUS_M` of `goal`'s position and faces within
/// `GATE_HEADING_DEG` of its heading.
pub fn gate_label(goal: Pose, view: Pose) -> bool {
    goal.position.distance(view.position) <= GATE_RADIUS_M
        && heading_difference(view.heading, goal.heading) <= GATE_HEADING_DEG.to_radians()
}

/// A navigable pose within `GATE_RADIUS_M` of `goal`'s position (uniform over the disc) at a
/// uniform heading; None when a dozen tries find none.
pub fn gate_pose(world: &World, goal: Pose, rng: &mut SimRng) -> Option<Pose> {
    for _ in 0..12 {
        let r = GATE_RADIUS_M * rng.uniform(0.0, 1.0).sqrt();
        let a = rng.uniform(-std::f32::consts::PI, std::f32::consts::PI);
        let at = goal.position + Vec2::new(a.cos(), a.sin()) * r;
        if world.grid.is_navigable(at) {
            return Some(Pose {
                position: at,
                heading: rng.uniform(-std::f32::consts::PI, std::f32::consts::PI),
            });
        }
    }
    None
}

/// A view from which `goal`'s position is in sight: `SIGHT_MIN_M`–`SIGHT_RADIUS_M` away on
/// the side the goal view looks from (so the view sees what the goal view sees, from
/// farther), navigable, with a clear sight line at eye height, the goal position within
/// `SIGHT_BEARING_DEG` of its axis and its heading within `HEADING_DEG` of the goal's; None
/// when a dozen tries find none.
pub fn sighted_pose(world: &World, goal: Pose, rng: &mut SimRng) -> Option<Pose> {
    let (lo, hi) = (SIGHT_MIN_M * SIGHT_MIN_M, SIGHT_RADIUS_M * SIGHT_RADIUS_M);
    for _ in 0..12 {
        let r = rng.uniform(lo, hi).sqrt();
        let behind = goal.heading + rng.uniform(-1.0, 1.0) * HEADING_DEG.to_radians();
        let at = goal.position - Vec2::new(behind.cos(), behind.sin()) * r;
        if !world.grid.is_navigable(at) || !world.occlusion.clear(at, goal.position, None) {
            continue;
        }
        let to_goal = goal.position - at;
        let bearing = SIGHT_BEARING_DEG.to_radians();
        let view = Pose {
            position: at,
            heading: to_goal.y.atan2(to_goal.x) + rng.uniform(-bearing, bearing),
        };
        if heading_difference(view.heading, goal.heading) <= HEADING_DEG.to_radians() {
            return Some(view);
        }
    }
    None
}

/// Last-mile pairs of the houses: features as the image reach head sees them, each with where
/// its goal lies and the house it comes from.
struct OffsetPairs {
    pairs: ReachPairs,
    offsets: Vec<[f32; 2]>,
    house_of: Vec<usize>,
    /// A gate view: it trains the gate only.
    gate_only: Vec<bool>,
}

fn offset_pairs(
    houses: &Houses,
    model: &Model,
    encoder: &dyn zsel_node::goal::GoalEncoder,
    goals: usize,
    sighted: usize,
    gated: usize,
    grid: Option<zsel_node::nn::MapGrid>,
) -> Result<OffsetPairs> {
    let view = ViewEncoder {
        view: ReachView::Image,
        encoder,
    };
    let cam = camera(model.manifest.architecture.resolution)?;
    let plan = ViewPlan {
        look_alikes: LOOK_ALIKES,
        ..ViewPlan::default()
    };
    let e = model.manifest.architecture.embedding_size;
    let mut out = OffsetPairs {
        pairs: ReachPairs::with_maps(e, grid),
        offsets: Vec::new(),
        house_of: Vec::new(),
        gate_only: Vec::new(),
    };
    for (h, world) in houses.worlds.iter().enumerate() {
        let mut rng = SimRng::new(0x0ff5e7 ^ world.scene.seed());
        let mut goal_poses = Vec::new();
        let mut views = Vec::new();
        for g in 0..goals {
            let goal = random_pose(world, &mut rng)?;
            goal_poses.push(goal);
            // The pairs' labels are the gate's.
            for (p, _) in plan_views(world, goal, plan, &mut rng)? {
                let off = goal_offset(goal, p);
                let turn = heading_difference(p.heading, goal.heading);
                if off[0].hypot(off[1]) <= RADIUS_M && turn <= HEADING_DEG.to_radians() {
                    views.push((g, p, gate_label(goal, p)));
                    out.offsets.push(off);
                    out.house_of.push(h);
                    out.gate_only.push(false);
                }
            }
            for p in (0..sighted).filter_map(|_| sighted_pose(world, goal, &mut rng)) {
                views.push((g, p, gate_label(goal, p)));
                out.offsets.push(goal_offset(goal, p));
                out.house_of.push(h);
                out.gate_only.push(false);
            }
            for p in (0..gated).filter_map(|_| gate_pose(world, goal, &mut rng)) {
                views.push((g, p, gate_label(goal, p)));
                out.offsets.push(goal_offset(goal, p));
                out.house_of.push(h);
                out.gate_only.push(true);
            }
        }
        let goal_inputs = pose_goal_inputs(world, &cam, &goal_poses, encoder)?;
        out.pairs
            .push_house(world, &cam, view, encoder, &goal_inputs, &views)?;
        if h % 50 == 49 {
            log(&format!("{} houses, {} pairs", h + 1, out.pairs.len()));
        }
    }
    Ok(out)
}

/// Fits `head` (fresh, of the reach head's shape; its variables are `vars`) by mean squared
/// error to `target` on pairs `train`.
#[allow(clippy::too_many_arguments)]
fn fit(
    head: &ReachHead,
    vars: Vec<Var>,
    pairs: &ReachPairs,
    target: &[f32],
    train: &[u32],
    settings: &GoalOffsetTraining,
    seed: u64,
    dev: &Device,
    loss_of: fn(&Tensor, &Tensor) -> Result<Tensor>,
) -> Result<()> {
    let mut opt = AdamW::new(
        vars,
        ParamsAdamW {
            lr: settings.lr,
            weight_decay: 1e-4,
            ..Default::default()
        },
    )?;
    let mut order = train.to_vec();
    let mut rng = StdRng::seed_from_u64(seed);
    for epoch in 0..settings.epochs {
        order.shuffle(&mut rng);
        let mut total = 0.0;
        for b in order.chunks(BATCH) {
            let y: Vec<f32> = b.iter().map(|&i| target[i as usize]).collect();
            let y = Tensor::from_vec(y, b.len(), dev)?;
            let loss = loss_of(&logits(head, pairs, b, dev)?, &y)?;
            opt.backward_step(&loss)?;
            total += loss.to_scalar::<f32>()? as f64 * b.len() as f64;
        }
        log(&format!(
            "goal offset head {seed} epoch {epoch}: training loss {:.4}",
            total / order.len().max(1) as f64
        ));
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

/// RMSE of `predicted` against `truth`, beside that of predicting `mean`.
fn axis_score(predicted: &[f32], truth: &[f32], mean: f32) -> AxisScore {
    let rmse = |p: &dyn Fn(usize) -> f32| {
        let n = truth.len().max(1) as f64;
        (truth
            .iter()
            .enumerate()
            .map(|(k, v)| ((p(k) - v) as f64).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
    };
    let (rmse_m, mean_rmse_m) = (rmse(&|k| predicted[k]), rmse(&|_| mean));
    AxisScore {
        rmse_m,
        mean_rmse_m,
        r2: 1.0 - (rmse_m / mean_rmse_m).powi(2),
    }
}

/// A fresh head of the reach head's shape under `name` in `vm`, with its own variables (each
/// fit trains only its own).
fn fresh_head(
    vm: &VarMap,
    name: &str,
    seed: u64,
    e: usize,
    grid: Option<zsel_node::nn::MapGrid>,
    dev: &Device,
) -> Result<(ReachHead, Vec<Var>)> {
    let head = ReachHead::new(e, grid, seeded_var_builder(vm, seed, dev).pp(name))?;
    let prefix = format!("{name}.");
    let own = vm
        .data()
        .lock()
        .expect("var map lock")
        .iter()
        .filter(|(k, _)| k.starts_with(&prefix))
        .map(|(_, v)| v.clone())
        .collect();
    Ok((head, own))
}

/// BCE and accuracy of gate logits `z` against labels `y`.
pub(crate) fn gate_score(z: &[f32], y: &[f32]) -> Result<GateScore> {
    let n = z.len().max(1) as f64;
    let column = |v: &[f32]| Tensor::from_slice(v, v.len(), &Device::Cpu);
    let bce =
        crate::pretrain::bce_with_logits(&column(z)?, &column(y)?)?.to_scalar::<f32>()? as f64;
    let right = z
        .iter()
        .zip(y)
        .filter(|(&z, &y)| (z >= 0.0) == (y > 0.5))
        .count();
    Ok(GateScore {
        bce,
        accuracy: right as f64 / n,
        positive_share: y.iter().filter(|&&y| y > 0.5).count() as f64 / n,
    })
}

/// The command: pairs, the two fits, held-out scores, files.
pub fn run_train_goal_offset(
    model_dir: &Path,
    settings: &GoalOffsetTraining,
    kernels: Kernels,
) -> Result<()> {
    let dev = Device::Cpu;
    let mut manifest = Manifest::read(model_dir)?;
    if manifest.reach_head_file(GoalModality::Image).is_none() {
        bail!(
            "model {}: the goal-offset head reads the image reach head's features, and the \
             manifest names no image reach head (train-reach-head first)",
            model_dir.display()
        )
    }
    manifest.goal_offset_head_by_modality.insert(
        GoalModality::Image.name().to_string(),
        GOAL_OFFSET_FILE.into(),
    );
    // The gate's tensors are written only when it is trained; a decoding that reads it needs
    // them.
    if settings.gate_views > 0 {
        manifest
            .goal_offset_gated
            .insert(GoalModality::Image.name().to_string());
    } else {
        manifest
            .goal_offset_gated
            .remove(GoalModality::Image.name());
        manifest
            .decoding
            .offset_gate_from_by_modality
            .remove(GoalModality::Image.name());
    }
    if let Some(side) = settings.last_mile_side {
        manifest
            .decoding
            .last_mile_side_by_modality
            .insert(GoalModality::Image.name().to_string(), side);
    }
    manifest.check().context("the manifest with this head")?;
    let mut model = Model::load(model_dir, kernels, &dev)?;
    model.freeze(kernels, &dev)?;
    let encoder = model
        .goal_encoders
        .get(&GoalModality::Image)
        .context("the goal-offset head needs the image-goal encoder f_G^I")?
        .net
        .as_ref();
    let seeds = first_train_houses(settings.houses)?;
    let t0 = Instant::now();
    let houses = Houses::generate(&seeds)?;
    let grid = match settings.map_block {
        None => model.manifest.reach_map_grid(GoalModality::Image),
        Some(block) => Some(model.manifest.map_grid(block)?),
    };
    let data = offset_pairs(
        &houses,
        &model,
        encoder,
        settings.goals_per_house,
        settings.sighted_views,
        settings.gate_views,
        grid,
    )?;
    // Generation drops unhealthy houses: split what is there.
    let built = houses.worlds.len();
    let held_from = built - built / 5;
    let (gate_train, gate_held): (Vec<u32>, Vec<u32>) =
        (0..data.pairs.len() as u32).partition(|&i| data.house_of[i as usize] < held_from);
    let offsets_only = |idx: &[u32]| -> Vec<u32> {
        idx.iter()
            .copied()
            .filter(|&i| !data.gate_only[i as usize])
            .collect()
    };
    let (train, held) = (offsets_only(&gate_train), offsets_only(&gate_held));
    if train.is_empty() || held.is_empty() {
        bail!(
            "{} pairs from {built} houses leave none to train on or to hold out: use more houses",
            data.pairs.len()
        )
    }
    let data_seconds = t0.elapsed().as_secs_f64();
    log(&format!(
        "goal offset: {} pairs within {RADIUS_M} m and {HEADING_DEG}° of their goal (and {} \
         sighted views per goal) and {} gate views; offsets from {} training, {} held out (the \
         last {} houses), in {data_seconds:.0} s",
        data.pairs.len() - data.gate_only.iter().filter(|g| **g).count(),
        settings.sighted_views,
        data.gate_only.iter().filter(|g| **g).count(),
        train.len(),
        held.len(),
        built - held_from
    ));
    let t1 = Instant::now();
    let e = model.manifest.architecture.embedding_size;
    let vm = VarMap::new();
    let mut scores = Vec::new();
    let mut predicted = Vec::new();
    // The held-out gate views that are the gate's positives, scored for the offsets apart.
    let gate_positives: Vec<u32> = gate_held
        .iter()
        .copied()
        .filter(|&i| data.gate_only[i as usize] && data.pairs.labels[i as usize] > 0.5)
        .collect();
    let mut gate_positive_guesses = vec![[0.0f32; 2]; gate_positives.len()];
    for (axis, name) in ["ahead", "left"].iter().enumerate() {
        let target: Vec<f32> = data.offsets.iter().map(|o| o[axis]).collect();
        let (head, own) = fresh_head(&vm, name, axis as u64 + 11, e, grid, &dev)?;
        fit(
            &head,
            own,
            &data.pairs,
            &target,
            &train,
            settings,
            axis as u64,
            &dev,
            |z, y| Ok(candle_nn::loss::mse(z, y)?),
        )?;
        for (k, v) in predict(&head, &data.pairs, &gate_positives, &dev)?
            .into_iter()
            .enumerate()
        {
            gate_positive_guesses[k][axis] = v;
        }
        let p = predict(&head, &data.pairs, &held, &dev)?;
        let truth: Vec<f32> = held.iter().map(|&i| target[i as usize]).collect();
        let mean = train.iter().map(|&i| target[i as usize]).sum::<f32>() / train.len() as f32;
        let s = axis_score(&p, &truth, mean);
        log(&format!(
            "{name}: held-out RMSE {:.3} m (predicting the mean: {:.3} m), R² {:.3}",
            s.rmse_m, s.mean_rmse_m, s.r2
        ));
        scores.push(s);
        predicted.push(p);
    }
    let gate = if settings.gate_views > 0 {
        let (head, own) = fresh_head(&vm, "gate", 13, e, grid, &dev)?;
        let labels = &data.pairs.labels;
        fit(
            &head,
            own,
            &data.pairs,
            labels,
            &gate_train,
            settings,
            2,
            &dev,
            crate::pretrain::bce_with_logits,
        )?;
        let z = predict(&head, &data.pairs, &gate_held, &dev)?;
        let s = gate_score(
            &z,
            &gate_held
                .iter()
                .map(|&i| labels[i as usize])
                .collect::<Vec<_>>(),
        )?;
        log(&format!(
            "gate: held-out BCE {:.3}, accuracy {:.1} % ({:.1} % positives, {} views)",
            s.bce,
            100.0 * s.accuracy,
            100.0 * s.positive_share,
            gate_held.len()
        ));
        Some(s)
    } else {
        None
    };
    let gate_positive_offsets = (!gate_positives.is_empty()).then(|| {
        let truth: Vec<[f32; 2]> = gate_positives
            .iter()
            .map(|&i| data.offsets[i as usize])
            .collect();
        let s = offset_score(&gate_positive_guesses, &truth);
        log(&format!(
            "offsets on {} held-out gate positives: median error {:.2} m at {:.2} m, median \
             relative error {:.2}, {:.1} % within half the distance",
            s.views,
            s.median_error_m,
            s.median_distance_m,
            s.median_relative_error,
            100.0 * s.within_half_distance
        ));
        s
    });
    let train_seconds = t1.elapsed().as_secs_f64();
    let sided: Vec<usize> = (0..held.len())
        .filter(|&k| data.offsets[held[k] as usize][1].abs() >= SIDED_M)
        .collect();
    let right = sided
        .iter()
        .filter(|&&k| (predicted[1][k] > 0.0) == (data.offsets[held[k] as usize][1] > 0.0))
        .count();
    let side_right = right as f64 / sided.len().max(1) as f64;
    log(&format!(
        "side: right for {right} of {} held-out views with the goal ≥ {SIDED_M} m to one side \
         ({:.1} %)",
        sided.len(),
        100.0 * side_right
    ));
    // The decoding feeds a goal-offset head the features its reach head compared, so a head
    // on another block's maps is scored, not written into the model.
    let reach_grid = model.manifest.reach_map_grid(GoalModality::Image);
    let report_name = if grid == reach_grid {
        // Both regressors' variables were made in `vm`, each fit trained only its own.
        save_vars(&vm, &model_dir.join(GOAL_OFFSET_FILE), manifest.storage)?;
        manifest.write(model_dir)?;
        GOAL_OFFSET_FILE.to_string()
    } else {
        log(&format!(
            "a head on {grid:?} maps is scored only: the decoding feeds goal-offset heads the \
             image reach head's features ({reach_grid:?}); the model is unchanged"
        ));
        GOAL_OFFSET_FILE.replace(".safetensors", "_scored_only.safetensors")
    };
    let [ahead, left]: [AxisScore; 2] = scores.try_into().expect("two axes");
    let report = GoalOffsetReport {
        settings: settings.clone(),
        train_pairs: train.len(),
        held_out_pairs: held.len(),
        held_out_houses: built - held_from,
        ahead,
        left,
        side_right,
        gate,
        gate_positive_offsets,
        data_seconds,
        train_seconds,
    };
    write_report(model_dir, &report_name, &report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_goal_offset_is_in_the_views_own_frame() {
        let at = |x: f32, y: f32, heading: f32| Pose {
            position: Vec2::new(x, y),
            heading,
        };
        let close =
            |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5;
        // Facing +x, a goal 1 m along +x is ahead; along +y it is to the left.
        assert!(close(
            goal_offset(at(1.0, 0.0, 0.0), at(0.0, 0.0, 0.0)),
            [1.0, 0.0]
        ));
        assert!(close(
            goal_offset(at(0.0, 1.0, 0.0), at(0.0, 0.0, 0.0)),
            [0.0, 1.0]
        ));
        // Facing +y, the +x goal is to the right.
        let q = std::f32::consts::FRAC_PI_2;
        assert!(close(
            goal_offset(at(1.0, 0.0, 0.0), at(0.0, 0.0, q)),
            [0.0, -1.0]
        ));
    }

    #[test]
    fn sighted_views_see_the_goal_position_from_across_the_room() -> Result<()> {
        let houses = Houses::generate(&crate::sim_views::healthy_seeds(&[11, 12]))?;
        let mut rng = SimRng::new(5);
        let mut found = 0;
        for world in &houses.worlds {
            for _ in 0..40 {
                let goal = random_pose(world, &mut rng)?;
                let Some(v) = sighted_pose(world, goal, &mut rng) else {
                    continue;
                };
                found += 1;
                let [ahead, left] = goal_offset(goal, v);
                let d = ahead.hypot(left);
                assert!(
                    (SIGHT_MIN_M - 1e-4..=SIGHT_RADIUS_M + 1e-4).contains(&d),
                    "{d}"
                );
                // In front of the camera, inside its half field of view, and unoccluded.
                assert!(
                    ahead > 0.0 && left.atan2(ahead).abs() <= SIGHT_BEARING_DEG.to_radians() + 1e-4
                );
                assert!(world.grid.is_navigable(v.position));
                assert!(world.occlusion.clear(v.position, goal.position, None));
                assert!(
                    heading_difference(v.heading, goal.heading) <= HEADING_DEG.to_radians() + 1e-4
                );
            }
        }
        // Most goal poses have such a view.
        assert!(found >= 40, "{found} of 80");
        Ok(())
    }

    #[test]
    fn gate_views_lie_near_the_goal_and_are_labelled_by_their_heading() -> Result<()> {
        let houses = Houses::generate(&crate::sim_views::healthy_seeds(&[11, 12]))?;
        let mut rng = SimRng::new(7);
        let (mut found, mut positives) = (0, 0);
        for world in &houses.worlds {
            for _ in 0..40 {
                let goal = random_pose(world, &mut rng)?;
                let Some(v) = gate_pose(world, goal, &mut rng) else {
                    continue;
                };
                found += 1;
                assert!(goal.position.distance(v.position) <= GATE_RADIUS_M + 1e-4);
                assert!(world.grid.is_navigable(v.position));
                let aligned =
                    heading_difference(v.heading, goal.heading) <= GATE_HEADING_DEG.to_radians();
                assert_eq!(gate_label(goal, v), aligned);
                positives += aligned as usize;
            }
        }
        // Any heading: about a quarter face the goal view's way.
        assert!(found >= 60, "{found} of 80");
        assert!(
            (5..=found / 2).contains(&positives),
            "{positives} of {found}"
        );
        // Facing its way but too far is a negative.
        let goal = Pose {
            position: Vec2::ZERO,
            heading: 0.0,
        };
        let at = |x: f32, heading: f32| Pose {
            position: Vec2::new(x, 0.0),
            heading,
        };
        assert!(gate_label(goal, at(-2.0, 0.3)));
        assert!(!gate_label(goal, at(-2.0, 1.0)));
        assert!(!gate_label(goal, at(-3.5, 0.0)));
        Ok(())
    }

    #[test]
    fn writes_the_head_into_the_model_and_refuses_a_model_without_a_reach_head() -> Result<()> {
        let dev = Device::Cpu;
        let dir = std::env::temp_dir().join(format!("zsel_goal_offset_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut manifest = Manifest::reference(32);
        manifest.goal_encoders.retain(|m, _| m == "image");
        Model::init(manifest.clone(), 2, Kernels::Stock, &dev)?.save(&dir)?;
        let settings = GoalOffsetTraining {
            houses: 5,
            goals_per_house: 3,
            epochs: 1,
            lr: 1e-3,
            last_mile_side: Some(0.5),
            sighted_views: 2,
            gate_views: 2,
            map_block: None,
        };
        let e = format!(
            "{:#}",
            run_train_goal_offset(&dir, &settings, Kernels::Stock).unwrap_err()
        );
        assert!(e.contains("image reach head"), "{e}");
        manifest.reach_head = Some("reach_head.safetensors".into());
        manifest.reach_head_sees_maps.insert("image".into());
        manifest.decoding.set_stop_source_for(
            GoalModality::Image,
            zsel_node::model_files::StopSource::ReachHead,
        );
        Model::init(manifest, 2, Kernels::Stock, &dev)?.save(&dir)?;
        run_train_goal_offset(&dir, &settings, Kernels::Stock)?;
        let loaded = Model::load(&dir, Kernels::Stock, &dev)?;
        assert!(loaded.goal_offset_heads.contains_key(&GoalModality::Image));
        assert_eq!(
            loaded
                .manifest
                .decoding
                .last_mile_side_for(GoalModality::Image),
            Some(0.5)
        );
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(
            dir.join("goal_offset_image.json"),
        )?)?;
        assert!(report["train_pairs"].as_u64().unwrap() > 0, "{report}");
        assert!(report["left"]["r2"].is_number(), "{report}");
        // With gate views the gate is fitted, listed and scored.
        assert!(report["gate"]["accuracy"].is_number(), "{report}");
        assert!(loaded.manifest.goal_offset_gated.contains("image"));
        assert!(loaded.goal_offset_heads[&GoalModality::Image].net.gated());
        // A head on another block's maps is scored only: the model keeps the head it had.
        let head_before = std::fs::read(dir.join(GOAL_OFFSET_FILE))?;
        let other_block = GoalOffsetTraining {
            map_block: Some(2),
            ..settings
        };
        run_train_goal_offset(&dir, &other_block, Kernels::Stock)?;
        assert!(dir.join("goal_offset_image_scored_only.json").exists());
        assert_eq!(std::fs::read(dir.join(GOAL_OFFSET_FILE))?, head_before);
        Model::load(&dir, Kernels::Stock, &dev)?;
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn the_score_is_r2_against_predicting_the_mean() {
        let truth = [0.0f32, 1.0, 2.0, 3.0];
        let perfect = axis_score(&truth, &truth, 1.5);
        assert!(perfect.rmse_m < 1e-9 && (perfect.r2 - 1.0).abs() < 1e-9);
        let mean = axis_score(&[1.5; 4], &truth, 1.5);
        assert!(mean.r2.abs() < 1e-9, "{mean:?}");
    }
}
