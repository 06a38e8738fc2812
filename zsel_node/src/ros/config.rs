//! The navigation node's parameters (`params/zsel_node.yaml`): their declarations, defaults
//! and checks, and the typed settings the node runs with.

use crate::agent::ActionSelection;
use crate::model_files::DEFAULT_MODEL_DIR;
use crate::nn::Kernels;
use anyhow::{bail, Result};
use std::path::PathBuf;
use std::time::Duration;
use zsel_kernels::Precision;
use zsel_msgs::ros::{ParamDecl, ParamValue, Params};

/// Parameter names (the keys of `params/zsel_node.yaml`).
pub mod names {
    /// Model directory (manifest.yaml + safetensors).
    pub const MODEL_DIR: &str = "model_dir";
    /// Encoder implementation: `stock` (candle) or `zsel` (our AVX-512 kernels).
    pub const KERNELS: &str = "kernels";
    /// Convolution precision of the `zsel` kernels at inference: `f32` or `bf16`.
    pub const KERNELS_PRECISION: &str = "kernels_precision";
    /// `greedy` or `sampled` (run time).
    pub const ACTION_SELECTION: &str = "action_selection";
    /// Seed of the sampler.
    pub const SAMPLE_SEED: &str = "sample_seed";
    /// Act on camera frames at all (run time).
    pub const ENABLED: &str = "enabled";
    /// Seconds without a camera frame before status ERROR (and zero cmd_vel).
    pub const CAMERA_TIMEOUT: &str = "camera_timeout";
    /// Seconds between periodic status messages.
    pub const STATUS_PERIOD: &str = "status_period";
    /// Publish geometry_msgs/Twist on `cmd_vel` for a real base.
    pub const CMD_VEL_ENABLED: &str = "cmd_vel.enabled";
    /// Forward speed while executing MOVE_FORWARD, m/s.
    pub const CMD_VEL_LINEAR_SPEED: &str = "cmd_vel.linear_speed";
    /// Turn rate while executing TURN_LEFT/TURN_RIGHT, rad/s.
    pub const CMD_VEL_ANGULAR_SPEED: &str = "cmd_vel.angular_speed";
    /// Seconds one action's velocity is held before the base is stopped.
    pub const CMD_VEL_ACTION_DURATION: &str = "cmd_vel.action_duration";
}

fn positive(v: &ParamValue) -> std::result::Result<(), String> {
    match v {
        ParamValue::Double(d) if *d > 0.0 && d.is_finite() => Ok(()),
        v => Err(format!("must be a positive number of seconds, got {v}")),
    }
}

fn non_negative(v: &ParamValue) -> std::result::Result<(), String> {
    match v {
        ParamValue::Double(d) if *d >= 0.0 && d.is_finite() => Ok(()),
        v => Err(format!("must be >= 0, got {v}")),
    }
}

fn selection_name(v: &ParamValue) -> std::result::Result<(), String> {
    match v {
        ParamValue::String(s) if s == "greedy" || s == "sampled" => Ok(()),
        v => Err(format!("must be \"greedy\" or \"sampled\", got {v}")),
    }
}

fn kernels_name(v: &ParamValue) -> std::result::Result<(), String> {
    match v {
        ParamValue::String(s) if parse_kernels(s).is_ok() => Ok(()),
        v => Err(format!("must be \"stock\" or \"zsel\", got {v}")),
    }
}

fn precision_name(v: &ParamValue) -> std::result::Result<(), String> {
    match v {
        ParamValue::String(s) if Precision::parse(s).is_ok() => Ok(()),
        v => Err(format!("must be \"f32\" or \"bf16\", got {v}")),
    }
}

/// Parses a kernels name.
pub fn parse_kernels(name: &str) -> Result<Kernels> {
    match name {
        "stock" => Ok(Kernels::Stock),
        "zsel" => Ok(Kernels::Zsel),
        other => bail!("unknown kernels {other:?} (stock or zsel)"),
    }
}

/// Every parameter of the navigation node with its default.
pub fn declarations() -> Vec<ParamDecl> {
    use names::*;
    vec![
        ParamDecl::fixed(
            MODEL_DIR,
            ParamValue::String(DEFAULT_MODEL_DIR.into()),
            "model directory",
        ),
        ParamDecl::fixed(
            KERNELS,
            ParamValue::String("stock".into()),
            "encoder kernels: stock or zsel",
        )
        .checked(kernels_name),
        ParamDecl::fixed(
            KERNELS_PRECISION,
            ParamValue::String("f32".into()),
            "zsel kernels' convolution precision: f32 or bf16 (AVX512-BF16, else f32)",
        )
        .checked(precision_name),
        ParamDecl::runtime(
            ACTION_SELECTION,
            ParamValue::String("greedy".into()),
            "greedy or sampled",
        )
        .checked(selection_name),
        ParamDecl::fixed(
            SAMPLE_SEED,
            ParamValue::Integer(0),
            "seed of sampled action selection",
        ),
        ParamDecl::runtime(ENABLED, ParamValue::Bool(true), "act on camera frames"),
        ParamDecl::fixed(
            CAMERA_TIMEOUT,
            ParamValue::Double(2.0),
            "seconds without a frame before ERROR",
        )
        .checked(positive),
        ParamDecl::fixed(
            STATUS_PERIOD,
            ParamValue::Double(1.0),
            "seconds between periodic status messages",
        )
        .checked(positive),
        ParamDecl::fixed(
            CMD_VEL_ENABLED,
            ParamValue::Bool(false),
            "publish geometry_msgs/Twist on cmd_vel",
        ),
        ParamDecl::fixed(
            CMD_VEL_LINEAR_SPEED,
            ParamValue::Double(0.25),
            "m/s during MOVE_FORWARD",
        )
        .checked(non_negative),
        ParamDecl::fixed(
            CMD_VEL_ANGULAR_SPEED,
            ParamValue::Double(std::f64::consts::FRAC_PI_6),
            "rad/s during turns",
        )
        .checked(non_negative),
        ParamDecl::fixed(
            CMD_VEL_ACTION_DURATION,
            ParamValue::Double(1.0),
            "seconds each action's velocity is held",
        )
        .checked(positive),
    ]
}

/// The velocity commands of a real base.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CmdVelConfig {
    /// m/s during MOVE_FORWARD.
    pub linear_speed: f64,
    /// rad/s during turns.
    pub angular_speed: f64,
    /// How long each action's velocity is held.
    pub action_duration: Duration,
}

/// The navigation node's typed settings.
#[derive(Clone, Debug, PartialEq)]
pub struct NavConfig {
    /// Model directory.
    pub model_dir: PathBuf,
    /// Encoder kernels.
    pub kernels: Kernels,
    /// Convolution precision of the zsel kernels.
    pub precision: Precision,
    /// Initial action selection.
    pub selection: ActionSelection,
    /// Initially enabled.
    pub enabled: bool,
    /// Silence before ERROR.
    pub camera_timeout: Duration,
    /// Periodic status interval.
    pub status_period: Duration,
    /// `Some` when cmd_vel is published.
    pub cmd_vel: Option<CmdVelConfig>,
}

/// The selection a parameter value names.
pub fn selection(name: &str, seed: u64) -> ActionSelection {
    if name == "sampled" {
        ActionSelection::Sample { seed }
    } else {
        ActionSelection::Greedy
    }
}

impl NavConfig {
    /// Settings from checked parameters.
    pub fn from_params(p: &Params) -> Result<NavConfig> {
        use names::*;
        Ok(NavConfig {
            model_dir: PathBuf::from(p.string(MODEL_DIR)),
            kernels: parse_kernels(p.string(KERNELS))?,
            precision: Precision::parse(p.string(KERNELS_PRECISION))?,
            selection: selection(p.string(ACTION_SELECTION), p.integer(SAMPLE_SEED) as u64),
            enabled: p.bool(ENABLED),
            camera_timeout: Duration::from_secs_f64(p.double(CAMERA_TIMEOUT)),
            status_period: Duration::from_secs_f64(p.double(STATUS_PERIOD)),
            cmd_vel: p.bool(CMD_VEL_ENABLED).then(|| CmdVelConfig {
                linear_speed: p.double(CMD_VEL_LINEAR_SPEED),
                angular_speed: p.double(CMD_VEL_ANGULAR_SPEED),
                action_duration: Duration::from_secs_f64(p.double(CMD_VEL_ACTION_DURATION)),
            }),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_parameter_file_loads_and_names_every_key() -> Result<()> {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../params/zsel_node.yaml");
        let mut p = Params::new(declarations());
        assert!(p.load_file(std::path::Path::new(path), "/zsel_node")? >= 1);
        let c = NavConfig::from_params(&p)?;
        assert_eq!(c.selection, ActionSelection::Sample { seed: 0 });
        let text = std::fs::read_to_string(path)?;
        for d in declarations() {
            let leaf = d.name.rsplit('.').next().unwrap();
            assert!(
                text.contains(&format!("{leaf}:")),
                "params/zsel_node.yaml documents {}",
                d.name
            );
        }
        Ok(())
    }

    #[test]
    fn defaults_are_consistent() -> Result<()> {
        let c = NavConfig::from_params(&Params::new(declarations()))?;
        assert!(c.cmd_vel.is_none());
        assert!(c.enabled);
        assert_eq!(c.model_dir, PathBuf::from(DEFAULT_MODEL_DIR));
        assert_eq!(c.precision, Precision::F32);
        Ok(())
    }

    #[test]
    fn kernels_precision_accepts_f32_and_bf16_only() {
        let decl = declarations()
            .into_iter()
            .find(|d| d.name == names::KERNELS_PRECISION)
            .unwrap();
        let check = |s: &str| precision_name(&ParamValue::String(s.into()));
        assert!(check("f32").is_ok() && check("bf16").is_ok());
        assert!(check("fp8").unwrap_err().contains("bf16"));
        assert_eq!(decl.default, ParamValue::String("f32".into()));
    }
}
