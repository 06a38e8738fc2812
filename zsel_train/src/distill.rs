//! Stage 4, goal-encoder distillation (paper Eq. 3): each modality's encoder f_G^M learns to map
//! its goal next to the frozen image-goal embedding f_G^I(v) of views v it describes — loss
//! 1 − cos for a positive pair (the view shows the category / is in the room / is the view the
//! edgemap was made from), max(0, cos) for a negative pair — plus the retrieval metric
//! (goal → matching view) used to report transfer on test scenes.

use std::time::Instant;

use anyhow::{bail, Result};
use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};
use zsel_node::goal::GoalEncoder;

use crate::checkpoint::{resume_stage, save_atomic, trainable_vars, varmap_tensors};
use crate::csv_log::CsvLog;
use crate::curves::{plot_csv, Panel};
use crate::optim::{clip_grad_norm, Adam, AdamConfig};
use crate::progress::Progress;
use crate::stage::{CheckpointTimer, StageDir};

/// A batch of (goal, view embedding, positive?) triples for one modality.
pub struct DistillBatch {
    /// Prepared goal inputs `[B, ...]` (what `GoalEncoder::prepare` makes, stacked).
    pub inputs: Tensor,
    /// f_G^I of the paired views, `[B, 128]`.
    pub targets: Tensor,
    /// 1.0 for positive pairs, 0.0 for negatives, `[B]`.
    pub positive: Tensor,
}

/// Where a modality's pairs come from.
pub trait DistillSource {
    /// Draws a batch of `n` pairs.
    fn batch(&mut self, n: usize) -> Result<DistillBatch>;
}

/// Row-wise cosine similarity of `[B, D]` tensors.
pub fn cosine_rows(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    let dot = (a * b)?.sum(1)?;
    let na = (a.sqr()?.sum(1)? + 1e-8)?.sqrt()?;
    let nb = (b.sqr()?.sum(1)? + 1e-8)?.sqrt()?;
    Ok((dot / (na * nb)?)?)
}

/// The cosine embedding loss of Eq. 3 (PyTorch's CosineEmbeddingLoss): 1 − cos for positives,
/// max(0, cos − margin) for negatives (the paper uses margin 0), mean over rows; also returns the
/// mean cosine of positives and of negatives.
pub fn cosine_embedding_loss(
    pred: &Tensor,
    target: &Tensor,
    positive: &Tensor,
    margin: f32,
) -> Result<(Tensor, f32, f32)> {
    let cos = cosine_rows(pred, target)?;
    let pos_loss = ((cos.neg()? + 1.0)? * positive)?;
    let neg_loss = ((&cos - margin as f64)?.relu()? * (positive.neg()? + 1.0)?)?;
    let loss = (pos_loss + neg_loss)?.mean_all()?;
    let c: Vec<f32> = cos.detach().to_vec1()?;
    let p: Vec<f32> = positive.to_vec1()?;
    let mean = |want: f32| {
        let v: Vec<f32> = c
            .iter()
            .zip(&p)
            .filter(|(_, q)| **q == want)
            .map(|(x, _)| *x)
            .collect();
        if v.is_empty() {
            f32::NAN
        } else {
            v.iter().sum::<f32>() / v.len() as f32
        }
    };
    Ok((loss, mean(1.0), mean(0.0)))
}

/// Top-1 retrieval: for each query embedding, is the most cosine-similar view one of its
/// positives? `relevant[q][v]` says whether view v matches query q. Returns (accuracy, chance),
/// chance being the mean fraction of relevant views.
pub fn retrieval_top1(
    queries: &[Vec<f32>],
    views: &[Vec<f32>],
    relevant: &[Vec<bool>],
) -> Result<(f64, f64)> {
    if queries.len() != relevant.len() || relevant.iter().any(|r| r.len() != views.len()) {
        bail!(
            "retrieval: {} queries, {} relevance rows, {} views",
            queries.len(),
            relevant.len(),
            views.len()
        );
    }
    let norm = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-8);
    let mut hits = 0usize;
    let mut chance = 0.0;
    for (q, rel) in queries.iter().zip(relevant) {
        let nq = norm(q);
        let best = views
            .iter()
            .enumerate()
            .map(|(i, v)| {
                (
                    i,
                    q.iter().zip(v).map(|(a, b)| a * b).sum::<f32>() / (nq * norm(v)),
                )
            })
            .fold((0, f32::MIN), |b, x| if x.1 > b.1 { x } else { b })
            .0;
        hits += rel[best] as usize;
        chance += rel.iter().filter(|r| **r).count() as f64 / rel.len().max(1) as f64;
    }
    let n = queries.len().max(1) as f64;
    Ok((hits as f64 / n, chance / n))
}

/// Progress of one modality's distillation, saved in its checkpoint.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct DistillState {
    /// Optimiser steps done.
    pub step: u64,
    /// Seconds of training so far.
    pub wall_s: f64,
}

/// CSV columns of a distillation log.
pub const DISTILL_COLUMNS: &[&str] = &[
    "step",
    "loss",
    "cos_positive",
    "cos_negative",
    "samples_per_s",
    "wall_s",
];

/// Learning-curve panels of a distillation log.
pub fn distill_panels() -> Vec<Panel> {
    vec![
        Panel::new("cosine embedding loss", &["loss"]),
        Panel::new(
            "cosine of positives and negatives",
            &["cos_positive", "cos_negative"],
        ),
    ]
}

/// Trains (or resumes) one goal encoder for `steps` steps against frozen targets.
#[allow(clippy::too_many_arguments)]
pub fn train_distill(
    name: &str,
    source: &mut dyn DistillSource,
    encoder: &dyn GoalEncoder,
    vars: &VarMap,
    steps: u64,
    batch: usize,
    lr: f64,
    margin: f32,
    checkpoint_every_s: f64,
    dir: &StageDir,
    resume: bool,
) -> Result<DistillState> {
    let mut opt = Adam::new(
        trainable_vars(vars),
        AdamConfig {
            lr,
            ..Default::default()
        },
    )?;
    let ckpt = dir.checkpoint();
    let restored: Option<DistillState> =
        resume_stage(&ckpt, resume, &[(vars, "encoder.")], &mut opt)?;
    let resumed = restored.is_some();
    let mut state = restored.unwrap_or_default();
    if state.step >= steps {
        return Ok(state);
    }
    let mut log = CsvLog::open(
        &dir.csv(),
        DISTILL_COLUMNS,
        resumed.then_some(state.step as f64),
    )?;
    let mut timer = CheckpointTimer::new(checkpoint_every_s);
    let mut progress = Progress::new(name, state.step, steps, 60.0);
    let save = |opt: &Adam, state: &DistillState| -> Result<()> {
        let mut t = varmap_tensors(vars, "encoder.");
        t.extend(opt.state_tensors("adam.")?);
        save_atomic(&ckpt, &t, state)
    };
    let (mut sum, mut sp, mut sn, mut k) = (0.0f64, 0.0f64, 0.0f64, 0u32);
    let (mut kp, mut kn) = (0u32, 0u32);
    let mut t_window = Instant::now();
    while state.step < steps {
        let t0 = Instant::now();
        let b = source.batch(batch)?;
        // Goal inputs (sketches, spectrograms) look nothing like the views the backbone's input
        // statistics came from: track their own.
        encoder.update_input_statistics(&b.inputs)?;
        let pred = encoder.forward(&b.inputs)?;
        let (loss, cp, cn) = cosine_embedding_loss(&pred, &b.targets, &b.positive, margin)?;
        let mut grads = loss.backward()?;
        clip_grad_norm(&opt.vars(), &mut grads, 5.0)?;
        opt.step(&grads)?;
        state.step += 1;
        state.wall_s += t0.elapsed().as_secs_f64();
        sum += loss.to_scalar::<f32>()? as f64;
        if cp.is_finite() {
            sp += cp as f64;
            kp += 1;
        }
        if cn.is_finite() {
            sn += cn as f64;
            kn += 1;
        }
        k += 1;
        let due = timer.due();
        if k >= 20 || due || state.step == steps {
            let sps = (k as usize * batch) as f64 / t_window.elapsed().as_secs_f64().max(1e-9);
            let kk = k as f64;
            let (mp, mn) = (sp / kp.max(1) as f64, sn / kn.max(1) as f64);
            log.append(&[state.step as f64, sum / kk, mp, mn, sps, state.wall_s])?;
            progress.update(
                state.step,
                &format!("loss {:.3} cos+ {mp:.2} cos- {mn:.2}", sum / kk),
            );
            (sum, sp, sn, k, kp, kn) = (0.0, 0.0, 0.0, 0, 0, 0);
            t_window = Instant::now();
        }
        if due {
            save(&opt, &state)?;
            plot_csv(&dir.csv(), "step", &distill_panels(), &dir.curves())?;
        }
    }
    save(&opt, &state)?;
    plot_csv(&dir.csv(), "step", &distill_panels(), &dir.curves())?;
    progress.finish(&format!("{} steps", state.step));
    Ok(state)
}

/// Stacks prepared goal inputs into a batch.
pub fn stack_inputs(inputs: &[Tensor]) -> Result<Tensor> {
    if inputs.is_empty() {
        bail!("empty goal batch");
    }
    Ok(Tensor::stack(inputs, 0)?)
}

/// A `[n, d]` tensor from rows.
pub fn rows_tensor(rows: &[&[f32]]) -> Result<Tensor> {
    let d = rows.first().map(|r| r.len()).unwrap_or(0);
    let flat: Vec<f32> = rows.iter().flat_map(|r| r.iter().copied()).collect();
    Ok(Tensor::from_vec(flat, (rows.len(), d), &Device::Cpu)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loss_is_one_minus_cos_for_positives_and_hinge_for_negatives() {
        let dev = Device::Cpu;
        let pred =
            Tensor::new(&[[1.0f32, 0.0], [1.0, 1.0], [1.0, 0.0], [-1.0, 0.0]], &dev).unwrap();
        let target =
            Tensor::new(&[[1.0f32, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 0.0]], &dev).unwrap();
        let pos = Tensor::new(&[1.0f32, 1.0, 0.0, 0.0], &dev).unwrap();
        let (loss, cp, cn) = cosine_embedding_loss(&pred, &target, &pos, 0.0).unwrap();
        let c = std::f32::consts::FRAC_1_SQRT_2;
        // Row losses: 0, 1 − 1/√2, max(0, 0) = 0, max(0, −1) = 0.
        let want = (1.0 - c) / 4.0;
        let got: f32 = loss.to_scalar().unwrap();
        assert!((got - want).abs() < 1e-5, "{got} {want}");
        assert!((cp - (1.0 + c) / 2.0).abs() < 1e-5);
        assert!((cn - (-0.5)).abs() < 1e-5);
    }

    #[test]
    fn retrieval_counts_top1_hits_and_chance() {
        let views = vec![vec![1.0, 0.0], vec![0.0, 1.0], vec![0.7, 0.7]];
        let queries = vec![vec![0.9, 0.1], vec![0.1, 0.9]];
        let relevant = vec![vec![true, false, false], vec![false, false, true]];
        let (acc, chance) = retrieval_top1(&queries, &views, &relevant).unwrap();
        assert_eq!(acc, 0.5);
        assert!((chance - 1.0 / 3.0).abs() < 1e-12);
        assert!(retrieval_top1(&queries, &views, &relevant[..1]).is_err());
    }
}
