//! `--ros-args` as ROS 2 nodes take them (so `ros2 run`/launch files can start ours):
//! `--params-file FILE`, `-p name:=value`, `-r from:=to` including `__ns:=` and `__node:=`,
//! ending at `--` or at the end of the command line.

use anyhow::{bail, Result};
use std::path::PathBuf;

/// One `-r from:=to` topic remapping rule.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Remap {
    /// The name as the node's code says it (relative or absolute).
    pub from: String,
    /// What to use instead.
    pub to: String,
}

/// What the `--ros-args` sections of a command line said.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RosArgs {
    /// `--params-file` files, in order (later ones override earlier ones).
    pub params_files: Vec<PathBuf>,
    /// `-p name:=value` overrides, in order; values are YAML (`true`, `2.5`, `text`).
    pub params: Vec<(String, String)>,
    /// Topic remaps.
    pub remaps: Vec<Remap>,
    /// `-r __ns:=/ns`.
    pub namespace: Option<String>,
    /// `-r __node:=name` (or `__name:=`).
    pub node_name: Option<String>,
}

/// Splits `argv` into the program's own arguments and its `--ros-args` sections; a malformed
/// ROS argument is an error saying which and why.
pub fn split_ros_args(argv: impl IntoIterator<Item = String>) -> Result<(Vec<String>, RosArgs)> {
    let mut own = Vec::new();
    let mut ros = RosArgs::default();
    let mut it = argv.into_iter();
    while let Some(arg) = it.next() {
        if arg != "--ros-args" {
            own.push(arg);
            continue;
        }
        while let Some(arg) = it.next() {
            match arg.as_str() {
                "--" => break,
                "--ros-args" => {}
                "--params-file" => ros.params_files.push(PathBuf::from(value_of(&arg, it.next())?)),
                "-p" | "--param" => {
                    let v = value_of(&arg, it.next())?;
                    let (name, value) = assignment(&arg, &v)?;
                    ros.params.push((name, value));
                }
                "-r" | "--remap" => {
                    let v = value_of(&arg, it.next())?;
                    let (from, to) = assignment(&arg, &v)?;
                    // `node_name:from:=to` applies to one node of a multi-node process; ours
                    // hold one node, so the prefix only has to be well formed.
                    let from = match from.rsplit_once(':') {
                        Some((_, f)) => f.to_string(),
                        None => from,
                    };
                    match from.as_str() {
                        "__ns" => {
                            if !to.starts_with('/') {
                                bail!("-r __ns:={to}: a namespace must be absolute (start with /)");
                            }
                            ros.namespace = Some(to);
                        }
                        "__node" | "__name" => ros.node_name = Some(to),
                        _ => ros.remaps.push(Remap { from, to }),
                    }
                }
                "--log-level" | "--enable-rosout-logs" | "--disable-rosout-logs" | "--disable-stdout-logs"
                | "--disable-external-lib-logs" => {
                    if arg == "--log-level" {
                        value_of(&arg, it.next())?;
                    }
                }
                other => bail!(
                    "unknown ROS argument {other:?} (supported: --params-file FILE, -p name:=value, -r from:=to, \
                     -r __ns:=/ns, -r __node:=name, --log-level LEVEL)"
                ),
            }
        }
    }
    Ok((own, ros))
}

fn value_of(flag: &str, v: Option<String>) -> Result<String> {
    match v {
        Some(v) => Ok(v),
        None => bail!("ROS argument {flag} needs a value"),
    }
}

fn assignment(flag: &str, text: &str) -> Result<(String, String)> {
    match text.split_once(":=") {
        Some((name, value)) if !name.is_empty() => Ok((name.to_string(), value.to_string())),
        _ => bail!("ROS argument {flag} {text:?}: expected name:=value"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(str::to_string).collect()
    }

    #[test]
    fn splits_own_and_ros_arguments() {
        let (own, ros) = split_ros_args(args(
            "zsel_node --model m --ros-args --params-file p.yaml -p enabled:=false -r __ns:=/r1 \
             -r zsel_node:camera/image_raw:=/cam -r __node:=nav -- --verbose",
        ))
        .unwrap();
        assert_eq!(own, args("zsel_node --model m --verbose"));
        assert_eq!(ros.params_files, vec![PathBuf::from("p.yaml")]);
        assert_eq!(
            ros.params,
            vec![("enabled".to_string(), "false".to_string())]
        );
        assert_eq!(ros.namespace.as_deref(), Some("/r1"));
        assert_eq!(ros.node_name.as_deref(), Some("nav"));
        assert_eq!(
            ros.remaps,
            vec![Remap {
                from: "camera/image_raw".into(),
                to: "/cam".into()
            }]
        );
    }

    #[test]
    fn malformed_ros_arguments_are_errors() {
        for bad in [
            "x --ros-args -p enabled",
            "x --ros-args --params-file",
            "x --ros-args --frobnicate",
            "x --ros-args -r __ns:=rel",
        ] {
            assert!(split_ros_args(args(bad)).is_err(), "{bad}");
        }
    }
}
