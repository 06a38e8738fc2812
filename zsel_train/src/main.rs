//! `zsel_train`: command-line entry of the offline trainer (see `zsel_train --help`).

use clap::Parser;
use zsel_train::cli::{Cli, Command};
use zsel_train::{calibrate_stop, pipeline, train_goal_locator, train_goal_offset, train_reach};

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("zsel_train: error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    pipeline::set_threads(cli.threads)?;
    if let Some(name) = &cli.precision {
        let precision = zsel_kernels::Precision::parse(name)?;
        zsel_kernels::set_inference_precision(precision);
        zsel_kernels::set_training_precision(precision);
    }
    let kernels = pipeline::kernels(cli.kernels);
    match cli.command {
        Command::Run(a) => pipeline::run_all(&a, kernels),
        Command::Pretrain(a) => pipeline::run_pretrain(&a, kernels),
        Command::Imitate(a) => pipeline::run_imitation(&a, kernels),
        Command::Ppo(a) => pipeline::run_ppo(&a, kernels),
        Command::Distill(a) => pipeline::run_distill(&a, kernels),
        Command::Eval {
            model,
            scenes,
            episodes,
            seeds,
            tasks,
            out,
            sample,
            stop_threshold,
        } => pipeline::run_eval(
            &model,
            &scenes,
            episodes,
            seeds,
            &tasks,
            &out,
            sample,
            stop_threshold,
            kernels,
        ),
        Command::TrainGoalOffset {
            model,
            houses,
            goals_per_house,
            epochs,
            lr,
            last_mile_side,
            sighted_views,
            gate_views,
            map_block,
        } => train_goal_offset::run_train_goal_offset(
            &model,
            &train_goal_offset::GoalOffsetTraining {
                houses,
                goals_per_house,
                epochs,
                lr,
                last_mile_side,
                sighted_views,
                gate_views,
                map_block,
            },
            kernels,
        ),
        Command::TrainGoalLocator { model, settings } => {
            train_goal_locator::run_train_goal_locator(&model, &settings, kernels)
        }
        Command::Export {
            run_dir,
            out,
            f16,
            stop_threshold,
            recipe,
        } => pipeline::run_export(&run_dir, &out, f16, stop_threshold, &recipe, kernels),
        Command::CalibrateStop {
            model,
            scenes,
            episodes,
            seeds,
            thresholds,
            out,
            write,
            stop_source,
        } => calibrate_stop::run_calibrate_stop(
            &model,
            &scenes,
            episodes,
            seeds,
            &calibrate_stop::parse_candidates(&thresholds)?,
            &out,
            write,
            stop_source.as_deref(),
            kernels,
        ),
        Command::TrainReachHead {
            model,
            modality,
            view,
            houses,
            goals_per_house,
            look_alikes,
            positive_radius,
            positive_heading,
            negative_min_distance,
            maps,
            map_block,
            epochs,
            lr,
            seed,
            path_episodes,
            path_max_steps,
            path_stride,
            decoding_walks,
            decoding_walk_stride,
        } => train_reach::run_train_reach_head(
            &model,
            &train_reach::ReachTraining {
                modality: zsel_msgs::GoalModality::parse(&modality)?,
                view: serde_yaml::from_str(&view)
                    .map_err(|e| anyhow::anyhow!("--view {view:?}: {e} (image or edgemap)"))?,
                houses,
                goals_per_house,
                look_alikes,
                positive_radius_m: positive_radius,
                positive_heading_deg: positive_heading,
                negative_min_distance_m: negative_min_distance,
                maps,
                map_block,
                epochs,
                lr,
                batch: 512,
                seed,
                paths: (path_episodes > 0).then_some(zsel_train::path_reach_pairs::PathMining {
                    episodes: path_episodes,
                    max_steps: path_max_steps,
                    stride: path_stride,
                    batch: 128,
                }),
                decoding_walks: (decoding_walks > 0).then_some(
                    zsel_train::decoding_reach_pairs::DecodingMining {
                        episodes: decoding_walks,
                        stride: decoding_walk_stride,
                    },
                ),
            },
            kernels,
        ),
        Command::Curves { run_dir } => pipeline::redraw_curves(&run_dir),
        Command::Status { run_dir } => pipeline::print_status(&run_dir),
    }
}
