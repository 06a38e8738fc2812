//! zsel_sim_bridge: the simulator as a ROS 2 node standing in for the robot. It runs episodes
//! (generated per task/split or from a dataset file), publishes camera frames, the pose and
//! each episode's goal, executes the actions it receives (lockstep or real time), publishes
//! EpisodeInfo/EpisodeResult and prints per-episode lines and an aggregate table.
//!
//! ```text
//! zsel_sim_bridge [--task T] [--modality M] [--split S] [--episodes N] [--seed K]
//!                 [--dataset FILE] [--mode lockstep|realtime] [--rate HZ] [--results FILE.json]
//!                 [--record FILE.mcap] [--rerun FILE.rrd|connect|URL]
//!                 [--params-file FILE]... [-p name=value]... [--ros-args ...]
//! ```

mod config;
mod convert;
mod report;
mod runner;
mod source;
mod taps;

use anyhow::{anyhow, Context as _, Result};
use clap::Parser;
use config::{declarations, names, SimConfig};
use report::{aggregate, table, RunReport};
use ros2_client::{NodeName, NodeOptions};
use runner::{Inbox, Runner, Topics};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use taps::Taps;
use zsel_msgs::ros::{self as zros, qos, split_ros_args, ParamValue, Params, TopicNames};
use zsel_msgs::{NavAction, NavStatus};
use zsel_record::bag::Shutdown;
use zsel_sim_bridge::env::{Env, EnvConfig};
use zsel_sim_bridge::goal::{GoalSampling, GoalSplit};
use zsel_sim_bridge::motion::ActuationNoise;
use zsel_sim_bridge::render::CameraConfig;
use zsel_sim_bridge::scene::SceneSplit;

/// The zsel simulator node (ROS 2 over DDS; ROS_DOMAIN_ID selects the domain).
#[derive(Parser, Debug)]
#[command(name = "zsel_sim_bridge", version, about)]
struct Cli {
    /// imagenav, objectnav, roomnav or viewnav (parameter `task`).
    #[arg(long)]
    task: Option<String>,
    /// Goal modality: image, label, sketch, audio, edgemap (default: the task's own).
    #[arg(long)]
    modality: Option<String>,
    /// Scene split: train, val or test.
    #[arg(long)]
    split: Option<String>,
    /// Number of episodes.
    #[arg(long)]
    episodes: Option<i64>,
    /// Seed of goal sampling and actuation noise.
    #[arg(long)]
    seed: Option<i64>,
    /// Step budget per episode (default: the task's).
    #[arg(long = "max-steps")]
    max_steps: Option<i64>,
    /// Episode dataset file instead of generated episodes.
    #[arg(long, value_name = "FILE")]
    dataset: Option<PathBuf>,
    /// lockstep (one action, one new frame) or realtime.
    #[arg(long)]
    mode: Option<String>,
    /// Camera rate in realtime mode, Hz.
    #[arg(long)]
    rate: Option<f64>,
    /// Write per-episode records and the aggregate table as JSON.
    #[arg(long, value_name = "FILE.json")]
    results: Option<PathBuf>,
    /// Record everything published and received to a rosbag2-compatible .mcap file.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Log frames, goals, the top-down map and episode metrics to rerun: an .rrd path,
    /// `connect` (viewer on the default port) or a rerun+http:// URL.
    #[arg(long, value_name = "FILE.rrd|connect")]
    rerun: Option<String>,
    /// ROS 2 parameter file(s), applied in order.
    #[arg(long = "params-file", value_name = "FILE")]
    params_files: Vec<PathBuf>,
    /// Parameter override `name=value` (YAML value).
    #[arg(short = 'p', long = "param", value_name = "NAME=VALUE")]
    params: Vec<String>,
    /// Node name.
    #[arg(long, default_value = "zsel_sim_bridge")]
    name: String,
    /// Node namespace.
    #[arg(long, default_value = "/")]
    namespace: String,
}

struct Setup {
    name: String,
    namespace: String,
    names: TopicNames,
    params: Params,
    results: Option<PathBuf>,
    record: Option<PathBuf>,
    rerun: Option<String>,
}

fn setup() -> Result<Setup> {
    let (own, ros) = split_ros_args(std::env::args())?;
    let cli = Cli::parse_from(own);
    let name = ros.node_name.clone().unwrap_or(cli.name);
    let namespace = ros.namespace.clone().unwrap_or(cli.namespace);
    let fqn = format!("{}/{}", namespace.trim_end_matches('/'), name);
    let mut params = Params::new(declarations());
    for file in cli.params_files.iter().chain(&ros.params_files) {
        if params.load_file(file, &fqn)? == 0 {
            eprintln!(
                "zsel_sim_bridge: {} has no entry for {fqn} (nor /**); nothing taken from it",
                file.display()
            );
        }
    }
    let s = |v: String| ParamValue::String(v);
    let flags: Vec<(&str, Option<ParamValue>)> = vec![
        (names::TASK, cli.task.map(s)),
        (names::MODALITY, cli.modality.map(s)),
        (names::SPLIT, cli.split.map(s)),
        (names::EPISODES, cli.episodes.map(ParamValue::Integer)),
        (names::SEED, cli.seed.map(ParamValue::Integer)),
        (names::MAX_STEPS, cli.max_steps.map(ParamValue::Integer)),
        (
            names::DATASET,
            cli.dataset
                .map(|p| ParamValue::String(p.display().to_string())),
        ),
        (names::MODE, cli.mode.map(s)),
        (names::RATE, cli.rate.map(ParamValue::Double)),
    ];
    for (name, value) in flags {
        if let Some(v) = value {
            params
                .set(name, v)
                .with_context(|| format!("--{}", name.replace('_', "-")))?;
        }
    }
    for p in &cli.params {
        let (k, v) = p
            .split_once('=')
            .with_context(|| format!("-p {p}: expected name=value"))?;
        params.set_override(k, v)?;
    }
    for (k, v) in &ros.params {
        params.set_override(k, v)?;
    }
    Ok(Setup {
        names: TopicNames::new(namespace.clone(), ros.remaps),
        name,
        namespace,
        params,
        results: cli.results,
        record: cli.record,
        rerun: cli.rerun,
    })
}

fn env_config(c: &SimConfig) -> EnvConfig {
    let train = matches!(
        &c.source,
        config::EpisodeSource::Generate {
            split: SceneSplit::Train,
            ..
        }
    );
    let defaults = EnvConfig::default();
    let mut motion = defaults.motion;
    if c.actuation_noise {
        motion.noise = Some(ActuationNoise::locobot());
    }
    EnvConfig {
        camera: CameraConfig {
            width: c.width,
            height: c.height,
            ..CameraConfig::default()
        },
        motion,
        modality: c.modality,
        sampling: GoalSampling::Fixed,
        goal_split: if train {
            GoalSplit::Train
        } else {
            GoalSplit::Test
        },
        ..defaults
    }
}

fn run(s: Setup) -> Result<bool> {
    let config = SimConfig::from_params(&s.params)?;
    let worlds = source::world_cache();
    let episodes = source::load_episodes(&config.source, &worlds)?;
    let env =
        Env::new(env_config(&config), worlds, config.seed).context("creating the environment")?;

    // Ctrl-C / SIGTERM finish the bag at once and raise the flag the episode loop polls.
    let signals = Shutdown::install().map_err(|e| anyhow!(e))?;
    let taps = Taps::open(
        s.names.clone(),
        s.record.as_deref(),
        s.rerun.as_deref(),
        &signals,
    )?;
    let shutdown = signals.flag();

    let domain = zros::domain_id_from_env()?;
    let context = zros::context_for_domain(domain)?;
    let node_name = NodeName::new(&s.namespace, &s.name).map_err(|e| {
        anyhow!(
            "bad node name {:?} in namespace {:?}: {e:?}",
            s.name,
            s.namespace
        )
    })?;
    let mut options = NodeOptions::new()
        .enable_rosout(true)
        .parameter_validator(s.params.validator());
    for (name, value) in s.params.to_ros() {
        options = options.declare_parameter(&name, value);
    }
    let mut node = context
        .new_node(node_name, options)
        .map_err(|e| anyhow!("creating the ROS 2 node: {e:?}"))?;
    let n = &s.names;
    let topics = Topics {
        camera: zros::publisher(&mut node, n, "camera/image_raw", &qos::sensor_data())?,
        pose: zros::publisher(&mut node, n, "pose", &qos::reliable())?,
        goal_image: zros::publisher(&mut node, n, "goal/image", &qos::goal())?,
        goal_sketch: zros::publisher(&mut node, n, "goal/sketch", &qos::goal())?,
        goal_edgemap: zros::publisher(&mut node, n, "goal/edgemap", &qos::goal())?,
        goal_label: zros::publisher(&mut node, n, "goal/label", &qos::goal())?,
        goal_audio: zros::publisher(&mut node, n, "goal/audio", &qos::goal())?,
        info: zros::publisher(&mut node, n, "episode/info", &qos::goal())?,
        result: zros::publisher(&mut node, n, "episode/result", &qos::reliable_depth(100))?,
    };
    let actions = zros::subscription::<NavAction>(&mut node, n, "action", &qos::reliable())?;
    let statuses = zros::subscription::<NavStatus>(&mut node, n, "status", &qos::reliable())?;
    let spinner = node
        .spinner()
        .map_err(|e| anyhow!("starting the ROS 2 spinner: {e:?}"))?;
    let spin_thread = std::thread::spawn(move || {
        if let Err(e) = smol::block_on(spinner.spin()) {
            eprintln!("zsel_sim_bridge: spinner stopped: {e:?}");
        }
    });
    eprintln!(
        "zsel_sim_bridge: {} on ROS_DOMAIN_ID {domain}: {} episodes, {:?}, {}x{} frames",
        node.fully_qualified_name(),
        episodes.len(),
        config.mode,
        config.width,
        config.height
    );

    let inbox = Inbox::new(actions.async_stream(), statuses.async_stream());
    let mut runner = Runner::new(env, &topics, inbox, &config, shutdown.clone(), taps);
    let mut records = Vec::new();
    let outcome: Result<()> = smol::block_on(async {
        let status = runner.wait_for_node().await?;
        eprintln!(
            "zsel_sim_bridge: navigation node answered (state {}, goal {})",
            status.state, status.goal_id
        );
        for (i, ep) in episodes.iter().enumerate() {
            if shutdown.load(Ordering::SeqCst) {
                break;
            }
            let mut ep = ep.clone();
            if let Some(cap) = config.max_steps {
                ep.max_steps = cap;
            }
            let record = runner.run_episode(i as u32, &ep).await?;
            println!("{}", record.line(episodes.len()));
            records.push(record);
        }
        Ok(())
    });
    // Bag and rerun log are complete before anything below can fail.
    runner.finish_taps();
    let rows = aggregate(&records);
    if !rows.is_empty() {
        println!("\n{}", table(&rows));
    }
    if let Some(path) = &s.results {
        let report = RunReport {
            episodes: &records,
            aggregate: rows,
        };
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, text)
            .with_context(|| format!("writing results {}", path.display()))?;
    }
    // Reliable messages written last (the final EpisodeResult) may still be awaiting their
    // acknowledgement; ros2-client exposes no wait for it, so linger briefly before leaving.
    std::thread::sleep(std::time::Duration::from_millis(500));
    drop(runner);
    drop(topics);
    drop(actions);
    drop(statuses);
    drop(node);
    let _ = spin_thread.join();
    outcome?;
    Ok(records.len() == episodes.len())
}

fn main() {
    match setup().and_then(run) {
        Ok(true) => {}
        Ok(false) => std::process::exit(130),
        Err(e) => {
            eprintln!("zsel_sim_bridge: error: {e:#}");
            std::process::exit(1);
        }
    }
}
