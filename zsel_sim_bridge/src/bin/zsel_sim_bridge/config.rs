//! The simulator node's parameters (`params/zsel_sim_bridge.yaml`) and typed settings.

use anyhow::{bail, Result};
use std::path::PathBuf;
use std::time::Duration;
use zsel_msgs::ros::{ParamDecl, ParamValue, Params};
use zsel_msgs::GoalModality;
use zsel_sim_bridge::scene::SceneSplit;
use zsel_sim_bridge::task::TaskKind;

/// Parameter names (keys of `params/zsel_sim_bridge.yaml`).
pub mod names {
    pub const TASK: &str = "task";
    pub const MODALITY: &str = "modality";
    pub const SPLIT: &str = "split";
    pub const EPISODES: &str = "episodes";
    pub const FIRST_EPISODE: &str = "first_episode";
    pub const MAX_STEPS: &str = "max_steps";
    pub const DATASET: &str = "dataset";
    pub const SEED: &str = "seed";
    pub const MODE: &str = "mode";
    pub const RATE: &str = "rate";
    pub const WIDTH: &str = "width";
    pub const HEIGHT: &str = "height";
    pub const FRAME_ID: &str = "frame_id";
    pub const ACTUATION_NOISE: &str = "actuation_noise";
    pub const NODE_TIMEOUT: &str = "node_timeout";
    pub const GOAL_TIMEOUT: &str = "goal_timeout";
    pub const ACTION_TIMEOUT: &str = "action_timeout";
    pub const RESEND_TIMEOUT: &str = "resend_timeout";
}

fn positive(v: &ParamValue) -> std::result::Result<(), String> {
    match v {
        ParamValue::Double(d) if *d > 0.0 && d.is_finite() => Ok(()),
        ParamValue::Integer(i) if *i > 0 => Ok(()),
        v => Err(format!("must be positive, got {v}")),
    }
}

fn non_negative_int(v: &ParamValue) -> std::result::Result<(), String> {
    match v {
        ParamValue::Integer(i) if *i >= 0 => Ok(()),
        v => Err(format!("must be >= 0, got {v}")),
    }
}

fn task_name(v: &ParamValue) -> std::result::Result<(), String> {
    match v {
        ParamValue::String(s) => TaskKind::parse(s).map(|_| ()),
        v => Err(format!("must be a task name, got {v}")),
    }
}

fn modality_name(v: &ParamValue) -> std::result::Result<(), String> {
    match v {
        ParamValue::String(s) if s.is_empty() => Ok(()),
        ParamValue::String(s) => GoalModality::parse(s)
            .map(|_| ())
            .map_err(|e| e.to_string()),
        v => Err(format!("must be a modality name, got {v}")),
    }
}

fn split_name(v: &ParamValue) -> std::result::Result<(), String> {
    match v {
        ParamValue::String(s) => SceneSplit::parse(s).map(|_| ()),
        v => Err(format!("must be train, val or test, got {v}")),
    }
}

fn mode_name(v: &ParamValue) -> std::result::Result<(), String> {
    match v {
        ParamValue::String(s) if s == "lockstep" || s == "realtime" => Ok(()),
        v => Err(format!("must be \"lockstep\" or \"realtime\", got {v}")),
    }
}

/// Every parameter of the simulator node.
pub fn declarations() -> Vec<ParamDecl> {
    use names::*;
    let s = |v: &str| ParamValue::String(v.into());
    vec![
        ParamDecl::fixed(
            TASK,
            s("objectnav"),
            "imagenav, objectnav, roomnav or viewnav",
        )
        .checked(task_name),
        ParamDecl::fixed(MODALITY, s(""), "goal modality; empty = the task's default")
            .checked(modality_name),
        ParamDecl::fixed(SPLIT, s("val"), "scene split episodes are generated from")
            .checked(split_name),
        ParamDecl::fixed(EPISODES, ParamValue::Integer(10), "episodes to run").checked(positive),
        ParamDecl::fixed(
            FIRST_EPISODE,
            ParamValue::Integer(0),
            "index of the first generated episode",
        )
        .checked(non_negative_int),
        ParamDecl::fixed(
            MAX_STEPS,
            ParamValue::Integer(0),
            "step budget per episode; 0 = the task's (500 or 1000)",
        )
        .checked(non_negative_int),
        ParamDecl::fixed(
            DATASET,
            s(""),
            "episode dataset file (.json/.json.gz); replaces task/split generation",
        ),
        ParamDecl::fixed(
            SEED,
            ParamValue::Integer(0),
            "seed of goal sampling and actuation noise",
        ),
        ParamDecl::fixed(
            MODE,
            s("lockstep"),
            "lockstep (one action, one new frame) or realtime",
        )
        .checked(mode_name),
        ParamDecl::fixed(
            RATE,
            ParamValue::Double(10.0),
            "camera rate in realtime mode, Hz",
        )
        .checked(positive),
        ParamDecl::fixed(WIDTH, ParamValue::Integer(128), "camera width, pixels").checked(positive),
        ParamDecl::fixed(HEIGHT, ParamValue::Integer(128), "camera height, pixels")
            .checked(positive),
        ParamDecl::fixed(FRAME_ID, s("camera"), "frame_id of camera headers"),
        ParamDecl::fixed(
            ACTUATION_NOISE,
            ParamValue::Bool(false),
            "LoCoBot-like actuation noise",
        ),
        ParamDecl::fixed(
            NODE_TIMEOUT,
            ParamValue::Double(60.0),
            "seconds to wait for the navigation node's status",
        )
        .checked(positive),
        ParamDecl::fixed(
            GOAL_TIMEOUT,
            ParamValue::Double(30.0),
            "seconds to wait for a goal to be accepted",
        )
        .checked(positive),
        ParamDecl::fixed(
            ACTION_TIMEOUT,
            ParamValue::Double(30.0),
            "seconds without an action before an episode is aborted",
        )
        .checked(positive),
        ParamDecl::fixed(
            RESEND_TIMEOUT,
            ParamValue::Double(2.0),
            "lockstep: seconds before an unanswered frame is resent",
        )
        .checked(positive),
    ]
}

/// How frames and actions are paced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// One action → one new frame (the simulator waits for the agent).
    Lockstep,
    /// Frames at a fixed rate; actions are executed as they arrive.
    Realtime {
        /// Frames per second.
        rate: f64,
    },
}

/// Where episodes come from.
#[derive(Clone, Debug, PartialEq)]
pub enum EpisodeSource {
    /// Generated deterministically: task, split, indices first..first+count.
    Generate {
        task: TaskKind,
        split: SceneSplit,
        first: usize,
        count: usize,
    },
    /// Read from a dataset file (the first `count` episodes).
    File { path: PathBuf, count: usize },
}

/// The simulator node's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    pub source: EpisodeSource,
    pub modality: Option<GoalModality>,
    /// Step budget override (`None`: each episode's own).
    pub max_steps: Option<u32>,
    pub seed: u64,
    pub mode: Mode,
    pub width: usize,
    pub height: usize,
    pub frame_id: String,
    pub actuation_noise: bool,
    pub node_timeout: Duration,
    pub goal_timeout: Duration,
    pub action_timeout: Duration,
    pub resend_timeout: Duration,
}

impl SimConfig {
    /// Settings from checked parameters.
    pub fn from_params(p: &Params) -> Result<SimConfig> {
        use names::*;
        let secs = |n| Duration::from_secs_f64(p.double(n));
        let count = p.integer(EPISODES) as usize;
        let source = match p.string(DATASET) {
            "" => EpisodeSource::Generate {
                task: TaskKind::parse(p.string(TASK)).map_err(anyhow::Error::msg)?,
                split: SceneSplit::parse(p.string(SPLIT)).map_err(anyhow::Error::msg)?,
                first: p.integer(FIRST_EPISODE) as usize,
                count,
            },
            path => EpisodeSource::File {
                path: PathBuf::from(path),
                count,
            },
        };
        let modality = match p.string(MODALITY) {
            "" => None,
            m => Some(GoalModality::parse(m)?),
        };
        let mode = match p.string(MODE) {
            "realtime" => Mode::Realtime {
                rate: p.double(RATE),
            },
            "lockstep" => Mode::Lockstep,
            other => bail!("mode {other:?}"),
        };
        Ok(SimConfig {
            source,
            modality,
            max_steps: match p.integer(MAX_STEPS) {
                0 => None,
                n => Some(n as u32),
            },
            seed: p.integer(SEED) as u64,
            mode,
            width: p.integer(WIDTH) as usize,
            height: p.integer(HEIGHT) as usize,
            frame_id: p.string(FRAME_ID).to_string(),
            actuation_noise: p.bool(ACTUATION_NOISE),
            node_timeout: secs(NODE_TIMEOUT),
            goal_timeout: secs(GOAL_TIMEOUT),
            action_timeout: secs(ACTION_TIMEOUT),
            resend_timeout: secs(RESEND_TIMEOUT),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_parameter_file_loads_and_documents_every_key() -> Result<()> {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../params/zsel_sim_bridge.yaml"
        );
        let mut p = Params::new(declarations());
        assert!(p.load_file(std::path::Path::new(path), "/zsel_sim_bridge")? >= 1);
        let c = SimConfig::from_params(&p)?;
        assert_eq!(c.mode, Mode::Lockstep);
        assert!(matches!(
            c.source,
            EpisodeSource::Generate {
                task: TaskKind::ObjectNav,
                count: 10,
                ..
            }
        ));
        let text = std::fs::read_to_string(path)?;
        for d in declarations() {
            assert!(
                text.contains(&format!("{}:", d.name)),
                "params/zsel_sim_bridge.yaml documents {}",
                d.name
            );
        }
        Ok(())
    }

    #[test]
    fn bad_values_name_the_key() {
        let mut p = Params::new(declarations());
        let e = p
            .load_str(
                "/**:\n  ros__parameters:\n    task: flynav\n",
                "x.yaml",
                "/zsel_sim_bridge",
            )
            .unwrap_err();
        assert!(e.to_string().contains("\"task\""), "{e}");
        let e = p
            .load_str(
                "/**:\n  ros__parameters:\n    mode: fast\n",
                "x.yaml",
                "/zsel_sim_bridge",
            )
            .unwrap_err();
        assert!(e.to_string().contains("lockstep"), "{e}");
        let e = p
            .load_str(
                "/**:\n  ros__parameters:\n    modality: smell\n",
                "x.yaml",
                "/zsel_sim_bridge",
            )
            .unwrap_err();
        assert!(e.to_string().contains("smell"), "{e}");
    }
}
