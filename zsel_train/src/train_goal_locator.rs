//! `zsel_train train-goal-locator`: fits a model's goal locator (`zsel_node::nn::goal_locator`)
//! on rendered views of training houses with f_G^I frozen, and writes it into the model folder
//! (`goal_locator_image.safetensors` and `goal_locator_image.json`: how it was trained and how
//! well it does on held-out houses).
//!
//! Per goal pose (a random navigable pose), views anywhere within `GATE_RADIUS_M` at any
//! heading (`gate_pose`: where the decoding asks where the goal is) and views that see the goal
//! position from across a room (`sighted_pose`). Both views' first-block maps are kept (no
//! pixels). The loss: squared error of the offsets and of the turn's sine and cosine on views
//! turned at most `TRAIN_TURN_DEG` from the goal view (farther, the views share too little for
//! the offsets to mean anything), and the BCE of "faces within `GATE_HEADING_DEG`" on all.

use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use candle_core::{DType, Device, Tensor, D};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::Serialize;
use zsel_msgs::GoalModality;
use zsel_node::goal::ReachView;
use zsel_node::model_files::{save_vars, Model};
use zsel_node::nn::goal_locator::{pair_feature_count, pair_features};
use zsel_node::nn::init::seeded_var_builder;
use zsel_node::nn::{GoalLocator, Kernels, Location, LOCATOR_MAP_BLOCK};
use zsel_sim_bridge::scene::{wrap_angle, SimRng};

use crate::embed::{goal_features, ViewEncoder};
use crate::pipeline::{first_train_houses, log};
use crate::reach_pairs::{pose_goal_inputs, render_view_inputs};
use crate::sim_views::{camera, random_pose, Houses};
use crate::train_goal_offset::{
    gate_label, gate_pose, gate_score, goal_offset, offset_score, sighted_pose, GateScore,
    OffsetScore,
};
use crate::train_reach::write_report;

/// File the image goals' locator is written to inside the model folder.
pub const GOAL_LOCATOR_FILE: &str = "goal_locator_image.safetensors";
/// Offsets and turns are learnt from views turned at most this far (°) from the goal view.
pub const TRAIN_TURN_DEG: f32 = 75.0;
/// Weight of the turn's loss beside the offsets'.
const TURN_WEIGHT: f64 = 0.5;

/// How to fit the locator (also `train-goal-locator`'s options).
#[derive(Clone, Debug, Serialize, clap::Args)]
pub struct GoalLocatorTraining {
    /// Training houses: the first N of the train split (the last fifth are held out).
    #[arg(long, default_value_t = 400)]
    pub houses: usize,
    /// Goal poses per house.
    #[arg(long, default_value_t = 40)]
    pub goals_per_house: usize,
    /// Views per goal pose within 3 m of it, at any heading.
    #[arg(long, default_value_t = 6)]
    pub near_views: usize,
    /// Views per goal pose that see the goal position from 1–4.5 m.
    #[arg(long, default_value_t = 2)]
    pub sighted_views: usize,
    /// Views per goal pose anywhere in the house: "faces the goal view's way" negatives
    /// (mostly) from where the reach head fires far from the goal; they train no offsets.
    #[arg(long, default_value_t = 1)]
    #[serde(default)]
    pub far_views: usize,
    /// Passes over the training views.
    #[arg(long, default_value_t = 20)]
    pub epochs: usize,
    /// AdamW learning rate (cosine-annealed to a tenth).
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Views per AdamW step.
    #[arg(long, default_value_t = 256)]
    pub batch: usize,
}

/// The locator on the held-out houses.
#[derive(Clone, Debug, Serialize)]
pub struct LocatorScore {
    /// Offsets on the near views facing within 45° of the goal view (the gate's positives).
    pub facing_offsets: OffsetScore,
    /// Offsets on the sighted views.
    pub sighted_offsets: OffsetScore,
    /// Median error of the turn (°) on views turned at most `TRAIN_TURN_DEG`.
    pub median_turn_error_deg: f64,
    /// "Faces the goal view's way" on the near and far views.
    pub facing: GateScore,
}

#[derive(Serialize)]
struct GoalLocatorReport {
    settings: GoalLocatorTraining,
    train_views: usize,
    held_out_views: usize,
    held_out_houses: usize,
    held_out: LocatorScore,
    data_seconds: f64,
    train_seconds: f64,
}

/// Where a view was drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ViewKind {
    /// Within `GATE_RADIUS_M` of the goal, any heading.
    Near,
    /// In sight of the goal position from 1–4.5 m.
    Sighted,
    /// Anywhere in the house.
    Far,
}

/// One house-set's views: the locator's features of each (view, goal) pair, truths.
struct LocatorViews {
    /// Floats per pair (`pair_feature_count`).
    feature_len: usize,
    channels: usize,
    side: usize,
    features: Vec<f32>,
    offsets: Vec<[f32; 2]>,
    /// View heading − goal heading (radians).
    turns: Vec<f32>,
    facing: Vec<bool>,
    kind: Vec<ViewKind>,
    house_of: Vec<usize>,
}

impl LocatorViews {
    fn len(&self) -> usize {
        self.offsets.len()
    }

    /// The features of pairs `idx`, [n, F].
    fn features(&self, idx: &[u32], dev: &Device) -> Result<Tensor> {
        let k = self.feature_len;
        let mut f = Vec::with_capacity(idx.len() * k);
        for &i in idx {
            let i = i as usize;
            f.extend_from_slice(&self.features[i * k..(i + 1) * k]);
        }
        Ok(Tensor::from_vec(f, (idx.len(), k), dev)?)
    }

    /// Whether view `i` trains the offsets and the turn.
    fn aligned(&self, i: usize) -> bool {
        self.kind[i] != ViewKind::Far && self.turns[i].abs() <= TRAIN_TURN_DEG.to_radians()
    }
}

fn locator_views(
    houses: &Houses,
    model: &Model,
    settings: &GoalLocatorTraining,
) -> Result<LocatorViews> {
    let encoder = model
        .goal_encoders
        .get(&GoalModality::Image)
        .context("the goal locator needs the image-goal encoder f_G^I")?
        .net
        .as_ref();
    let view = ViewEncoder {
        view: ReachView::Image,
        encoder,
    };
    let cam = camera(model.manifest.architecture.resolution)?;
    let block = Some(LOCATOR_MAP_BLOCK);
    let mut out: Option<LocatorViews> = None;
    for (h, world) in houses.worlds.iter().enumerate() {
        let mut rng = SimRng::new(0x10ca7e ^ world.scene.seed());
        let mut goals = Vec::new();
        let mut views = Vec::new();
        for g in 0..settings.goals_per_house {
            let goal = random_pose(world, &mut rng)?;
            goals.push(goal);
            for _ in 0..settings.near_views {
                if let Some(p) = gate_pose(world, goal, &mut rng) {
                    views.push((g, p, ViewKind::Near));
                }
            }
            for _ in 0..settings.sighted_views {
                if let Some(p) = sighted_pose(world, goal, &mut rng) {
                    views.push((g, p, ViewKind::Sighted));
                }
            }
            for _ in 0..settings.far_views {
                views.push((g, random_pose(world, &mut rng)?, ViewKind::Far));
            }
        }
        if views.is_empty() {
            continue;
        }
        let goal_inputs = pose_goal_inputs(world, &cam, &goals, encoder)?;
        let goal_maps = goal_features(encoder, &goal_inputs, block)?
            .map
            .context("f_G^I gave no map")?;
        let poses: Vec<_> = views.iter().map(|(_, p, _)| *p).collect();
        let view_maps = view
            .features_inputs(&render_view_inputs(world, &cam, &poses)?, block)?
            .map
            .context("f_G^I gave no map")?;
        let o = match &mut out {
            Some(o) => o,
            None => {
                let (_, c, s, _) = goal_maps.dims4()?;
                out.insert(LocatorViews {
                    feature_len: pair_feature_count(c, s),
                    channels: c,
                    side: s,
                    features: Vec::new(),
                    offsets: Vec::new(),
                    turns: Vec::new(),
                    facing: Vec::new(),
                    kind: Vec::new(),
                    house_of: Vec::new(),
                })
            }
        };
        let of: Vec<u32> = views.iter().map(|(g, _, _)| *g as u32).collect();
        let of = Tensor::from_vec(of, views.len(), &Device::Cpu)?;
        let goal_maps = goal_maps.index_select(&of, 0)?;
        for from in (0..views.len()).step_by(256) {
            let len = 256.min(views.len() - from);
            let f = pair_features(
                &view_maps.narrow(0, from, len)?,
                &goal_maps.narrow(0, from, len)?,
            )?;
            o.features
                .extend(f.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?);
        }
        for (g, p, kind) in &views {
            let goal = goals[*g];
            o.offsets.push(goal_offset(goal, *p));
            o.turns.push(wrap_angle(p.heading - goal.heading));
            o.facing.push(gate_label(goal, *p));
            o.kind.push(*kind);
            o.house_of.push(h);
        }
        if h % 50 == 49 {
            log(&format!("{} houses, {} views", h + 1, o.len()));
        }
    }
    out.context("no house gave a view")
}

/// The loss of raw outputs `z` [n, 5] for views `idx`.
fn loss(z: &Tensor, data: &LocatorViews, idx: &[u32], dev: &Device) -> Result<Tensor> {
    let n = idx.len();
    let mut target = Vec::with_capacity(n * 5);
    let mut mask = Vec::with_capacity(n);
    for &i in idx {
        let i = i as usize;
        let [a, l] = data.offsets[i];
        let (s, c) = data.turns[i].sin_cos();
        target.extend([a, l, s, c, data.facing[i] as u8 as f32]);
        mask.push(data.aligned(i) as u8 as f32);
    }
    let target = Tensor::from_vec(target, (n, 5), dev)?;
    let mask = Tensor::from_vec(mask, n, dev)?;
    let masked = |from: usize, len: usize| -> Result<Tensor> {
        let se = (z.narrow(1, from, len)? - target.narrow(1, from, len)?)?
            .sqr()?
            .sum(D::Minus1)?;
        Ok(((se * &mask)?.sum_all()? / (mask.sum_all()?.to_scalar::<f32>()? as f64).max(1.0))?)
    };
    let facing = crate::pretrain::bce_with_logits(
        &z.narrow(1, 4, 1)?.squeeze(1)?,
        &target.narrow(1, 4, 1)?.squeeze(1)?,
    )?;
    Ok(((masked(0, 2)? + (masked(2, 2)? * TURN_WEIGHT)?)? + facing)?)
}

/// The locator's scores on views `idx`.
fn score(
    net: &GoalLocator,
    data: &LocatorViews,
    idx: &[u32],
    dev: &Device,
) -> Result<LocatorScore> {
    let mut locs = Vec::with_capacity(idx.len());
    let mut logits = Vec::with_capacity(idx.len());
    for chunk in idx.chunks(2048) {
        let z = net.forward_features(&data.features(chunk, dev)?)?;
        locs.extend(Location::of_outputs(&z)?);
        logits.extend(z.narrow(1, 4, 1)?.flatten_all()?.to_vec1::<f32>()?);
    }
    let pick = |keep: &dyn Fn(usize) -> bool| -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
        idx.iter()
            .enumerate()
            .filter(|(_, &i)| keep(i as usize))
            .map(|(k, &i)| (locs[k].offset, data.offsets[i as usize]))
            .unzip()
    };
    let (p, t) = pick(&|i| data.kind[i] == ViewKind::Near && data.facing[i]);
    let facing_offsets = offset_score(&p, &t);
    let (p, t) = pick(&|i| data.kind[i] == ViewKind::Sighted);
    let sighted_offsets = offset_score(&p, &t);
    let mut turn_err: Vec<f64> = idx
        .iter()
        .enumerate()
        .filter(|(_, &i)| data.aligned(i as usize))
        .map(|(k, &i)| {
            wrap_angle(locs[k].turn - data.turns[i as usize])
                .abs()
                .to_degrees() as f64
        })
        .collect();
    turn_err.sort_by(|a, b| a.total_cmp(b));
    let near: Vec<usize> = (0..idx.len())
        .filter(|&k| data.kind[idx[k] as usize] != ViewKind::Sighted)
        .collect();
    let facing = gate_score(
        &near.iter().map(|&k| logits[k]).collect::<Vec<_>>(),
        &near
            .iter()
            .map(|&k| data.facing[idx[k] as usize] as u8 as f32)
            .collect::<Vec<_>>(),
    )?;
    Ok(LocatorScore {
        facing_offsets,
        sighted_offsets,
        median_turn_error_deg: turn_err
            .get(turn_err.len() / 2)
            .copied()
            .unwrap_or(f64::NAN),
        facing,
    })
}

fn describe(s: &LocatorScore) -> String {
    format!(
        "facing views: median error {:.2} m at {:.2} m ({:.1} % within half the distance); \
         sighted views: {:.2} m at {:.2} m ({:.1} %); turn error {:.1}°; facing BCE {:.3}, \
         accuracy {:.1} %",
        s.facing_offsets.median_error_m,
        s.facing_offsets.median_distance_m,
        100.0 * s.facing_offsets.within_half_distance,
        s.sighted_offsets.median_error_m,
        s.sighted_offsets.median_distance_m,
        100.0 * s.sighted_offsets.within_half_distance,
        s.median_turn_error_deg,
        s.facing.bce,
        100.0 * s.facing.accuracy
    )
}

/// The command: views, the fit, held-out scores, files.
pub fn run_train_goal_locator(
    model_dir: &Path,
    settings: &GoalLocatorTraining,
    kernels: Kernels,
) -> Result<()> {
    if settings.batch == 0 || settings.epochs == 0 {
        bail!("train-goal-locator needs a batch and an epoch count above 0")
    }
    let dev = Device::Cpu;
    let mut model = Model::load(model_dir, kernels, &dev)?;
    if model
        .manifest
        .reach_head_file(GoalModality::Image)
        .is_none()
    {
        bail!(
            "model {}: the decoding asks the goal locator where the image reach head fires, and \
             the manifest names no image reach head (train-reach-head first)",
            model_dir.display()
        )
    }
    model.freeze(kernels, &dev)?;
    let t0 = Instant::now();
    let houses = Houses::generate(&first_train_houses(settings.houses)?)?;
    let data = locator_views(&houses, &model, settings)?;
    let built = houses.worlds.len();
    let held_from = built - built / 5;
    let (train, held): (Vec<u32>, Vec<u32>) =
        (0..data.len() as u32).partition(|&i| data.house_of[i as usize] < held_from);
    if train.is_empty() || held.is_empty() {
        bail!(
            "{} views from {built} houses leave none to train on or to hold out: use more houses",
            data.len()
        )
    }
    let data_seconds = t0.elapsed().as_secs_f64();
    log(&format!(
        "goal locator: {} views ({} training, {} held out from the last {} houses) of maps \
         {}×{}×{}, in {data_seconds:.0} s",
        data.len(),
        train.len(),
        held.len(),
        built - held_from,
        data.channels,
        data.side,
        data.side
    ));
    let t1 = Instant::now();
    let vm = VarMap::new();
    let net = GoalLocator::new(data.channels, data.side, seeded_var_builder(&vm, 17, &dev))?;
    let mut opt = AdamW::new(
        vm.all_vars(),
        ParamsAdamW {
            lr: settings.lr,
            weight_decay: 1e-4,
            ..Default::default()
        },
    )?;
    let mut order = train.clone();
    let mut rng = StdRng::seed_from_u64(5);
    let steps = settings.epochs * train.len().div_ceil(settings.batch);
    let mut step = 0;
    for epoch in 0..settings.epochs {
        order.shuffle(&mut rng);
        let (mut total, t_epoch) = (0.0, Instant::now());
        for b in order.chunks(settings.batch) {
            let progress = step as f64 / steps.max(1) as f64;
            opt.set_learning_rate(
                settings.lr * (0.1 + 0.9 * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos())),
            );
            let l = loss(
                &net.forward_features(&data.features(b, &dev)?)?,
                &data,
                b,
                &dev,
            )?;
            opt.backward_step(&l)?;
            total += l.to_scalar::<f32>()? as f64 * b.len() as f64;
            step += 1;
        }
        let s = score(&net, &data, &held, &dev)?;
        log(&format!(
            "goal locator epoch {epoch}: training loss {:.4} ({:.0} views/s); held out: {}",
            total / order.len() as f64,
            order.len() as f64 / t_epoch.elapsed().as_secs_f64(),
            describe(&s)
        ));
    }
    let held_out = score(&net, &data, &held, &dev)?;
    let train_seconds = t1.elapsed().as_secs_f64();
    save_vars(
        &vm,
        &model_dir.join(GOAL_LOCATOR_FILE),
        model.manifest.storage,
    )?;
    let mut manifest = model.manifest.clone();
    manifest.goal_locator_by_modality.insert(
        GoalModality::Image.name().to_string(),
        GOAL_LOCATOR_FILE.into(),
    );
    manifest.check().context("the manifest with this locator")?;
    manifest.write(model_dir)?;
    let report = GoalLocatorReport {
        settings: settings.clone(),
        train_views: train.len(),
        held_out_views: held.len(),
        held_out_houses: built - held_from,
        held_out,
        data_seconds,
        train_seconds,
    };
    write_report(model_dir, GOAL_LOCATOR_FILE, &report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use zsel_node::agent::BatchAgent;
    use zsel_node::frame::{Frame, PixelEncoding};
    use zsel_node::goal::Goal;
    use zsel_node::model_files::{Manifest, StopSource};

    #[test]
    fn writes_a_locator_the_agent_walks_by_and_refuses_a_model_without_a_reach_head() -> Result<()>
    {
        let dev = Device::Cpu;
        let dir = std::env::temp_dir().join(format!("zsel_goal_locator_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut manifest = Manifest::reference(32);
        manifest.goal_encoders.retain(|m, _| m == "image");
        Model::init(manifest.clone(), 2, Kernels::Stock, &dev)?.save(&dir)?;
        let settings = GoalLocatorTraining {
            houses: 5,
            goals_per_house: 3,
            near_views: 2,
            sighted_views: 1,
            far_views: 1,
            epochs: 1,
            lr: 1e-3,
            batch: 8,
        };
        let e = format!(
            "{:#}",
            run_train_goal_locator(&dir, &settings, Kernels::Stock).unwrap_err()
        );
        assert!(e.contains("image reach head"), "{e}");
        manifest.reach_head = Some("reach_head.safetensors".into());
        manifest
            .decoding
            .set_stop_source_for(GoalModality::Image, StopSource::ReachHead);
        Model::init(manifest, 2, Kernels::Stock, &dev)?.save(&dir)?;
        run_train_goal_locator(&dir, &settings, Kernels::Stock)?;
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(
            dir.join("goal_locator_image.json"),
        )?)?;
        assert!(report["train_views"].as_u64().unwrap() > 0, "{report}");
        assert!(report["held_out"]["facing"]["accuracy"].as_f64().is_some());
        // The written model loads with its locator, and a gated decoding walks by it.
        let mut manifest = Manifest::read(&dir)?;
        assert_eq!(
            manifest.goal_locator_file(GoalModality::Image),
            Some(GOAL_LOCATOR_FILE)
        );
        manifest
            .decoding
            .offset_gate_from_by_modality
            .insert("image".into(), 0.5);
        manifest
            .decoding
            .homing_from_by_modality
            .insert("image".into(), 0.0);
        manifest
            .decoding
            .last_mile_side_by_modality
            .insert("image".into(), 0.5);
        manifest.write(&dir)?;
        let model = Model::load(&dir, Kernels::Stock, &dev)?;
        assert!(model.goal_locators.contains_key(&GoalModality::Image));
        let mut agent = BatchAgent::from_model(model, 1)?;
        let frame = || Frame::packed(32, 32, PixelEncoding::Rgb8, vec![90u8; 32 * 32 * 3]);
        agent.reset(0, &Goal::Image(frame()?))?;
        for _ in 0..3 {
            agent.step(&[frame()?])?;
        }
        assert!(agent
            .reset_with_embedding(
                0,
                GoalModality::Image,
                Tensor::zeros(128, DType::F32, &dev)?
            )
            .is_err());
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }
}
