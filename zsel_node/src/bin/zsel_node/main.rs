//! zsel_node: the plug & play semantic navigation node. Subscribes camera frames and goals
//! (image, label, sketch, audio, edgemap), publishes one NavAction per frame and NavStatus.
//!
//! ```text
//! zsel_node [--model DIR] [--params-file FILE]... [-p name=value]... [--record FILE.mcap]
//!           [--rerun FILE.rrd|connect|URL] [--name NAME] [--namespace /NS]
//!           [--ros-args --params-file FILE -p name:=value -r from:=to -r __ns:=/NS ...]
//! ```

use anyhow::{Context, Result};
use clap::Parser;
use std::path::PathBuf;
use zsel_msgs::ros::{split_ros_args, ParamValue};
use zsel_node::ros::config::names;
use zsel_node::ros::{run, NodeSetup};

/// The zsel navigation node (ROS 2 over DDS; ROS_DOMAIN_ID selects the domain).
#[derive(Parser, Debug)]
#[command(name = "zsel_node", version, about, after_help = PARAMS_HELP)]
struct Cli {
    /// Model directory (manifest.yaml + safetensors); overrides the model_dir parameter.
    #[arg(long, value_name = "DIR")]
    model: Option<PathBuf>,
    /// ROS 2 parameter file(s), applied in order (`/**:` and `zsel_node:` entries).
    #[arg(long = "params-file", value_name = "FILE")]
    params_files: Vec<PathBuf>,
    /// Parameter override `name=value` (value in YAML syntax), after the files.
    #[arg(short = 'p', long = "param", value_name = "NAME=VALUE")]
    params: Vec<String>,
    /// Record everything received and published to a rosbag2-compatible .mcap file.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Log frames, goals and policy outputs to rerun: an .rrd file, `connect`, or a viewer URL.
    #[arg(long, value_name = "TARGET")]
    rerun: Option<String>,
    /// Node name.
    #[arg(long, default_value = "zsel_node")]
    name: String,
    /// Node namespace (topics are relative, so it places them too).
    #[arg(long, default_value = "/")]
    namespace: String,
}

const PARAMS_HELP: &str = "Parameters (see params/zsel_node.yaml): model_dir, kernels, \
action_selection (run time), sample_seed, enabled (run time), camera_timeout, status_period, \
cmd_vel.enabled, cmd_vel.linear_speed, cmd_vel.angular_speed, cmd_vel.action_duration.";

fn setup() -> Result<NodeSetup> {
    let (own, ros) = split_ros_args(std::env::args())?;
    let cli = Cli::parse_from(own);
    let mut s = NodeSetup::new();
    s.name = ros.node_name.clone().unwrap_or(cli.name);
    s.namespace = ros.namespace.clone().unwrap_or(cli.namespace);
    s.remaps = ros.remaps.clone();
    s.record = cli.record;
    s.rerun = cli.rerun;
    let fqn = s.fully_qualified_name();
    for file in cli.params_files.iter().chain(&ros.params_files) {
        if s.params.load_file(file, &fqn)? == 0 {
            eprintln!(
                "zsel_node: {} has no entry for {fqn} (nor /**); nothing taken from it",
                file.display()
            );
        }
    }
    if let Some(dir) = cli.model {
        s.params.set(
            names::MODEL_DIR,
            ParamValue::String(dir.display().to_string()),
        )?;
    }
    for p in &cli.params {
        let (name, value) = p
            .split_once('=')
            .with_context(|| format!("-p {p}: expected name=value"))?;
        s.params.set_override(name, value)?;
    }
    for (name, value) in &ros.params {
        s.params.set_override(name, value)?;
    }
    Ok(s)
}

fn main() {
    zsel_kernels::prefer_rayon_threads();
    if let Err(e) = setup().and_then(run) {
        eprintln!("zsel_node: error: {e:#}");
        std::process::exit(1);
    }
}
