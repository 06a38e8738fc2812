//! `zsel_train train-reach-head`: fits a model's reach head (see `zsel_node::nn::reach_head`)
//! on offline rendered pairs from training houses, with f_G^I frozen, and writes it into the
//! model folder (`reach_head.safetensors`, the manifest's `reach_head`, and `reach_head.json`
//! saying how it was trained). The decoding is left as it was: `calibrate-stop --stop-source
//! reach_head --write` chooses the thresholds on validation houses and switches it over.

use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::Serialize;
use zsel_msgs::GoalModality;
use zsel_node::goal::ReachView;
use zsel_node::model_files::{build_reach_head, save_vars, Manifest, Model};
use zsel_node::nn::{Kernels, ReachHead};
use zsel_sim_bridge::goal::SketchBank;

use crate::category_reach_pairs::category_reach_pairs;
use crate::decoding_reach_pairs::{decoding_reach_pairs, DecodingMining};
use crate::embed::ViewEncoder;
use crate::path_reach_pairs::{path_reach_pairs, PathMining};
use crate::pipeline::{first_train_houses, log};
use crate::pretrain::bce_with_logits;
use crate::reach_pairs::{reach_pairs, ReachPairs, ViewPlan};
use crate::sim_views::{camera, Houses};

/// File the shared (image-goal) head is written to inside the model folder.
pub const REACH_HEAD_FILE: &str = "reach_head.safetensors";

/// File the head of `modality` is written to: the shared one for images, else its own.
pub fn reach_head_file(modality: GoalModality) -> String {
    match modality {
        GoalModality::Image => REACH_HEAD_FILE.to_string(),
        m => format!("reach_head_{}.safetensors", m.name()),
    }
}

/// How to train the head.
#[derive(Clone, Debug, Serialize)]
pub struct ReachTraining {
    /// The goal modality the head serves: `image` writes the shared head (`reach_head`), any
    /// other its own (`reach_head_by_modality`).
    pub modality: GoalModality,
    /// How the head sees the current view (the view's edgemap only for edgemap goals).
    pub view: ReachView,
    /// Training houses (the first N of the train split; the last 5 % are held out).
    pub houses: usize,
    /// Goal views per house (image, edgemap); for label, sketch and audio: goals per category
    /// and room type the house has.
    pub goals_per_house: usize,
    /// Image and edgemap heads: look-alike negatives per goal (views 1.2–2.5 m away facing
    /// about the goal's way; see `reach_pairs`).
    pub look_alikes: usize,
    /// Image and edgemap heads: positives lie within this distance (m) of the goal pose
    /// (`reach_pairs::ViewPlan`).
    pub positive_radius_m: f32,
    /// … and within this many degrees of its heading.
    pub positive_heading_deg: f32,
    /// … and negatives at least this far (m).
    pub negative_min_distance_m: f32,
    /// The head also compares the goal's and the view's maps (image goals, or edgemap goals
    /// seen against the view's edgemap).
    pub maps: bool,
    /// With `maps`: the backbone block whose maps it compares (None: the third).
    pub map_block: Option<usize>,
    /// Passes over the pairs.
    pub epochs: usize,
    /// AdamW learning rate.
    pub lr: f64,
    /// Pairs per optimiser step.
    pub batch: usize,
    /// Seed of poses, initialisation and order.
    pub seed: u64,
    /// Image heads: pairs also from the frozen agent's STOP-masked ImageNav paths.
    pub paths: Option<PathMining>,
    /// Image heads: pairs also from the model's full decoding's ImageNav walks (its current
    /// head included), labelled as the rendered pairs are.
    pub decoding_walks: Option<DecodingMining>,
}

/// Loss and accuracy on pairs.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ReachScore {
    /// Mean BCE.
    pub loss: f64,
    /// Accuracy at probability 0.5.
    pub accuracy: f64,
    /// Share of negatives above probability 0.9 (false STOPs at a high threshold).
    pub negatives_above_0_9: f64,
    /// Share of positives above probability 0.9.
    pub positives_above_0_9: f64,
}

/// What `reach_head.json` records.
#[derive(Debug, Serialize)]
struct ReachReport {
    settings: ReachTraining,
    train_pairs: usize,
    held_out_pairs: usize,
    epoch_loss: Vec<f64>,
    held_out: ReachScore,
    /// On path pairs walked in the held-out houses (with `paths`; `held_out` is rendered
    /// pairs only).
    held_out_paths: Option<ReachScore>,
    train_path_pairs: usize,
    /// On decoding-walk pairs in the held-out houses (with `decoding_walks`).
    held_out_walks: Option<ReachScore>,
    train_walk_pairs: usize,
    data_seconds: f64,
    train_seconds: f64,
}

fn rows(x: &[f32], idx: &[u32], e: usize) -> Vec<f32> {
    idx.iter()
        .flat_map(|&i| x[i as usize * e..(i as usize + 1) * e].iter().copied())
        .collect()
}

/// Logits of `head` for views `idx` of `pairs` (a head of its shape fitted to another target
/// gives that target).
pub fn logits(head: &ReachHead, pairs: &ReachPairs, idx: &[u32], dev: &Device) -> Result<Tensor> {
    let e = pairs.embedding_size;
    let views = Tensor::from_vec(rows(&pairs.views, idx, e), (idx.len(), e), dev)?;
    let goal_rows: Vec<u32> = idx.iter().map(|&i| pairs.goal_of[i as usize]).collect();
    let goals = Tensor::from_vec(rows(&pairs.goals, &goal_rows, e), (idx.len(), e), dev)?;
    let k = pairs.correlations_per_pair();
    let correlation = (k > 0)
        .then(|| Tensor::from_vec(rows(&pairs.correlations, idx, k), (idx.len(), k), dev))
        .transpose()?;
    Ok(head.logits_parts(&views, &goals, correlation.as_ref())?)
}

fn targets(pairs: &ReachPairs, idx: &[u32], dev: &Device) -> Result<Tensor> {
    let y: Vec<f32> = idx.iter().map(|&i| pairs.labels[i as usize]).collect();
    Ok(Tensor::from_vec(y, idx.len(), dev)?)
}

/// Loss and accuracy of `head` on every pair.
pub fn score(head: &ReachHead, pairs: &ReachPairs, dev: &Device) -> Result<ReachScore> {
    let (mut loss, mut right, mut neg_hi, mut pos_hi) = (0.0, 0usize, 0usize, 0usize);
    let all: Vec<u32> = (0..pairs.len() as u32).collect();
    for chunk in all.chunks(2048) {
        let z = logits(head, pairs, chunk, dev)?;
        loss += bce_with_logits(&z, &targets(pairs, chunk, dev)?)?.to_scalar::<f32>()? as f64
            * chunk.len() as f64;
        let p: Vec<f32> = candle_nn::ops::sigmoid(&z)?.to_vec1()?;
        for (&i, p) in chunk.iter().zip(p) {
            let positive = pairs.labels[i as usize] > 0.5;
            right += ((p >= 0.5) == positive) as usize;
            neg_hi += (!positive && p >= 0.9) as usize;
            pos_hi += (positive && p >= 0.9) as usize;
        }
    }
    let n = pairs.len().max(1) as f64;
    let positives = pairs.labels.iter().filter(|y| **y > 0.5).count().max(1) as f64;
    Ok(ReachScore {
        loss: loss / n,
        accuracy: right as f64 / n,
        negatives_above_0_9: neg_hi as f64 / (n - positives).max(1.0),
        positives_above_0_9: pos_hi as f64 / positives,
    })
}

/// Trains a fresh reach head on `train`; returns it with the mean loss of every epoch.
pub fn fit(
    model: &Model,
    train: &ReachPairs,
    settings: &ReachTraining,
    dev: &Device,
) -> Result<(zsel_node::model_files::Part<ReachHead>, Vec<f64>)> {
    let part = build_reach_head(&model.manifest, settings.modality, settings.seed, dev)?;
    let mut opt = AdamW::new(
        part.vars.all_vars(),
        ParamsAdamW {
            lr: settings.lr,
            weight_decay: 1e-4,
            ..Default::default()
        },
    )?;
    let mut rng = StdRng::seed_from_u64(settings.seed);
    let mut order: Vec<u32> = (0..train.len() as u32).collect();
    let mut epoch_loss = Vec::new();
    for epoch in 0..settings.epochs {
        order.shuffle(&mut rng);
        let (mut total, mut steps) = (0.0, 0usize);
        for b in order.chunks(settings.batch.max(1)) {
            let loss =
                bce_with_logits(&logits(&part.net, train, b, dev)?, &targets(train, b, dev)?)?;
            opt.backward_step(&loss)?;
            total += loss.to_scalar::<f32>()? as f64;
            steps += 1;
        }
        let mean = total / steps.max(1) as f64;
        log(&format!("reach head epoch {epoch}: loss {mean:.4}"));
        epoch_loss.push(mean);
    }
    Ok((part, epoch_loss))
}

/// The command: pairs, training, held-out score, files.
pub fn run_train_reach_head(
    model_dir: &Path,
    settings: &ReachTraining,
    kernels: Kernels,
) -> Result<()> {
    let dev = Device::Cpu;
    let mut model = Model::load(model_dir, kernels, &dev)?;
    let modality = settings.modality;
    // The manifest as it will be written, settled first: the head's shape follows it, and a
    // setting it refuses is better refused before minutes of rendering.
    if settings.maps && !matches!(modality, GoalModality::Image | GoalModality::Edgemap) {
        bail!("maps are compared for pose goals (image, edgemap), not {modality} goals")
    }
    let file = reach_head_file(modality);
    let mut manifest = Manifest::read(model_dir)?;
    match modality {
        GoalModality::Image => manifest.reach_head = Some(file.clone()),
        m => drop(
            manifest
                .reach_head_by_modality
                .insert(m.name().to_string(), file.clone()),
        ),
    }
    match settings.view {
        ReachView::Image => manifest.reach_view_by_modality.remove(modality.name()),
        v => manifest
            .reach_view_by_modality
            .insert(modality.name().to_string(), v),
    };
    match settings.maps {
        true => manifest
            .reach_head_sees_maps
            .insert(modality.name().to_string()),
        false => manifest.reach_head_sees_maps.remove(modality.name()),
    };
    match settings.map_block {
        Some(b) => manifest
            .reach_map_block_by_modality
            .insert(modality.name().to_string(), b),
        None => manifest.reach_map_block_by_modality.remove(modality.name()),
    };
    manifest.check().context("the manifest with this head")?;
    model.manifest.reach_head_sees_maps = manifest.reach_head_sees_maps.clone();
    model.manifest.reach_map_block_by_modality = manifest.reach_map_block_by_modality.clone();
    // The head this one replaces may have another shape; it is not needed.
    match modality {
        GoalModality::Image => model.reach_head = None,
        m => drop(model.reach_heads_by_modality.remove(&m)),
    }
    model.freeze(kernels, &dev)?;
    let encoder_of = |m: GoalModality| -> Result<&dyn zsel_node::goal::GoalEncoder> {
        Ok(model
            .goal_encoders
            .get(&m)
            .with_context(|| format!("the model has no {m} goal encoder"))?
            .net
            .as_ref())
    };
    if settings.view != ReachView::Image && modality != GoalModality::Edgemap {
        bail!("only edgemap goals' heads may see the view as an edgemap, not {modality} goals'")
    }
    let view = ViewEncoder {
        view: settings.view,
        encoder: encoder_of(settings.view.encoder_modality())
            .context("the encoder that embeds the views")?,
    };
    let goal_encoder = encoder_of(modality)?;
    let sketches = match modality {
        GoalModality::Sketch => Some(SketchBank::load_default()?),
        _ => None,
    };
    let seeds = first_train_houses(settings.houses)?;
    let held = (seeds.len() / 20).max(1);
    let (train_seeds, held_seeds) = seeds.split_at(seeds.len() - held);
    let t0 = Instant::now();
    let arch = &model.manifest.architecture;
    if settings.look_alikes > 0 && !matches!(modality, GoalModality::Image | GoalModality::Edgemap)
    {
        bail!("look-alike negatives are for pose goals (image, edgemap), not {modality} goals")
    }
    // Where positives and negatives lie, for the rendered pairs and the decoding walks alike.
    let plan = ViewPlan {
        look_alikes: settings.look_alikes,
        positive_radius_m: settings.positive_radius_m,
        positive_heading_deg: settings.positive_heading_deg,
        negative_min_distance_m: settings.negative_min_distance_m,
    };
    let make = |s: &[u64], salt: u64| -> Result<ReachPairs> {
        let houses = Houses::generate(s)?;
        let (e, res, n, seed) = (
            arch.embedding_size,
            arch.resolution,
            settings.goals_per_house,
            settings.seed ^ salt,
        );
        let grid = model.manifest.reach_map_grid(modality);
        match modality {
            GoalModality::Image | GoalModality::Edgemap => {
                reach_pairs(&houses, view, goal_encoder, e, res, n, plan, grid, seed)
            }
            _ => category_reach_pairs(
                &houses,
                view,
                goal_encoder,
                sketches.as_ref(),
                e,
                res,
                n,
                seed,
            ),
        }
    };
    let mut train = make(train_seeds, 0)?;
    let held_out = make(held_seeds, 0x5eed)?;
    let (mut train_path_pairs, mut held_paths) = (0, None);
    if let Some(mining) = &settings.paths {
        if modality != GoalModality::Image {
            bail!("path pairs are walked with image goals (the source task), not {modality} goals");
        }
        let on_train = path_reach_pairs(&model, train_seeds, mining, settings.seed)?;
        let held_mining = PathMining {
            episodes: (mining.episodes / 20).max(1),
            ..*mining
        };
        let on_held = path_reach_pairs(&model, held_seeds, &held_mining, settings.seed ^ 0x5eed)?;
        train_path_pairs = on_train.len();
        train.append(on_train)?;
        held_paths = Some(on_held);
    }
    let (mut train_walk_pairs, mut held_walks) = (0, None);
    if let Some(mining) = &settings.decoding_walks {
        if modality != GoalModality::Image {
            bail!("decoding walks are walked with image goals (the source task), not {modality} goals");
        }
        let cam = camera(model.manifest.architecture.resolution)?;
        let grid = model.manifest.reach_map_grid(modality);
        // The folder's files are as they were: the walker decodes with the current head.
        let walk = |houses: &[u64], mining: &DecodingMining, salt: u64| -> Result<ReachPairs> {
            let mut walker = Model::load(model_dir, kernels, &dev)?;
            walker.freeze(kernels, &dev)?;
            let seed = settings.seed ^ salt;
            decoding_reach_pairs(
                walker,
                houses,
                mining,
                &plan,
                grid,
                view,
                goal_encoder,
                &cam,
                seed,
            )
        };
        let on_train = walk(train_seeds, mining, 0)?;
        let held_mining = DecodingMining {
            episodes: (mining.episodes / 20).max(3),
            ..*mining
        };
        held_walks = Some(walk(held_seeds, &held_mining, 0x5eed)?);
        train_walk_pairs = on_train.len();
        train.append(on_train)?;
    }
    let data_seconds = t0.elapsed().as_secs_f64();
    log(&format!(
        "reach head: {} training pairs from {} houses, {} held out from {}, in {data_seconds:.0} s",
        train.len(),
        train_seeds.len(),
        held_out.len(),
        held_seeds.len()
    ));
    let t1 = Instant::now();
    let (part, epoch_loss) = fit(&model, &train, settings, &dev)?;
    let train_seconds = t1.elapsed().as_secs_f64();
    let held_score_on = |pairs: &Option<ReachPairs>, what: &str| -> Result<Option<ReachScore>> {
        let Some(p) = pairs else { return Ok(None) };
        let s = score(&part.net, p, &dev)?;
        log(&format!("reach head on held-out houses' {what}: {s:?}"));
        Ok(Some(s))
    };
    let held_paths_score = held_score_on(&held_paths, "paths")?;
    let held_walks_score = held_score_on(&held_walks, "decoding walks")?;
    let held_score = score(&part.net, &held_out, &dev)?;
    log(&format!("reach head on held-out houses: {held_score:?}"));
    save_vars(&part.vars, &model_dir.join(&file), manifest.storage)?;
    manifest.write(model_dir)?;
    let report = ReachReport {
        settings: settings.clone(),
        train_pairs: train.len(),
        held_out_pairs: held_out.len(),
        epoch_loss,
        held_out: held_score,
        held_out_paths: held_paths_score,
        train_path_pairs,
        held_out_walks: held_walks_score,
        train_walk_pairs,
        data_seconds,
        train_seconds,
    };
    write_report(model_dir, &file, &report)
}

/// Writes `report` (how a head in `model_dir` was trained) beside its weights `file`, as the
/// same name with `.json`, and logs both.
pub fn write_report(model_dir: &Path, file: &str, report: &impl Serialize) -> Result<()> {
    let json = model_dir.join(file.replace(".safetensors", ".json"));
    std::fs::write(&json, serde_json::to_string_pretty(report)?)
        .with_context(|| format!("writing {}", json.display()))?;
    log(&format!(
        "wrote {} and {}",
        model_dir.join(file).display(),
        json.display()
    ));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use zsel_node::model_files::Manifest;

    #[test]
    fn fitting_separates_matching_from_unrelated_pairs() {
        // Toy pairs: a positive view equals its goal, a negative is another goal's embedding.
        let dev = Device::Cpu;
        let model = Model::init(Manifest::reference(32), 1, Kernels::Stock, &dev).unwrap();
        let e = model.manifest.architecture.embedding_size;
        let mut pairs = ReachPairs::new(e);
        let mut rng = StdRng::seed_from_u64(2);
        let g: usize = 64;
        for _ in 0..g * e {
            pairs.goals.push(rand::Rng::random::<f32>(&mut rng));
        }
        for i in 0..g {
            let own = pairs.goals[i * e..(i + 1) * e].to_vec();
            let other = pairs.goals[((i + 1) % g) * e..((i + 1) % g + 1) * e].to_vec();
            for (v, y) in [(own, 1.0), (other, 0.0)] {
                pairs.views.extend(v);
                pairs.goal_of.push(i as u32);
                pairs.labels.push(y);
            }
        }
        let settings = ReachTraining {
            modality: GoalModality::Image,
            view: ReachView::Image,
            houses: 0,
            goals_per_house: 0,
            look_alikes: 0,
            positive_radius_m: crate::reach_pairs::POSITIVE_RADIUS_M,
            positive_heading_deg: crate::reach_pairs::POSITIVE_HEADING_DEG,
            negative_min_distance_m: crate::reach_pairs::NEGATIVE_MIN_DISTANCE_M,
            maps: false,
            map_block: None,
            epochs: 30,
            lr: 3e-3,
            batch: 32,
            seed: 4,
            paths: None,
            decoding_walks: None,
        };
        let fresh = build_reach_head(&model.manifest, GoalModality::Image, 9, &dev).unwrap();
        let before = score(&fresh.net, &pairs, &dev).unwrap();
        let (part, losses) = fit(&model, &pairs, &settings, &dev).unwrap();
        let after = score(&part.net, &pairs, &dev).unwrap();
        assert!(losses.last().unwrap() < &losses[0], "{losses:?}");
        assert!(
            after.accuracy > 0.95 && after.loss < before.loss,
            "{before:?} -> {after:?}"
        );
    }
}
