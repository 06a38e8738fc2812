//! Stage 1, offline encoder pretraining on rendered views (no interaction). One ResNet9 encoder
//! learns (a) view matching: a view and a second view from a nearby place with a similar
//! heading are pulled together against the other pairs of the batch (InfoNCE through a small
//! projection head), and (b) semantics from the renderer's semantic buffer: which goal
//! categories are visible (multi-label) and which room type the camera is in. The result seeds
//! both f_O and f_G^I (tied at the start, frozen afterwards), so observation and goal share one
//! embedding space that already knows places, objects and rooms.

use std::time::Instant;

use anyhow::{bail, Result};
use candle_core::{DType, Device, Tensor, D};
use candle_nn::{Linear, Module, VarMap};
use serde::{Deserialize, Serialize};
use zsel_msgs::{ObjectCategory, RoomType};
use zsel_node::nn::{seeded_var_builder, VisualEncoder};

use crate::checkpoint::{resume_stage, save_atomic, trainable_vars, varmap_tensors};
use crate::config::PretrainConfig;
use crate::csv_log::CsvLog;
use crate::curves::{plot_csv, Panel};
use crate::embed::hwc_to_nchw;
use crate::optim::{clip_grad_norm, Adam, AdamConfig};
use crate::progress::Progress;
use crate::stage::{CheckpointTimer, StageDir};

/// Room label meaning "not inside a room" (doorways); excluded from the room loss.
pub const NO_ROOM_LABEL: u32 = u32::MAX;

/// A batch of view pairs with their semantic labels (for both views of each pair).
#[derive(Clone, Debug, Default)]
pub struct ViewPairBatch {
    /// Pairs in the batch.
    pub pairs: usize,
    /// Image side.
    pub resolution: usize,
    /// First views, `pairs × R × R × 3` RGB bytes.
    pub first: Vec<u8>,
    /// Second views (nearby place, similar heading), same layout.
    pub second: Vec<u8>,
    /// Visible goal categories, `2 × pairs × 6` in {0, 1}: the first views, then the second.
    pub visible: Vec<f32>,
    /// Room type index per view (`2 × pairs`), or [`NO_ROOM_LABEL`].
    pub room: Vec<u32>,
}

/// Where pretraining views come from (the simulator's training scenes; a toy in tests).
pub trait ViewPairSource {
    /// Draws `pairs` new pairs.
    fn batch(&mut self, pairs: usize) -> Result<ViewPairBatch>;
}

/// The auxiliary heads trained with the encoder and dropped afterwards.
pub struct PretrainHeads {
    /// Projection for view matching.
    pub projection: Linear,
    /// Visible-category logits.
    pub visible: Linear,
    /// Room-type logits.
    pub room: Linear,
    /// Their variables.
    pub vars: VarMap,
}

impl PretrainHeads {
    /// Heads on top of `embedding`-d features, initialised from `seed`.
    pub fn new(embedding: usize, seed: u64) -> Result<Self> {
        let vars = VarMap::new();
        let vb = seeded_var_builder(&vars, seed, &Device::Cpu);
        let projection = candle_nn::linear(embedding, 64, vb.pp("projection"))?;
        let visible = candle_nn::linear(embedding, ObjectCategory::ALL.len(), vb.pp("visible"))?;
        let room = candle_nn::linear(embedding, RoomType::ALL.len(), vb.pp("room"))?;
        Ok(PretrainHeads {
            projection,
            visible,
            room,
            vars,
        })
    }
}

/// Numerically stable mean binary cross-entropy with logits.
pub fn bce_with_logits(logits: &Tensor, targets: &Tensor) -> Result<Tensor> {
    // max(x, 0) − x·y + log(1 + exp(−|x|))
    let relu = logits.relu()?;
    let xy = (logits * targets)?;
    let soft = (logits.abs()?.neg()?.exp()? + 1.0)?.log()?;
    Ok(((relu - xy)? + soft)?.mean_all()?)
}

/// Symmetric InfoNCE between row-aligned embeddings `a`, `b` `[B, D]` (cosine / temperature);
/// returns (loss, top-1 retrieval accuracy of a→b).
pub fn info_nce(a: &Tensor, b: &Tensor, temperature: f32) -> Result<(Tensor, f32)> {
    let norm = |x: &Tensor| -> Result<Tensor> {
        Ok(x.broadcast_div(&(x.sqr()?.sum_keepdim(1)? + 1e-8)?.sqrt()?)?)
    };
    let (a, b) = (norm(a)?, norm(b)?);
    let logits = (a.matmul(&b.t()?)? / temperature as f64)?;
    let n = logits.dim(0)?;
    let targets = Tensor::arange(0u32, n as u32, logits.device())?;
    let l1 = candle_nn::loss::cross_entropy(&logits, &targets)?;
    let l2 = candle_nn::loss::cross_entropy(&logits.t()?.contiguous()?, &targets)?;
    let pred: Vec<u32> = logits.argmax(D::Minus1)?.to_dtype(DType::U32)?.to_vec1()?;
    let acc = pred
        .iter()
        .enumerate()
        .filter(|(i, p)| *i as u32 == **p)
        .count() as f32
        / n.max(1) as f32;
    Ok((((l1 + l2)? * 0.5)?, acc))
}

/// Cross-entropy over the rows whose label is not [`NO_ROOM_LABEL`]; zero when none is.
pub fn masked_cross_entropy(logits: &Tensor, labels: &[u32]) -> Result<Tensor> {
    let keep: Vec<u32> = labels
        .iter()
        .enumerate()
        .filter(|(_, l)| **l != NO_ROOM_LABEL)
        .map(|(i, _)| i as u32)
        .collect();
    if keep.is_empty() {
        return Ok(Tensor::zeros((), DType::F32, logits.device())?);
    }
    let idx = Tensor::new(keep.as_slice(), logits.device())?;
    let rows = logits.index_select(&idx, 0)?;
    let targets: Vec<u32> = keep.iter().map(|i| labels[*i as usize]).collect();
    Ok(candle_nn::loss::cross_entropy(
        &rows,
        &Tensor::new(targets.as_slice(), logits.device())?,
    )?)
}

/// Losses and diagnostics of one step.
#[derive(Clone, Copy, Debug, Default)]
pub struct PretrainStepStats {
    /// View-matching InfoNCE.
    pub nce: f32,
    /// Top-1 pair retrieval accuracy within the batch.
    pub match_accuracy: f32,
    /// Visible-category BCE.
    pub visible: f32,
    /// Room-type cross-entropy.
    pub room: f32,
    /// Room-type accuracy.
    pub room_accuracy: f32,
}

/// One optimisation step on a batch.
pub fn pretrain_step(
    encoder: &VisualEncoder,
    heads: &PretrainHeads,
    opt: &mut Adam,
    batch: &ViewPairBatch,
    cfg: &PretrainConfig,
) -> Result<PretrainStepStats> {
    let (n, r) = (batch.pairs, batch.resolution);
    if batch.visible.len() != 2 * n * ObjectCategory::ALL.len() || batch.room.len() != 2 * n {
        bail!(
            "pretrain batch: {} visibility values and {} room labels for {n} pairs",
            batch.visible.len(),
            batch.room.len()
        );
    }
    let dev = Device::Cpu;
    let x = Tensor::cat(
        &[
            hwc_to_nchw(&batch.first, n, r, &dev)?,
            hwc_to_nchw(&batch.second, n, r, &dev)?,
        ],
        0,
    )?;
    encoder.backbone().update_input_statistics(&x)?;
    let z = encoder.forward(&x)?;
    let p = heads.projection.forward(&z)?;
    let (nce, match_accuracy) =
        info_nce(&p.narrow(0, 0, n)?, &p.narrow(0, n, n)?, cfg.temperature)?;
    let visible_t = Tensor::from_slice(&batch.visible, (2 * n, ObjectCategory::ALL.len()), &dev)?;
    let visible = bce_with_logits(&heads.visible.forward(&z)?, &visible_t)?;
    let room_logits = heads.room.forward(&z)?;
    let room = masked_cross_entropy(&room_logits, &batch.room)?;
    let loss = (&nce + ((&visible + &room)? * cfg.semantic_weight as f64)?)?;
    let mut grads = loss.backward()?;
    clip_grad_norm(&opt.vars(), &mut grads, 5.0)?;
    opt.step(&grads)?;
    let pred: Vec<u32> = room_logits
        .detach()
        .argmax(D::Minus1)?
        .to_dtype(DType::U32)?
        .to_vec1()?;
    let valid: Vec<(u32, u32)> = pred
        .iter()
        .zip(&batch.room)
        .filter(|(_, l)| **l != NO_ROOM_LABEL)
        .map(|(p, l)| (*p, *l))
        .collect();
    let room_accuracy =
        valid.iter().filter(|(p, l)| p == l).count() as f32 / valid.len().max(1) as f32;
    Ok(PretrainStepStats {
        nce: nce.to_scalar()?,
        match_accuracy,
        visible: visible.to_scalar()?,
        room: room.to_scalar()?,
        room_accuracy,
    })
}

/// Progress of the stage, saved in its checkpoint.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct PretrainState {
    /// Optimiser steps done.
    pub step: u64,
    /// Images seen.
    pub images: u64,
    /// Seconds of training so far.
    pub wall_s: f64,
}

/// CSV columns of the pretraining log.
pub const PRETRAIN_COLUMNS: &[&str] = &[
    "step",
    "images",
    "nce",
    "match_accuracy",
    "visible_bce",
    "room_ce",
    "room_accuracy",
    "images_per_s",
    "wall_s",
];

/// Learning-curve panels of the pretraining log.
pub fn pretrain_panels() -> Vec<Panel> {
    vec![
        Panel::new("view matching InfoNCE", &["nce"]),
        Panel::new(
            "pair retrieval and room accuracy",
            &["match_accuracy", "room_accuracy"],
        ),
        Panel::new("visible-category BCE", &["visible_bce"]),
        Panel::new("images per second", &["images_per_s"]),
    ]
}

fn save(
    dir: &StageDir,
    enc_vars: &VarMap,
    heads: &PretrainHeads,
    opt: &Adam,
    state: &PretrainState,
) -> Result<()> {
    let mut t = varmap_tensors(enc_vars, "encoder.");
    t.extend(varmap_tensors(&heads.vars, "heads."));
    t.extend(opt.state_tensors("adam.")?);
    save_atomic(&dir.checkpoint(), &t, state)
}

/// Runs (or resumes) pretraining of `encoder` (whose variables are `enc_vars`) for `cfg.steps`.
pub fn train_pretrain(
    source: &mut dyn ViewPairSource,
    encoder: &VisualEncoder,
    enc_vars: &VarMap,
    cfg: &PretrainConfig,
    dir: &StageDir,
    resume: bool,
    seed: u64,
) -> Result<PretrainState> {
    let heads = PretrainHeads::new(encoder.embedding_size(), seed ^ 0x5eed)?;
    let mut named = trainable_vars(enc_vars);
    named.extend(
        heads
            .vars
            .data()
            .lock()
            .expect("VarMap lock poisoned")
            .iter()
            .map(|(k, v)| (format!("heads.{k}"), v.clone())),
    );
    let mut opt = Adam::new(
        named,
        AdamConfig {
            lr: cfg.lr,
            ..Default::default()
        },
    )?;
    let ckpt = dir.checkpoint();
    let restored: Option<PretrainState> = resume_stage(
        &ckpt,
        resume,
        &[(enc_vars, "encoder."), (&heads.vars, "heads.")],
        &mut opt,
    )?;
    let resumed = restored.is_some();
    let mut state = restored.unwrap_or_default();
    if state.step >= cfg.steps {
        return Ok(state);
    }
    let mut log = CsvLog::open(
        &dir.csv(),
        PRETRAIN_COLUMNS,
        resumed.then_some(state.step as f64),
    )?;
    let mut timer = CheckpointTimer::new(cfg.checkpoint_every_s);
    let mut progress = Progress::new("pretrain", state.step, cfg.steps, 60.0);
    if resumed {
        progress.println(&format!("resumed at step {}", state.step));
    }
    let mut acc = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0u32);
    let mut t_window = Instant::now();
    let mut images_window = 0u64;
    while state.step < cfg.steps {
        let t0 = Instant::now();
        let batch = source.batch(cfg.batch)?;
        let s = pretrain_step(encoder, &heads, &mut opt, &batch, cfg)?;
        state.step += 1;
        state.images += 2 * batch.pairs as u64;
        images_window += 2 * batch.pairs as u64;
        state.wall_s += t0.elapsed().as_secs_f64();
        acc = (
            acc.0 + s.nce as f64,
            acc.1 + s.match_accuracy as f64,
            acc.2 + s.visible as f64,
            acc.3 + s.room as f64,
            acc.4 + s.room_accuracy as f64,
            acc.5 + 1,
        );
        let due = timer.due();
        if acc.5 >= 20 || due || state.step == cfg.steps {
            let k = acc.5.max(1) as f64;
            let ips = images_window as f64 / t_window.elapsed().as_secs_f64().max(1e-9);
            log.append(&[
                state.step as f64,
                state.images as f64,
                acc.0 / k,
                acc.1 / k,
                acc.2 / k,
                acc.3 / k,
                acc.4 / k,
                ips,
                state.wall_s,
            ])?;
            progress.update(
                state.step,
                &format!(
                    "nce {:.3} match {:.0}% room {:.0}% {ips:.0} img/s",
                    acc.0 / k,
                    100.0 * acc.1 / k,
                    100.0 * acc.4 / k
                ),
            );
            acc = (0.0, 0.0, 0.0, 0.0, 0.0, 0);
            t_window = Instant::now();
            images_window = 0;
        }
        if due {
            save(dir, enc_vars, &heads, &opt, &state)?;
            plot_csv(&dir.csv(), "step", &pretrain_panels(), &dir.curves())?;
        }
    }
    save(dir, enc_vars, &heads, &opt, &state)?;
    plot_csv(&dir.csv(), "step", &pretrain_panels(), &dir.curves())?;
    progress.finish(&format!("{} steps, {} images", state.step, state.images));
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stable_bce_matches_the_formula_and_survives_saturation() {
        let x = Tensor::new(&[[-3.0f32, 0.0, 2.0, 60.0]], &Device::Cpu).unwrap();
        let y = Tensor::new(&[[0.0f32, 1.0, 1.0, 0.0]], &Device::Cpu).unwrap();
        let got: f32 = bce_with_logits(&x, &y).unwrap().to_scalar().unwrap();
        let s = |v: f32| 1.0 / (1.0 + (-v).exp());
        let want = (-(1.0 - s(-3.0)).ln() - s(0.0).ln() - s(2.0).ln() + 60.0) / 4.0;
        assert!((got - want).abs() < 1e-4, "{got} {want}");
    }

    #[test]
    fn info_nce_is_low_for_matching_rows_and_high_for_shuffled() {
        let a = Tensor::new(
            &[[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            &Device::Cpu,
        )
        .unwrap();
        let (good, acc) = info_nce(&a, &a, 0.1).unwrap();
        let shuffled = Tensor::new(
            &[[0.0f32, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]],
            &Device::Cpu,
        )
        .unwrap();
        let (bad, acc_bad) = info_nce(&a, &shuffled, 0.1).unwrap();
        let (g, b): (f32, f32) = (good.to_scalar().unwrap(), bad.to_scalar().unwrap());
        assert!(g < 0.01 && b > 5.0, "{g} {b}");
        assert_eq!((acc, acc_bad), (1.0, 0.0));
    }

    #[test]
    fn masked_rows_do_not_count() {
        let logits =
            Tensor::new(&[[5.0f32, 0.0], [0.0, 5.0], [100.0, -100.0]], &Device::Cpu).unwrap();
        let l: f32 = masked_cross_entropy(&logits, &[0, 1, NO_ROOM_LABEL])
            .unwrap()
            .to_scalar()
            .unwrap();
        assert!(l < 0.01, "{l}");
        let none: f32 = masked_cross_entropy(&logits, &[NO_ROOM_LABEL; 3])
            .unwrap()
            .to_scalar()
            .unwrap();
        assert_eq!(none, 0.0);
    }
}
