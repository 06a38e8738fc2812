//! The stages wired to the simulator and the agent's model files: each stage loads the run's
//! current model (`<run>/model/`, a normal model folder), trains its part with checkpoints in
//! `<run>/<stage>/`, and writes the model back; `run` chains them; `export` copies the model
//! with its provenance into `models/`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};
use zsel_msgs::{Action, GoalModality};
use zsel_node::agent::HeadMoves;
use zsel_node::model_files::{
    check_threshold, Decoding, Manifest, Model, Part, StopSource, Storage, DEFAULT_REACH_THRESHOLD,
    MANIFEST_FILE,
};
use zsel_node::nn::{Kernels, VisualEncoder};
use zsel_sim_bridge::env::Env;
use zsel_sim_bridge::goal::{GoalSplit, SketchBank};
use zsel_sim_bridge::metrics::EpisodeMetrics;
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::scene::{mix64, scene_seeds, SceneSplit};
use zsel_sim_bridge::task::{Episode, WorldCache};

use crate::checkpoint::{load, load_varmap};
use crate::cli::{KernelChoice, RunArgs, SceneArgs};
use crate::collect::FrozenEncoders;
use crate::config::{DistillTarget, SceneSet as SceneSetConfig, TrainConfig};
use crate::curves::plot_csv;
use crate::distill::{distill_panels, train_distill, DistillSource};
use crate::distill_data::{retrieval, BankPairs};
use crate::embed::{encode_images, ViewEncoder};
use crate::eval::{
    cell_episodes, default_cells, evaluate, run_episodes_observed, EvalAgent, EvalCell, ReachStop,
    SceneSet, StepSignals, ALL_AGENTS,
};
use crate::pretrain::{pretrain_panels, train_pretrain, PretrainState};
use crate::progress::timestamp;
use crate::prototype_pairs::{label_prototypes, prototype_accuracy, PrototypePairs};
use crate::report::{AgentKind, EvalReport, ResultRow};
use crate::sim_envs::{SimTrainEnvs, ViewStopZone};
use crate::sim_views::{view_bank, Houses, SimViewPairs};
use crate::stage::StageDir;
use crate::train_imitation::{
    imitation_panels, train_imitation, ImitationState, OBSERVATION_PREFIX,
};
use crate::train_ppo::{ppo_panels, train_ppo, PpoState};

/// Houses used by the offline stages (pretraining, distillation) when the recipe gives no count.
pub const DEFAULT_OFFLINE_HOUSES: usize = 200;
/// Held-out houses of the retrieval test.
pub const RETRIEVAL_HOUSES: usize = 20;

/// Sizes the global thread pool (rayon, also used by candle's CPU ops).
pub fn set_threads(threads: Option<usize>) -> Result<()> {
    if let Some(n) = threads {
        if n == 0 {
            bail!("--threads must be at least 1");
        }
        std::env::set_var("RAYON_NUM_THREADS", n.to_string());
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("setting up the thread pool")?;
    }
    Ok(())
}

/// The kernels chosen on the command line.
pub fn kernels(choice: KernelChoice) -> Kernels {
    match choice {
        KernelChoice::Stock => Kernels::Stock,
        KernelChoice::Zsel => Kernels::Zsel,
    }
}

/// A timestamped progress line on stderr.
pub fn log(msg: &str) {
    eprintln!("[{}] {msg}", timestamp());
}

/// The run's current model folder.
pub fn model_dir(run_dir: &Path) -> PathBuf {
    run_dir.join("model")
}

/// Which stages a run has finished, kept in `<run>/stages.json`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct StagesDone {
    /// Stage names in the order they finished.
    pub done: Vec<String>,
}

fn stages_path(run_dir: &Path) -> PathBuf {
    run_dir.join("stages.json")
}

/// Reads the finished stages (none for a new run).
pub fn stages_done(run_dir: &Path) -> Result<StagesDone> {
    let p = stages_path(run_dir);
    if !p.exists() {
        return Ok(StagesDone::default());
    }
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))
}

fn mark_done(run_dir: &Path, stage: &str) -> Result<()> {
    let mut s = stages_done(run_dir)?;
    if !s.done.iter().any(|d| d == stage) {
        s.done.push(stage.to_string());
    }
    let p = stages_path(run_dir);
    let tmp = p.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(&s)?)?;
    std::fs::rename(&tmp, &p)?;
    Ok(())
}

/// Loads the run's model, or initialises one from the recipe for a new run.
pub fn load_or_init_model(run_dir: &Path, cfg: &TrainConfig, kernels: Kernels) -> Result<Model> {
    let dir = model_dir(run_dir);
    if dir.join(MANIFEST_FILE).exists() {
        let mut m = Model::load(&dir, kernels, &Device::Cpu)?;
        if m.manifest.architecture.policy_goal_match != cfg.policy_goal_match {
            // The policy's input changed in the recipe: only allowed before a policy stage has
            // finished; the encoders are kept and the policy starts afresh.
            let done = stages_done(run_dir)?;
            let policy_stages = ["imitation", "ppo"];
            if let Some(s) = policy_stages
                .iter()
                .find(|s| done.done.iter().any(|d| d == *s))
            {
                bail!(
                    "recipe sets policy_goal_match {} but the run's policy (stage {s} done) has {}",
                    cfg.policy_goal_match,
                    m.manifest.architecture.policy_goal_match
                );
            }
            log(&format!(
                "policy_goal_match {} -> {}: new policy, encoders kept",
                m.manifest.architecture.policy_goal_match, cfg.policy_goal_match
            ));
            m.manifest.architecture.policy_goal_match = cfg.policy_goal_match;
            m.reinit_policy(cfg.seed, &Device::Cpu)?;
            m.save(&dir)?;
        }
        match (
            m.manifest.architecture.policy_visit_features,
            cfg.policy_visit_features,
        ) {
            (false, true) => {
                log("policy_visit_features false -> true: the policy is widened with zero weights");
                m.widen_policy_for_visit_features(&Device::Cpu)?;
                m.save(&dir)?;
            }
            (true, false) => bail!(
                "the run's policy takes the visit features but the recipe does not set \
                 policy_visit_features"
            ),
            _ => {}
        }
        if m.manifest.architecture.resolution != cfg.resolution {
            bail!(
                "run model {} is at resolution {}, the recipe asks for {}",
                dir.display(),
                m.manifest.architecture.resolution,
                cfg.resolution
            );
        }
        return Ok(m);
    }
    let mut manifest = Manifest::reference(cfg.resolution);
    manifest.architecture.base_planes = cfg.base_planes;
    manifest.architecture.num_groups = (cfg.base_planes / 2).max(1);
    manifest.architecture.policy_goal_match = cfg.policy_goal_match;
    manifest.architecture.policy_visit_features = cfg.policy_visit_features;
    let model = Model::init(manifest, cfg.seed, kernels, &Device::Cpu)?;
    model.save(&dir)?;
    Ok(model)
}

fn save_model(model: &Model, run_dir: &Path) -> Result<()> {
    model.save(&model_dir(run_dir))
}

/// The first `count` houses of the train split (the offline heads' pairs come from there).
pub fn first_train_houses(count: usize) -> Result<Vec<u64>> {
    train_houses(
        &SceneSetConfig {
            split: Some("train".into()),
            count: Some(count),
            seeds: None,
        },
        count,
    )
}

/// Training houses of the recipe, at most `default_count` unless the recipe says how many.
pub fn train_houses(set: &SceneSetConfig, default_count: usize) -> Result<Vec<u64>> {
    let seeds: Vec<u64> = match (&set.split, &set.seeds) {
        (Some(s), None) => {
            let split =
                SceneSplit::parse(s).map_err(|e| anyhow::anyhow!("train_scenes.split: {e}"))?;
            if split == SceneSplit::Test {
                bail!("train_scenes: training on the test split is not allowed");
            }
            scene_seeds(split)
                .take(set.count.unwrap_or(default_count))
                .collect()
        }
        (None, Some([a, b])) => (*a..*b).take(set.count.unwrap_or(usize::MAX)).collect(),
        _ => bail!("train_scenes: give exactly one of split or seeds"),
    };
    if let Some(s) = seeds
        .iter()
        .find(|s| SceneSplit::of_seed(**s) == Some(SceneSplit::Test))
    {
        bail!("train_scenes: scene {s} belongs to the test split");
    }
    Ok(seeds)
}

fn guard_fresh(dir: &StageDir, resume: bool) -> Result<()> {
    if !resume && dir.checkpoint().exists() {
        bail!(
            "{} already has a checkpoint; pass --resume to continue it, or delete the folder to start over",
            dir.dir().display()
        );
    }
    Ok(())
}

/// A frozen visual encoder over detached copies of `vars` (f_O, or a goal-image part built as
/// a `VisualEncoder`): the kernels cache packed weights for plain tensors, never for variables.
fn frozen_visual(
    vars: &candle_nn::VarMap,
    model: &Model,
    kernels: Kernels,
) -> Result<VisualEncoder> {
    Ok(VisualEncoder::new(
        model.manifest.architecture.resnet9(kernels),
        model.manifest.architecture.embedding_size,
        zsel_node::nn::frozen_var_builder(vars, &Device::Cpu)?,
    )?)
}

/// Forgets a backbone's input statistics (mean 0, variance 1, no samples), so a student whose
/// inputs differ from views (sketches) learns its own from its first batches.
fn reset_input_statistics(vars: &candle_nn::VarMap) -> Result<()> {
    let data = vars.data().lock().expect("VarMap lock poisoned");
    for (k, v) in data.iter() {
        let value = if k.ends_with("normalize.var") {
            1.0
        } else if k.ends_with("normalize.mean") || k.ends_with("normalize.count") {
            0.0
        } else {
            continue;
        };
        v.set(&(v.as_tensor().zeros_like()? + value)?)?;
    }
    Ok(())
}

fn copy_vars(from: &candle_nn::VarMap, to: &candle_nn::VarMap) -> Result<()> {
    let src = from.data().lock().expect("VarMap lock poisoned");
    let dst = to.data().lock().expect("VarMap lock poisoned");
    for (k, v) in dst.iter() {
        let s = src
            .get(k)
            .with_context(|| format!("copying weights: source lacks {k}"))?;
        v.set(s.as_tensor())?;
    }
    Ok(())
}

/// Stage 1.
pub fn run_pretrain(args: &RunArgs, kernels: Kernels) -> Result<()> {
    let cfg = TrainConfig::load(&args.recipe)?;
    let dir = StageDir::new(&args.run_dir, "pretrain");
    guard_fresh(&dir, args.resume)?;
    let model = load_or_init_model(&args.run_dir, &cfg, kernels)?;
    let houses = train_houses(&cfg.train_scenes, DEFAULT_OFFLINE_HOUSES)?;
    log(&format!(
        "pretrain: generating {} training houses",
        houses.len()
    ));
    let t = Instant::now();
    let houses = Houses::generate(&houses)?;
    log(&format!(
        "pretrain: houses ready in {:.1} s",
        t.elapsed().as_secs_f64()
    ));
    let p = &cfg.pretrain;
    let mut source = SimViewPairs::new(
        houses,
        cfg.resolution,
        p.positive_radius_m,
        p.positive_heading_deg,
        0.01,
        cfg.seed ^ 0x9e,
    )?;
    let state = train_pretrain(
        &mut source,
        &model.observation.net,
        &model.observation.vars,
        p,
        &dir,
        args.resume,
        cfg.seed,
    )?;
    if state.step >= p.steps {
        // f_G^I starts as a copy of the pretrained encoder, and so do the sketch and edgemap
        // students (same architecture); all of them are frozen or distilled later.
        for m in [
            GoalModality::Image,
            GoalModality::Sketch,
            GoalModality::Edgemap,
        ] {
            if let Some(part) = model.goal_encoders.get(&m) {
                copy_vars(&model.observation.vars, &part.vars)?;
            }
        }
        save_model(&model, &args.run_dir)?;
        mark_done(&args.run_dir, "pretrain")?;
    }
    Ok(())
}

/// Runs `f` with f_G^I frozen and f_O frozen too, unless `live_observation`: then f_O encodes
/// with the model's own variables, so the encodings follow its training.
fn with_frozen<R>(
    model: &Model,
    kernels: Kernels,
    live_observation: bool,
    f: impl FnOnce(&FrozenEncoders<'_>) -> Result<R>,
) -> Result<R> {
    let goal_part = model
        .goal_encoders
        .get(&GoalModality::Image)
        .context("the model has no image-goal encoder")?;
    let goal_visual = frozen_visual(&goal_part.vars, model, kernels)?;
    let obs_visual = if live_observation {
        model.observation.net.clone()
    } else {
        frozen_visual(&model.observation.vars, model, kernels)?
    };
    let obs = |x: &Tensor| obs_visual.forward(x);
    let goal = |x: &Tensor| goal_visual.forward(x);
    f(&FrozenEncoders {
        observation: &obs,
        goal: &goal,
    })
}

/// Stage 2.
pub fn run_imitation(args: &RunArgs, kernels: Kernels) -> Result<()> {
    let cfg = TrainConfig::load(&args.recipe)?;
    let dir = StageDir::new(&args.run_dir, "imitation");
    guard_fresh(&dir, args.resume)?;
    let model = load_or_init_model(&args.run_dir, &cfg, kernels)?;
    let houses = train_houses(&cfg.train_scenes, DEFAULT_OFFLINE_HOUSES)?;
    let envs = SimTrainEnvs::new(
        cfg.imitation.num_envs,
        houses,
        cfg.resolution,
        cfg.seed ^ 0x1a1,
    )?;
    let train_observation = cfg.imitation.observation_encoder_lr > 0.0;
    let state: ImitationState = with_frozen(&model, kernels, train_observation, |enc| {
        train_imitation(
            envs,
            enc,
            &model.policy,
            train_observation.then_some(&model.observation),
            &cfg.imitation,
            &dir,
            args.resume,
            cfg.seed,
        )
    })?;
    if state.rounds >= cfg.imitation.rounds {
        save_model(&model, &args.run_dir)?;
        mark_done(&args.run_dir, "imitation")?;
    }
    Ok(())
}

/// Stage 3.
pub fn run_ppo(args: &RunArgs, kernels: Kernels) -> Result<()> {
    let cfg = TrainConfig::load(&args.recipe)?;
    let dir = StageDir::new(&args.run_dir, "ppo");
    guard_fresh(&dir, args.resume)?;
    let model = load_or_init_model(&args.run_dir, &cfg, kernels)?;
    let houses = train_houses(&cfg.train_scenes, DEFAULT_OFFLINE_HOUSES)?;
    let envs = SimTrainEnvs::new(cfg.ppo.num_envs, houses, cfg.resolution, cfg.seed ^ 0x990)?
        .stop_on_view(cfg.ppo.stop_from_reach)
        .coverage_bonus(cfg.ppo.coverage_bonus)
        .success_spl_bonus(cfg.ppo.success_spl_bonus)
        .path_cost(cfg.ppo.path_cost)
        .wrong_stop_penalty(cfg.ppo.wrong_stop_penalty)
        .view_stop_zone(ViewStopZone::narrowed(
            cfg.ppo.view_stop_radius_m,
            cfg.ppo.view_stop_heading_deg,
        ));
    let state: PpoState = with_frozen(&model, kernels, false, |enc| {
        train_ppo(
            envs,
            enc,
            &model.policy,
            &cfg.ppo,
            &dir,
            args.resume,
            cfg.seed,
        )
    })?;
    if state.done {
        save_model(&model, &args.run_dir)?;
        mark_done(&args.run_dir, "ppo")?;
    }
    Ok(())
}

/// The distilled modalities, in training order (cheapest first).
pub const DISTILLED: [GoalModality; 4] = [
    GoalModality::Label,
    GoalModality::Edgemap,
    GoalModality::Sketch,
    GoalModality::Audio,
];

/// Retrieval accuracy of one modality on held-out houses.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RetrievalResult {
    /// Modality.
    pub modality: String,
    /// Top-1 accuracy (goal → a matching view).
    pub top1: f64,
    /// Accuracy of a random pick.
    pub chance: f64,
    /// Queries asked.
    pub queries: usize,
    /// Held-out views searched.
    pub views: usize,
    /// Sketch and audio: share of held-out goals nearest (cosine) to their own category's
    /// label embedding f_G^L among the six categories (chance 1/6).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub category_top1: Option<f64>,
}

/// Stage 4 (and the retrieval test on test houses).
pub fn run_distill(args: &RunArgs, kernels: Kernels) -> Result<()> {
    let cfg = TrainConfig::load(&args.recipe)?;
    let model = load_or_init_model(&args.run_dir, &cfg, kernels)?;
    let d = &cfg.distill;
    let res = cfg.resolution;
    let houses = Houses::generate(&train_houses(&cfg.train_scenes, DEFAULT_OFFLINE_HOUSES)?)?;
    let views = view_bank(&houses, res, d.views_per_scene, cfg.seed ^ 0xd1)?;
    drop(houses);
    let goal_part = model
        .goal_encoders
        .get(&GoalModality::Image)
        .context("the model has no image-goal encoder")?;
    let target_net = frozen_visual(&goal_part.vars, &model, kernels)?;
    let embed_views = |views: &[crate::sim_views::LabelledView]| -> Result<Vec<Vec<f32>>> {
        let mut rgb = Vec::with_capacity(views.len() * res * res * 3);
        for v in views {
            rgb.extend_from_slice(&v.rgb);
        }
        let flat = encode_images(
            &|x| target_net.forward(x),
            &rgb,
            views.len(),
            res,
            32,
            &Device::Cpu,
        )?;
        Ok(flat
            .chunks(flat.len() / views.len().max(1))
            .map(|c| c.to_vec())
            .collect())
    };
    log(&format!(
        "distill: {} training views; embedding them with f_G^I",
        views.len()
    ));
    let targets = embed_views(&views)?;
    let sketches = SketchBank::load_default().ok();
    for m in DISTILLED {
        let Some(part) = model.goal_encoders.get(&m) else {
            continue;
        };
        if m == GoalModality::Sketch && sketches.is_none() {
            log("distill: no sketch drawings found; the sketch encoder is skipped");
            continue;
        }
        let dir = StageDir::new(&args.run_dir, &format!("distill_{}", m.name()));
        guard_fresh(&dir, args.resume)?;
        if !dir.checkpoint().exists() {
            // A fresh distillation starts from the recipe's init, whatever the model folder
            // holds: image-like students from the pretrained encoder (f_G^I, which stays as
            // pretraining left it, unlike f_O), the others from the seed.
            match m {
                GoalModality::Sketch | GoalModality::Edgemap => {
                    copy_vars(&goal_part.vars, &part.vars)?;
                    reset_input_statistics(&part.vars)?;
                }
                _ => {
                    let fresh =
                        Model::init(model.manifest.clone(), cfg.seed, kernels, &Device::Cpu)?;
                    let init = fresh
                        .goal_encoders
                        .get(&m)
                        .context("fresh model lacks the modality")?;
                    copy_vars(&init.vars, &part.vars)?;
                }
            }
        }
        let steps = d.steps_for(m);
        let rng = rand::SeedableRng::seed_from_u64(cfg.seed ^ m as u64);
        let prototypes: Vec<Vec<f32>>;
        let mut source: Box<dyn DistillSource> = match d.target_for(m) {
            DistillTarget::Views => Box::new(BankPairs {
                modality: m,
                views: &views,
                targets: &targets,
                encoder: part.net.as_ref(),
                sketches: sketches.as_ref(),
                negatives_per_positive: d.negatives_per_positive,
                min_fraction: d.min_visible_fraction,
                res,
                rng,
            }),
            DistillTarget::LabelPrototypes => {
                let label = model
                    .goal_encoders
                    .get(&GoalModality::Label)
                    .context("label prototypes need the label encoder")?;
                // DISTILLED puts the label first, so its student is finished by now.
                prototypes = label_prototypes(label.net.as_ref())?;
                Box::new(PrototypePairs {
                    modality: m,
                    prototypes: &prototypes,
                    encoder: part.net.as_ref(),
                    sketches: sketches.as_ref(),
                    negatives_per_positive: d.negatives_per_positive,
                    rng,
                })
            }
        };
        let state = train_distill(
            m.name(),
            source.as_mut(),
            part.net.as_ref(),
            &part.vars,
            steps,
            d.batch,
            if m == GoalModality::Label {
                d.lr
            } else {
                d.image_lr
            },
            d.negative_margin,
            d.checkpoint_every_s,
            &dir,
            args.resume,
        )?;
        if state.step >= steps {
            save_model(&model, &args.run_dir)?;
            mark_done(&args.run_dir, &format!("distill_{}", m.name()))?;
        }
    }
    // Retrieval on held-out test houses.
    let test: Vec<u64> = scene_seeds(SceneSplit::Test)
        .take(RETRIEVAL_HOUSES)
        .collect();
    let test_views = view_bank(&Houses::generate(&test)?, res, 20, cfg.seed ^ 0x7e57)?;
    let test_emb = embed_views(&test_views)?;
    let mut results = Vec::new();
    for m in DISTILLED {
        let Some(part) = model.goal_encoders.get(&m) else {
            continue;
        };
        if m == GoalModality::Sketch && sketches.is_none() {
            continue;
        }
        let (top1, chance, queries) = retrieval(
            m,
            part.net.as_ref(),
            &test_views,
            &test_emb,
            120,
            d.min_visible_fraction,
            sketches.as_ref(),
            res,
            7,
        )?;
        let category_top1 = match (m, model.goal_encoders.get(&GoalModality::Label)) {
            (GoalModality::Sketch | GoalModality::Audio, Some(label)) => Some(prototype_accuracy(
                m,
                part.net.as_ref(),
                &label_prototypes(label.net.as_ref())?,
                sketches.as_ref(),
                GoalSplit::Test,
                20,
                &mut rand::SeedableRng::seed_from_u64(cfg.seed ^ 0xca7),
            )?),
            _ => None,
        };
        log(&format!(
            "retrieval {}: top-1 {:.1}% (chance {:.1}%, {queries} queries){}",
            m.name(),
            100.0 * top1,
            100.0 * chance,
            category_top1.map_or(String::new(), |a| format!(
                "; category by label embedding {:.1}%",
                100.0 * a
            ))
        ));
        results.push(RetrievalResult {
            modality: m.name().into(),
            top1,
            chance,
            queries,
            views: test_views.len(),
            category_top1,
        });
    }
    let out = args.run_dir.join("retrieval.json");
    std::fs::write(&out, serde_json::to_string_pretty(&results)?)
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}

/// Every stage in order (pretrain, distill, imitation, PPO), skipping finished ones.
pub fn run_all(args: &RunArgs, kernels: Kernels) -> Result<()> {
    let done = stages_done(&args.run_dir)?.done;
    let is_done = |s: &str| done.iter().any(|d| d == s);
    if !is_done("pretrain") {
        run_pretrain(args, kernels)?;
    }
    // Distillation needs only the frozen f_G^I, so it runs before the policy stages: PPO last,
    // open-ended, is the stage a stop most likely interrupts.
    if !DISTILLED
        .iter()
        .all(|m| is_done(&format!("distill_{}", m.name())))
    {
        run_distill(args, kernels)?;
    }
    if !is_done("imitation") {
        run_imitation(args, kernels)?;
    }
    if !is_done("ppo") {
        run_ppo(args, kernels)?;
    }
    redraw_curves(&args.run_dir)?;
    Ok(())
}

/// The run's model with the newest weights of unfinished stages laid over it: the PPO (else
/// imitation) checkpoint's policy, the pretraining checkpoint's encoder when pretraining is
/// unfinished, each distillation checkpoint's student.
pub fn newest_model(run_dir: &Path, kernels: Kernels) -> Result<(Model, Vec<String>)> {
    let dir = model_dir(run_dir);
    let model = Model::load(&dir, kernels, &Device::Cpu)
        .with_context(|| format!("loading the run's model {}", dir.display()))?;
    let mut notes = Vec::new();
    let done = stages_done(run_dir)?.done;
    let pre = StageDir::new(run_dir, "pretrain").checkpoint();
    if !done.iter().any(|d| d == "pretrain") && pre.exists() {
        let (t, s): (_, PretrainState) = load(&pre)?;
        load_varmap(&model.observation.vars, &t, "encoder.", &pre)?;
        if let Some(p) = model.goal_encoders.get(&GoalModality::Image) {
            load_varmap(&p.vars, &t, "encoder.", &pre)?;
        }
        notes.push(format!(
            "encoders from the unfinished pretraining checkpoint (step {})",
            s.step
        ));
    }
    for stage in ["ppo", "imitation"] {
        let c = StageDir::new(run_dir, stage).checkpoint();
        if c.exists() {
            let (t, _): (_, serde_json::Value) = load(&c)?;
            load_varmap(&model.policy.vars, &t, "policy.", &c)?;
            notes.push(format!("policy from the {stage} checkpoint"));
            if t.keys().any(|k| k.starts_with(OBSERVATION_PREFIX)) {
                load_varmap(&model.observation.vars, &t, OBSERVATION_PREFIX, &c)?;
                notes.push(format!(
                    "f_O trained with the policy, from the {stage} checkpoint"
                ));
            }
            break;
        }
    }
    for m in DISTILLED {
        let c = StageDir::new(run_dir, &format!("distill_{}", m.name())).checkpoint();
        if let (true, Some(p)) = (c.exists(), model.goal_encoders.get(&m)) {
            let (t, _): (_, serde_json::Value) = load(&c)?;
            load_varmap(&p.vars, &t, "encoder.", &c)?;
        }
    }
    Ok((model, notes))
}

/// Writes the newest model of a run into `out` with provenance.
pub fn run_export(
    run_dir: &Path,
    out: &Path,
    f16: bool,
    stop_threshold: Option<f32>,
    recipe: &Path,
    kernels: Kernels,
) -> Result<()> {
    let (mut model, notes) = newest_model(run_dir, kernels)?;
    if let Some(t) = stop_threshold {
        if !(0.0..=1.0).contains(&t) {
            bail!("--stop-threshold must lie in [0, 1], got {t}")
        }
        model.manifest.decoding.stop_threshold = Some(t);
    }
    // A run started from an exported model (say PPO from a shipped imitation policy) keeps the
    // earlier stages' figures; this run's stages overwrite their own.
    let mut metrics = model.manifest.provenance.metrics.clone();
    if let Ok(Some(s)) = crate::train_ppo::ppo_checkpoint_state(&StageDir::new(run_dir, "ppo")) {
        metrics.insert("ppo_updates".to_string(), s.update as f64);
        metrics.insert("ppo_env_steps".to_string(), s.env_steps as f64);
        metrics.insert("ppo_hours".to_string(), s.wall_s / 3600.0);
    }
    let imit = StageDir::new(run_dir, "imitation").checkpoint();
    if imit.exists() {
        let (_, s): (std::collections::HashMap<String, Tensor>, ImitationState) = load(&imit)?;
        metrics.insert("imitation_rounds".to_string(), s.rounds as f64);
        metrics.insert("imitation_env_steps".to_string(), s.env_steps as f64);
        metrics.insert("imitation_hours".to_string(), s.wall_s / 3600.0);
    }
    let pre = StageDir::new(run_dir, "pretrain").checkpoint();
    if pre.exists() {
        let (_, s): (std::collections::HashMap<String, Tensor>, PretrainState) = load(&pre)?;
        metrics.insert("pretrain_steps".to_string(), s.step as f64);
        metrics.insert("pretrain_images".to_string(), s.images as f64);
        metrics.insert("pretrain_hours".to_string(), s.wall_s / 3600.0);
    }
    model.manifest.provenance.recipe = format!("{} (see MODEL_CARD.md)", recipe.display());
    model.manifest.provenance.steps = ["imitation_env_steps", "ppo_env_steps"]
        .iter()
        .filter_map(|k| metrics.get(*k))
        .sum::<f64>() as u64;
    model.manifest.provenance.metrics = metrics;
    model.manifest.provenance.notes = format!(
        "exported from {} by zsel_train export; {}",
        run_dir.display(),
        notes.join("; ")
    );
    model.manifest.storage = if f16 { Storage::F16 } else { Storage::F32 };
    model.save(out)?;
    log(&format!(
        "exported {} to {}",
        run_dir.display(),
        out.display()
    ));
    Ok(())
}

/// Redraws every stage's curves.
pub fn redraw_curves(run_dir: &Path) -> Result<()> {
    let mut stages: Vec<(String, Vec<crate::curves::Panel>, &str)> = vec![
        ("pretrain".into(), pretrain_panels(), "step"),
        ("imitation".into(), imitation_panels(), "env_steps"),
        ("ppo".into(), ppo_panels(), "env_steps"),
    ];
    for m in DISTILLED {
        stages.push((format!("distill_{}", m.name()), distill_panels(), "step"));
    }
    for (name, panels, x) in stages {
        let dir = StageDir::new(run_dir, &name);
        if dir.csv().exists() {
            plot_csv(&dir.csv(), x, &panels, &dir.curves())?;
            log(&format!("wrote {}", dir.curves().display()));
        }
    }
    Ok(())
}

/// Prints each stage's progress.
pub fn print_status(run_dir: &Path) -> Result<()> {
    println!(
        "run {}: finished stages {:?}",
        run_dir.display(),
        stages_done(run_dir)?.done
    );
    let pre = StageDir::new(run_dir, "pretrain").checkpoint();
    if pre.exists() {
        let (_, s): (std::collections::HashMap<String, Tensor>, PretrainState) = load(&pre)?;
        println!(
            "pretrain: step {} ({} images, {:.2} h)",
            s.step,
            s.images,
            s.wall_s / 3600.0
        );
    }
    let imit = StageDir::new(run_dir, "imitation").checkpoint();
    if imit.exists() {
        let (_, s): (std::collections::HashMap<String, Tensor>, ImitationState) = load(&imit)?;
        println!(
            "imitation: {} rounds ({} env steps, {:.2} h)",
            s.rounds,
            s.env_steps,
            s.wall_s / 3600.0
        );
    }
    if let Some(s) = crate::train_ppo::ppo_checkpoint_state(&StageDir::new(run_dir, "ppo"))? {
        println!(
            "ppo: update {} ({} env steps, {} episodes, {:.2} h)",
            s.update,
            s.env_steps,
            s.episodes,
            s.wall_s / 3600.0
        );
    }
    Ok(())
}

/// A model loaded frozen for evaluation, with the scenes it is evaluated on.
pub struct EvalSetup {
    /// The model.
    pub model: Model,
    /// The scenes (unhealthy houses dropped).
    pub scenes: SceneSet,
    /// Where STOP comes from for every modality, overriding the manifest's decoding
    /// (`set_stop_source`); None: the manifest's per-modality choice.
    pub stop_source: Option<StopSource>,
}

impl EvalSetup {
    /// Loads `model_path` frozen and resolves `scenes`.
    pub fn load(model_path: &Path, scenes: &SceneArgs, kernels: Kernels) -> Result<Self> {
        let mut model = Model::load(model_path, kernels, &Device::Cpu)?;
        model.freeze(kernels, &Device::Cpu)?;
        let mut set = SceneSet::parse(
            &scenes.split,
            scenes.scene_seeds.as_deref(),
            scenes.max_houses,
        )?;
        set.seeds = crate::sim_views::healthy_seeds(&set.seeds);
        if scenes.scene_seeds.is_none() && scenes.split == "train" {
            log("warning: evaluating on training houses");
        }
        Ok(EvalSetup {
            model,
            scenes: set,
            stop_source: None,
        })
    }

    /// Takes STOP from the policy or from the model's reach head (an error if it has none).
    pub fn set_stop_source(&mut self, source: StopSource) -> Result<()> {
        let headless = GoalModality::ALL
            .iter()
            .all(|&m| self.model.reach_head_for(m).is_none());
        if source == StopSource::ReachHead && headless {
            bail!("the model has no reach head (train one with `zsel_train train-reach-head`)")
        }
        self.stop_source = Some(source);
        Ok(())
    }

    /// Where goals of `m` take STOP from.
    pub fn stop_source_for(&self, m: GoalModality) -> StopSource {
        self.stop_source
            .unwrap_or_else(|| self.model.manifest.decoding.stop_source_for(m))
    }

    /// The ZSEL agent for goals of modality `m` (None when the model has no encoder for it),
    /// decoding with STOP threshold `stop_threshold(m)`.
    pub fn agent_for(
        &self,
        m: GoalModality,
        sample: bool,
        stop_threshold: &dyn Fn(GoalModality) -> Option<f32>,
    ) -> Option<EvalAgent<'_>> {
        self.model
            .goal_encoders
            .get(&m)
            .map(
                |p: &Part<Box<dyn zsel_node::goal::GoalEncoder>>| EvalAgent {
                    observation: &self.model.observation.net,
                    policy: &self.model.policy.net,
                    goal_encoder: p.net.as_ref(),
                    sample,
                    stop_threshold: stop_threshold(m),
                    reach: match self.stop_source_for(m) {
                        StopSource::ReachHead => self.reach_stop(m),
                        StopSource::Policy => None,
                    },
                    reach_steps: self.model.manifest.decoding.reach_steps_for(m),
                    moves: HeadMoves::from_decoding(&self.model.manifest.decoding, m),
                    move_temperature: self.model.manifest.decoding.move_temperature_for(m),
                    goal_offset: self.model.goal_offset_heads.get(&m).map(|p| &p.net),
                    goal_locator: self.model.goal_locators.get(&m).map(|p| &p.net),
                },
            )
    }

    /// The reach head goals of `m` use, with the encoder it embeds views with (as the
    /// manifest's `reach_view_by_modality` says), if the model has both.
    pub fn reach_stop(&self, m: GoalModality) -> Option<ReachStop<'_>> {
        let view = self.model.manifest.reach_view_for(m);
        Some(ReachStop {
            head: self.model.reach_head_for(m)?,
            view: ViewEncoder {
                view,
                encoder: self
                    .model
                    .goal_encoders
                    .get(&view.encoder_modality())?
                    .net
                    .as_ref(),
            },
        })
    }

    /// The model in `model_dir` on the first `first_houses` validation houses, with the
    /// ImageNav cells of `difficulty` (`all`: every one): what the diagnostic examples walk.
    pub fn imagenav_validation(
        model_dir: &Path,
        first_houses: usize,
        difficulty: &str,
    ) -> Result<(Self, Vec<EvalCell>)> {
        Self::imagenav_on("val", model_dir, first_houses, difficulty)
    }

    /// `imagenav_validation` on the first houses of `split` (train, val or test).
    pub fn imagenav_on(
        split: &str,
        model_dir: &Path,
        first_houses: usize,
        difficulty: &str,
    ) -> Result<(Self, Vec<EvalCell>)> {
        let scenes = SceneArgs {
            split: split.into(),
            scene_seeds: None,
            max_houses: Some(first_houses),
        };
        let setup = EvalSetup::load(model_dir, &scenes, Kernels::Zsel)?;
        let cells: Vec<EvalCell> = default_cells(&["imagenav".to_string()])?
            .into_iter()
            .filter(|c| difficulty == "all" || c.difficulty_name() == difficulty)
            .collect();
        if cells.is_empty() {
            bail!("difficulty {difficulty:?}: not an ImageNav cell (easy, medium, hard or all)");
        }
        Ok((setup, cells))
    }

    /// The model's full decoding on `count` episodes of `cell`, those of `eval`'s seed `seed`
    /// (the same episodes, environments and draws), with `each` called before every step of
    /// every unfinished episode: its index, its environment, the action about to be taken (an
    /// oracle may replace it) and what the decoding saw. Returns the episodes and their metrics.
    pub fn walk_cell(
        &self,
        cell: &EvalCell,
        count: usize,
        seed: u64,
        each: &mut dyn FnMut(usize, &Env, &mut Action, &StepSignals) -> Result<()>,
    ) -> Result<(Vec<Episode>, Vec<EpisodeMetrics>)> {
        let decoding = &self.model.manifest.decoding;
        let agent = self
            .agent_for(cell.modality, true, &|m| decoding.stop_threshold_for(m))
            .with_context(|| format!("model has no {} encoder", cell.modality))?;
        let worlds = Arc::new(WorldCache::new(NavConfig::default(), 64));
        let episodes = cell_episodes(cell, &self.scenes, seed, count, &worlds)?;
        let metrics = run_episodes_observed(
            AgentKind::Zsel,
            Some(&agent),
            cell,
            &episodes,
            worlds,
            self.resolution(),
            16,
            mix64(seed ^ 0xe7a1),
            Some(&mut |s| {
                for (i, env) in s.envs.iter().enumerate() {
                    if !s.done[i] {
                        let signal = s.signals.get(i).context("the agent reports its signals")?;
                        each(s.first + i, env, &mut s.actions[i], signal)?;
                    }
                }
                Ok(())
            }),
        )?;
        Ok((episodes, metrics))
    }

    /// The model's input resolution.
    pub fn resolution(&self) -> usize {
        self.model.manifest.architecture.resolution
    }

    /// Evaluates `cells` for the agents `kinds`, the ZSEL one decoding with `stop_threshold(m)`.
    pub fn evaluate(
        &self,
        cells: &[EvalCell],
        episodes: usize,
        seeds: u64,
        kinds: &[AgentKind],
        sample: bool,
        stop_threshold: &dyn Fn(GoalModality) -> Option<f32>,
    ) -> Result<Vec<ResultRow>> {
        let agent_for = |m: GoalModality| -> Result<Option<EvalAgent<'_>>> {
            Ok(self.agent_for(m, sample, stop_threshold))
        };
        evaluate(
            cells,
            &self.scenes,
            episodes,
            seeds,
            self.resolution(),
            kinds,
            &agent_for,
            &log,
        )
    }
}

/// The goal modalities of `cells`, each once, in table order.
pub fn cell_modalities(cells: &[EvalCell]) -> Vec<GoalModality> {
    let mut modalities = Vec::new();
    for c in cells {
        if !modalities.contains(&c.modality) {
            modalities.push(c.modality);
        }
    }
    modalities
}

/// How actions are chosen, in words, for a report: `sampled` / `greedy` (with each modality's
/// move temperature other than 1) and the STOP threshold of each modality in `modalities`,
/// marked where it applies to the reach head; `stop_threshold` and `stop_source` are
/// `decoding`'s or the command line's.
pub fn describe_decoding(
    sample: bool,
    modalities: &[GoalModality],
    decoding: &Decoding,
    stop_threshold: &dyn Fn(GoalModality) -> Option<f32>,
    stop_source: &dyn Fn(GoalModality) -> StopSource,
) -> String {
    let temperatures: Vec<String> = modalities
        .iter()
        .map(|&m| (m, decoding.move_temperature_for(m)))
        .filter(|(_, t)| *t != 1.0)
        .map(|(m, t)| format!("{} at temperature {t}", m.name()))
        .collect();
    let mode = match (sample, temperatures.is_empty()) {
        (false, _) => "greedy".to_string(),
        (true, true) => "sampled".to_string(),
        (true, false) => format!("sampled (moves of {})", temperatures.join(", ")),
    };
    let thresholds: Vec<String> = modalities
        .iter()
        .filter_map(|&m| match stop_source(m) {
            StopSource::ReachHead => Some(format!(
                "{} {} on the reach head{}{}{}{}{}{}{}",
                m.name(),
                stop_threshold(m).unwrap_or(DEFAULT_REACH_THRESHOLD),
                match decoding.reach_steps_for(m) {
                    1 => String::new(),
                    n => format!(", {n} steps in a row"),
                },
                match decoding.reach_forward_for(m) {
                    0 => String::new(),
                    1 => ", then one step forward".to_string(),
                    n => format!(", then {n} steps forward"),
                },
                match decoding.last_mile_side_for(m) {
                    None => String::new(),
                    Some(side) => format!(
                        " (a last mile where the goal-offset head puts the goal {side} m or more \
                         to one side)"
                    ),
                },
                match decoding.homing_from_for(m) {
                    None => String::new(),
                    Some(from) => format!(
                        ", steering to the goal-offset head's guess from a reach probability \
                         of {from}"
                    ),
                },
                match decoding.look_around_every_for(m) {
                    None => String::new(),
                    Some(every) => format!(
                        ", looking around at the start and after every {every} steps without a look"
                    ),
                },
                match decoding.goal_memory_steps_for(m) {
                    None => String::new(),
                    Some(keep) => format!(
                        ", remembering where the goal-offset head put the goal for {keep} steps"
                    ),
                },
                match decoding.escape_after_for(m) {
                    None => String::new(),
                    Some(after) => format!(
                        ", walking off toward the least visited side after {after} steps within 1 m"
                    ),
                }
            )),
            StopSource::Policy => stop_threshold(m).map(|t| format!("{} {t}", m.name())),
        })
        .collect();
    if thresholds.is_empty() {
        mode
    } else {
        format!(
            "{mode}, STOP when its probability reaches the modality's threshold ({}; none for the others)",
            thresholds.join(", ")
        )
    }
}

/// `zsel_train eval`.
#[allow(clippy::too_many_arguments)]
pub fn run_eval(
    model_path: &Path,
    scenes: &SceneArgs,
    episodes: usize,
    seeds: u64,
    tasks: &[String],
    out: &Path,
    sample: bool,
    stop_threshold: Option<f32>,
    kernels: Kernels,
) -> Result<()> {
    let setup = EvalSetup::load(model_path, scenes, kernels)?;
    if let Some(t) = stop_threshold {
        check_threshold(Some(t.min(1.0))).context("--stop-threshold")?;
    }
    // The command line overrides every modality's threshold (1 or more: none); else the manifest.
    let decoding = &setup.model.manifest.decoding;
    let threshold = |m: GoalModality| match stop_threshold {
        Some(t) if t >= 1.0 => None,
        Some(t) => Some(t),
        None => decoding.stop_threshold_for(m),
    };
    let cells = default_cells(tasks)?;
    let rows = setup.evaluate(&cells, episodes, seeds, &ALL_AGENTS, sample, &threshold)?;
    let modalities = cell_modalities(&cells);
    let report = EvalReport {
        scenes: setup.scenes.description.clone(),
        weights: model_path.display().to_string(),
        decoding: describe_decoding(sample, &modalities, decoding, &threshold, &|m| {
            setup.stop_source_for(m)
        }),
        rows,
    };
    let (md, json) = report.write(out)?;
    log(&format!("wrote {} and {}", md.display(), json.display()));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn training_houses_never_come_from_the_test_split() {
        let set = SceneSetConfig {
            split: Some("train".into()),
            count: Some(3),
            seeds: None,
        };
        let seeds = train_houses(&set, 10).unwrap();
        assert!(!seeds.is_empty() && seeds.len() <= 3);
        assert!(seeds
            .iter()
            .all(|s| SceneSplit::of_seed(*s) == Some(SceneSplit::Train)));
        let test = SceneSetConfig {
            split: Some("test".into()),
            count: None,
            seeds: None,
        };
        assert!(train_houses(&test, 10)
            .unwrap_err()
            .to_string()
            .contains("test split"));
        let t0 = scene_seeds(SceneSplit::Test).start;
        let range = SceneSetConfig {
            split: None,
            count: None,
            seeds: Some([t0, t0 + 2]),
        };
        assert!(train_houses(&range, 10)
            .unwrap_err()
            .to_string()
            .contains("test split"));
    }

    #[test]
    fn stage_markers_and_the_fresh_start_guard() {
        let run = std::env::temp_dir().join(format!("zsel_pipeline_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run);
        std::fs::create_dir_all(&run).unwrap();
        assert!(stages_done(&run).unwrap().done.is_empty());
        mark_done(&run, "pretrain").unwrap();
        mark_done(&run, "pretrain").unwrap();
        mark_done(&run, "ppo").unwrap();
        assert_eq!(stages_done(&run).unwrap().done, vec!["pretrain", "ppo"]);
        let dir = StageDir::new(&run, "ppo");
        assert!(guard_fresh(&dir, false).is_ok());
        std::fs::create_dir_all(dir.dir()).unwrap();
        std::fs::write(dir.checkpoint(), b"x").unwrap();
        assert!(guard_fresh(&dir, false)
            .unwrap_err()
            .to_string()
            .contains("--resume"));
        assert!(guard_fresh(&dir, true).is_ok());
        std::fs::remove_dir_all(&run).unwrap();
    }

    #[test]
    fn export_keeps_the_figures_of_the_stages_the_run_started_from() {
        // A run whose model was copied from an exported imitation model, with no stage
        // checkpoint of its own: the export keeps the imitation figures and names the recipe.
        let root = std::env::temp_dir().join(format!("zsel_export_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let run = root.join("run");
        let mut model =
            Model::init(Manifest::reference(32), 1, Kernels::Stock, &Device::Cpu).unwrap();
        let m = &mut model.manifest.provenance.metrics;
        m.insert("imitation_env_steps".into(), 1000.0);
        m.insert("imitation_rounds".into(), 3.0);
        model.save(&model_dir(&run)).unwrap();
        let out = root.join("out");
        let recipe = Path::new("params/train/zsel-ppo-reach.yaml");
        run_export(&run, &out, false, None, recipe, Kernels::Stock).unwrap();
        let p = Manifest::read(&out).unwrap().provenance;
        assert_eq!(p.metrics.get("imitation_rounds"), Some(&3.0));
        assert_eq!(p.steps, 1000);
        assert!(
            p.recipe.starts_with("params/train/zsel-ppo-reach.yaml"),
            "{}",
            p.recipe
        );
        std::fs::remove_dir_all(&root).unwrap();
    }
}
