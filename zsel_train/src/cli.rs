//! The command line of `zsel_train`: one subcommand per stage, `run` for the whole recipe, `eval`,
//! `export`, `curves` and `status`.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// The offline trainer of zsel.
#[derive(Parser, Debug)]
#[command(name = "zsel_train", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
    /// Worker threads for the simulator and the tensor ops (default: all cores).
    #[arg(long, global = true)]
    pub threads: Option<usize>,
    /// Encoder kernels: candle's stock ops or zsel's own.
    #[arg(long, global = true, value_enum, default_value_t = KernelChoice::Stock)]
    pub kernels: KernelChoice,
    /// Convolution precision of the zsel kernels, for inference and training: `f32`, or `bf16`
    /// (AVX512-BF16 products, f32 sums; mixed precision in training). Default: f32, or what
    /// ZSEL_KERNELS_PRECISION / ZSEL_KERNELS_TRAIN_PRECISION say.
    #[arg(long, global = true)]
    pub precision: Option<String>,
}

/// Which implementation the encoders' hot ops use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum KernelChoice {
    /// Stock candle ops.
    Stock,
    /// zsel_kernels custom ops.
    Zsel,
}

/// Where a stage runs and whether it continues.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// The recipe (params/train/*.yaml).
    #[arg(long, default_value = "params/train/zsel-default.yaml")]
    pub recipe: PathBuf,
    /// The run folder: checkpoints, logs, curves and the current model of every stage.
    #[arg(long, default_value = "runs/zsel-default")]
    pub run_dir: PathBuf,
    /// Continue from the stage's checkpoint instead of starting it anew.
    #[arg(long)]
    pub resume: bool,
}

/// Scenes to evaluate on: a split or an explicit seed range.
#[derive(Args, Debug, Clone)]
pub struct SceneArgs {
    /// `train`, `val` or `test`.
    #[arg(long, default_value = "test", conflicts_with = "scene_seeds")]
    pub split: String,
    /// Explicit scene seeds `FIRST..LAST` (exclusive), e.g. 900000..900050, instead of a split.
    #[arg(long)]
    pub scene_seeds: Option<String>,
    /// Use only the first N houses of the split or range.
    #[arg(long)]
    pub max_houses: Option<usize>,
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Every stage of the recipe in order (each resumes where it stopped with --resume).
    Run(RunArgs),
    /// Stage 1: pretrain the observation / image-goal encoder on rendered views.
    Pretrain(RunArgs),
    /// Stage 2: imitation warm start of the policy (behaviour cloning + DAgger).
    Imitate(RunArgs),
    /// Stage 3: PPO over frozen embeddings with the view reward.
    Ppo(RunArgs),
    /// Stage 4: distil the label, sketch, audio and edgemap goal encoders.
    Distill(RunArgs),
    /// Success and SPL per task and modality, with random and oracle agents.
    Eval {
        /// The model folder to evaluate.
        #[arg(long, default_value = "models/zsel-default")]
        model: PathBuf,
        /// Scenes.
        #[command(flatten)]
        scenes: SceneArgs,
        /// Episodes per task/modality cell and seed.
        #[arg(long, default_value_t = 50)]
        episodes: usize,
        /// Evaluation seeds (mean ± std over them).
        #[arg(long, default_value_t = 3)]
        seeds: u64,
        /// Only these tasks (imagenav, objectnav, roomnav, viewnav); default all.
        #[arg(long, value_delimiter = ',')]
        tasks: Vec<String>,
        /// Output stem: writes STEM.md and STEM.json.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Sample actions instead of taking the most probable one.
        #[arg(long)]
        sample: bool,
        /// STOP only when its probability reaches this (overrides the manifest's
        /// `decoding.stop_threshold`; 1 or more turns the threshold off).
        #[arg(long)]
        stop_threshold: Option<f32>,
    },
    /// Choose each goal modality's STOP threshold on validation houses: evaluate the frozen
    /// agent (sampled) once per candidate, keep per modality the best mean success.
    CalibrateStop {
        /// The model folder.
        #[arg(long, default_value = "models/zsel-default")]
        model: PathBuf,
        /// Scenes (use validation houses: the choice must not see the test split).
        #[command(flatten)]
        scenes: SceneArgs,
        /// Episodes per task/modality cell and seed.
        #[arg(long, default_value_t = 30)]
        episodes: usize,
        /// Evaluation seeds.
        #[arg(long, default_value_t = 1)]
        seeds: u64,
        /// Candidate thresholds, `none` for no threshold.
        #[arg(long, default_value = "none,0.2,0.3,0.4,0.5")]
        thresholds: String,
        /// Output stem: writes STEM.md and STEM.json.
        #[arg(long, default_value = "stop_sweep")]
        out: PathBuf,
        /// Write the chosen thresholds into the model's manifest (`decoding`).
        #[arg(long)]
        write: bool,
        /// Which probability the thresholds apply to: `policy` (its STOP, the default) or
        /// `reach_head`; `--write` stores it as the decoding's `stop_source`.
        #[arg(long)]
        stop_source: Option<String>,
    },
    /// Fit the model's reach head (STOP from "a STOP here succeeds", view and goal in f_G^I's
    /// space) on rendered pairs from training houses; writes it into the model folder.
    TrainReachHead {
        /// The model folder (its f_G^I embeds the pairs; the head is written into it).
        #[arg(long, default_value = "models/zsel-default")]
        model: PathBuf,
        /// The goal modality the head serves: `image` fits the shared head; `label`, `sketch`,
        /// `audio` (goal regions of categories and rooms) and `edgemap` (goal poses) fit their
        /// own, fed with their own encoder's goal embeddings.
        #[arg(long, default_value = "image")]
        modality: String,
        /// How the head sees the current view: `image` (f_G^I on the frame) or, for edgemap
        /// goals, `edgemap` (the frame's edgemap through f_G^E). Written into the manifest's
        /// `reach_view_by_modality`, which the node and `eval` follow.
        #[arg(long, default_value = "image")]
        view: String,
        /// Training houses: the first N of the train split (the last 5 % are held out).
        #[arg(long, default_value_t = 1000)]
        houses: usize,
        /// Goal views per house (each with one positive and up to three negative views); for
        /// label, sketch and audio: goals per category and room type in the house (each with
        /// two positive and three negative views).
        #[arg(long, default_value_t = 60)]
        goals_per_house: usize,
        /// Image and edgemap heads: this many more negatives per goal view, 1.2–2.5 m away in
        /// sight of it and facing within 45° of its heading (the near misses a head STOPs at).
        #[arg(long, default_value_t = 0)]
        look_alikes: usize,
        /// Image and edgemap heads: positives lie within this distance (m) of the goal pose (a
        /// STOP succeeds within 1 m; a smaller radius makes the head fire nearer the goal).
        #[arg(long, default_value_t = crate::reach_pairs::POSITIVE_RADIUS_M)]
        positive_radius: f32,
        /// Image and edgemap heads: … and within this many degrees of its heading (a STOP
        /// succeeds at any heading; a wider bound shows the head less of the goal photo).
        #[arg(long, default_value_t = crate::reach_pairs::POSITIVE_HEADING_DEG)]
        positive_heading: f32,
        /// Image and edgemap heads: negatives lie at least this far (m) from the goal pose (1 or
        /// more: a STOP fails from 1 m).
        #[arg(long, default_value_t = crate::reach_pairs::NEGATIVE_MIN_DISTANCE_M)]
        negative_min_distance: f32,
        /// The head also compares the goal's and the view's maps (the third block's unless
        /// `--map-block` says otherwise), cell by cell
        /// (image goals, or edgemap goals with `--view edgemap`); written into the manifest's
        /// `reach_head_sees_maps`.
        #[arg(long)]
        maps: bool,
        /// With `--maps`: compare the maps after this backbone block (2: 8×8 cells at 64²)
        /// instead of the third's; written into the manifest's `reach_map_block_by_modality`.
        #[arg(long, requires = "maps")]
        map_block: Option<usize>,
        /// Passes over the pairs.
        #[arg(long, default_value_t = 6)]
        epochs: usize,
        /// AdamW learning rate.
        #[arg(long, default_value_t = 1e-3)]
        lr: f64,
        /// Seed of poses, initialisation and order.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Image heads only: also walk this many ImageNav episodes in the training houses with
        /// the frozen agent (STOP masked) and add the views along its paths as pairs, positive
        /// where a STOP succeeds (the head's hard negatives come from there). 0: none.
        #[arg(long, default_value_t = 0)]
        path_episodes: usize,
        /// Each such path is cut after this many steps.
        #[arg(long, default_value_t = 500)]
        path_max_steps: u32,
        /// Every N-th step of a path becomes a pair.
        #[arg(long, default_value_t = 4)]
        path_stride: usize,
        /// Image heads only: also walk this many ImageNav episodes in the training houses with
        /// the model's full decoding (its current head, homing, goal memory) and add the views
        /// along the walks as pairs, labelled as the rendered ones (the band between the
        /// positive radius and the negatives' distance left out). 0: none.
        #[arg(long, default_value_t = 0)]
        decoding_walks: usize,
        /// Every N-th step of such a walk becomes a pair.
        #[arg(long, default_value_t = 2)]
        decoding_walk_stride: u32,
    },
    /// Fit the model's goal-offset head (where the goal pose lies from the view, in metres
    /// ahead and to the left, on the features the image reach head compares) on rendered
    /// last-mile views from training houses; writes it into the model folder.
    TrainGoalOffset {
        /// The model folder (its f_G^I and image reach head's map grid; the head is written
        /// into it).
        #[arg(long, default_value = "models/zsel-default")]
        model: PathBuf,
        /// Training houses: the first N of the train split (the last fifth are held out).
        #[arg(long, default_value_t = 1000)]
        houses: usize,
        /// Goal poses per house (each with a positive, three look-alikes and a near negative
        /// view; those within 2 m and 75° of the goal are kept).
        #[arg(long, default_value_t = 40)]
        goals_per_house: usize,
        /// Passes over the pairs.
        #[arg(long, default_value_t = 12)]
        epochs: usize,
        /// AdamW learning rate.
        #[arg(long, default_value_t = 1e-3)]
        lr: f64,
        /// Also switch image goals' last mile on: a reach head STOP first walks to the side
        /// the head puts the goal when that is at least this far (m); written into the
        /// manifest's `decoding.last_mile_side_by_modality`.
        #[arg(long)]
        last_mile_side: Option<f32>,
        /// Per goal pose, this many more views that see the goal position from 1–4.5 m away
        /// (homing from across a room; 0: the last mile's views only).
        #[arg(long, default_value_t = 0)]
        sighted_views: usize,
        /// Per goal pose, this many more views within 3 m at any heading, for a gate
        /// (`gate.*`): the probability that the view faces within 45° of the goal view, where
        /// its offsets mean something (0: no gate).
        #[arg(long, default_value_t = 0)]
        gate_views: usize,
        /// Correlate this backbone block's maps (the second is 8×8 at 64²) instead of the
        /// image reach head's. The decoding feeds the head the reach head's features, so a
        /// head on another block is only scored (`goal_offset_image_scored_only.json`); the
        /// model is left as it was.
        #[arg(long)]
        map_block: Option<usize>,
    },
    /// Fit the model's goal locator (where the goal pose lies from the view, from both views'
    /// first-block f_G^I maps) on rendered views of training houses; it is written into the
    /// model folder beside a report on held-out houses.
    TrainGoalLocator {
        /// The model folder (its f_G^I; the locator is written into it).
        #[arg(long, default_value = "models/zsel-default")]
        model: PathBuf,
        #[command(flatten)]
        settings: crate::train_goal_locator::GoalLocatorTraining,
    },
    /// Copy the run's current model into a model folder with manifest and provenance.
    Export {
        /// The run folder.
        #[arg(long, default_value = "runs/zsel-default")]
        run_dir: PathBuf,
        /// The model folder to write.
        #[arg(long, default_value = "models/zsel-default")]
        out: PathBuf,
        /// Store weights in f16.
        #[arg(long)]
        f16: bool,
        /// Write this STOP threshold into the manifest's `decoding` (chosen on validation houses).
        #[arg(long)]
        stop_threshold: Option<f32>,
        /// The recipe the run was trained with, recorded in the manifest's provenance.
        #[arg(long, default_value = "params/train/zsel-default.yaml")]
        recipe: PathBuf,
    },
    /// Redraw a stage's learning curves from its CSV log.
    Curves {
        /// The run folder.
        #[arg(long, default_value = "runs/zsel-default")]
        run_dir: PathBuf,
    },
    /// Show how far each stage of a run is.
    Status {
        /// The run folder.
        #[arg(long, default_value = "runs/zsel-default")]
        run_dir: PathBuf,
    },
}
