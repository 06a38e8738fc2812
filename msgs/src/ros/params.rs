//! ROS 2 parameters without rcl: declarations with types and defaults, parameter files in
//! ROS 2's form (`node: ros__parameters: ...`, `/**` and `*` wildcards, nested namespaces,
//! nested keys as dotted names), `-p name:=value` overrides, and the bridge to ros2-client's
//! parameter services (`ros2 param get/set`), where only run-time parameters may change.

use anyhow::{anyhow, bail, Context as _, Result};
use ros2_client::ParameterValue;
use serde_yaml::Value;
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::sync::Arc;

/// The type of a parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamKind {
    Bool,
    Integer,
    Double,
    String,
}

impl fmt::Display for ParamKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ParamKind::Bool => "bool",
            ParamKind::Integer => "integer",
            ParamKind::Double => "double",
            ParamKind::String => "string",
        })
    }
}

/// A parameter value (the scalar ROS 2 parameter types).
#[derive(Clone, Debug, PartialEq)]
pub enum ParamValue {
    Bool(bool),
    Integer(i64),
    Double(f64),
    String(String),
}

impl ParamValue {
    /// Its type.
    pub fn kind(&self) -> ParamKind {
        match self {
            ParamValue::Bool(_) => ParamKind::Bool,
            ParamValue::Integer(_) => ParamKind::Integer,
            ParamValue::Double(_) => ParamKind::Double,
            ParamValue::String(_) => ParamKind::String,
        }
    }

    /// ros2-client's form.
    pub fn to_ros(&self) -> ParameterValue {
        match self {
            ParamValue::Bool(b) => ParameterValue::Boolean(*b),
            ParamValue::Integer(i) => ParameterValue::Integer(*i),
            ParamValue::Double(d) => ParameterValue::Double(*d),
            ParamValue::String(s) => ParameterValue::String(s.clone()),
        }
    }

    /// A ros2-client value read as `kind` (an integer is accepted for a double).
    pub fn from_ros(kind: ParamKind, v: &ParameterValue) -> Option<ParamValue> {
        Some(match (kind, v) {
            (ParamKind::Bool, ParameterValue::Boolean(b)) => ParamValue::Bool(*b),
            (ParamKind::Integer, ParameterValue::Integer(i)) => ParamValue::Integer(*i),
            (ParamKind::Double, ParameterValue::Double(d)) => ParamValue::Double(*d),
            (ParamKind::Double, ParameterValue::Integer(i)) => ParamValue::Double(*i as f64),
            (ParamKind::String, ParameterValue::String(s)) => ParamValue::String(s.clone()),
            _ => return None,
        })
    }

    /// A YAML value read as `kind`; the error says what was found instead.
    fn from_yaml(kind: ParamKind, v: &Value) -> std::result::Result<ParamValue, String> {
        let got = || match v {
            Value::Null => "nothing (null)".to_string(),
            Value::Bool(b) => format!("bool {b}"),
            Value::Number(n) => format!("number {n}"),
            Value::String(s) => format!("string {s:?}"),
            Value::Sequence(_) => "a list".to_string(),
            Value::Mapping(_) => "a mapping".to_string(),
            Value::Tagged(t) => format!("tagged value {}", t.tag),
        };
        match (kind, v) {
            (ParamKind::Bool, Value::Bool(b)) => Ok(ParamValue::Bool(*b)),
            (ParamKind::Integer, Value::Number(n)) if n.is_i64() => {
                Ok(ParamValue::Integer(n.as_i64().unwrap()))
            }
            (ParamKind::Double, Value::Number(n)) => {
                Ok(ParamValue::Double(n.as_f64().unwrap_or(f64::NAN)))
            }
            (ParamKind::String, Value::String(s)) => Ok(ParamValue::String(s.clone())),
            _ => Err(format!("expected {}, got {}", article(kind), got())),
        }
    }
}

fn article(kind: ParamKind) -> String {
    match kind {
        ParamKind::Integer => "an integer".into(),
        k => format!("a {k}"),
    }
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamValue::Bool(b) => write!(f, "{b}"),
            ParamValue::Integer(i) => write!(f, "{i}"),
            ParamValue::Double(d) => write!(f, "{d}"),
            ParamValue::String(s) => write!(f, "{s:?}"),
        }
    }
}

/// ros2-client's parameter validator: accepts or refuses (with a reason) a value for a name.
pub type ParamValidator =
    dyn Fn(&str, &ParameterValue) -> std::result::Result<(), String> + Send + Sync;

/// A value check beyond the type (a range, a set of names); the error says what is allowed.
pub type ParamCheck = fn(&ParamValue) -> std::result::Result<(), String>;

/// One declared parameter.
#[derive(Clone, Debug)]
pub struct ParamDecl {
    /// Dotted name (`cmd_vel.enabled`).
    pub name: &'static str,
    /// Value when no file or override sets it; also fixes the type.
    pub default: ParamValue,
    /// May change at run time through `ros2 param set`.
    pub runtime: bool,
    /// What it does, for `--help`-like listings.
    pub description: &'static str,
    /// Extra validation.
    pub check: Option<ParamCheck>,
}

impl ParamDecl {
    /// A parameter fixed at start.
    pub fn fixed(name: &'static str, default: ParamValue, description: &'static str) -> ParamDecl {
        ParamDecl {
            name,
            default,
            runtime: false,
            description,
            check: None,
        }
    }

    /// A parameter `ros2 param set` may change while the node runs.
    pub fn runtime(
        name: &'static str,
        default: ParamValue,
        description: &'static str,
    ) -> ParamDecl {
        ParamDecl {
            name,
            default,
            runtime: true,
            description,
            check: None,
        }
    }

    /// With a value check.
    pub fn checked(mut self, check: ParamCheck) -> ParamDecl {
        self.check = Some(check);
        self
    }

    fn kind(&self) -> ParamKind {
        self.default.kind()
    }
}

/// ROS 2's built-in parameter, accepted in files although nodes rarely use it.
const USE_SIM_TIME: &str = "use_sim_time";

/// A node's parameter values, all declared and type-checked.
#[derive(Clone, Debug)]
pub struct Params {
    decls: Arc<Vec<ParamDecl>>,
    values: BTreeMap<String, ParamValue>,
}

impl Params {
    /// Every declared parameter at its default.
    pub fn new(mut decls: Vec<ParamDecl>) -> Params {
        if !decls.iter().any(|d| d.name == USE_SIM_TIME) {
            decls.push(ParamDecl::fixed(
                USE_SIM_TIME,
                ParamValue::Bool(false),
                "ROS 2's simulated-time switch",
            ));
        }
        let values = decls
            .iter()
            .map(|d| (d.name.to_string(), d.default.clone()))
            .collect();
        Params {
            decls: Arc::new(decls),
            values,
        }
    }

    /// The declarations.
    pub fn decls(&self) -> &[ParamDecl] {
        &self.decls
    }

    fn decl(&self, name: &str) -> Option<&ParamDecl> {
        self.decls.iter().find(|d| d.name == name)
    }

    fn known(&self) -> String {
        self.decls
            .iter()
            .map(|d| d.name)
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Applies the entries of parameter file `path` that match node `node_fqn` (`/ns/name`),
    /// in file order; returns how many entries matched. Errors name the file and the key.
    pub fn load_file(&mut self, path: &Path, node_fqn: &str) -> Result<usize> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading parameter file {}", path.display()))?;
        self.load_str(&text, &path.display().to_string(), node_fqn)
    }

    /// [`Params::load_file`] on text; `source` names it in errors.
    pub fn load_str(&mut self, text: &str, source: &str, node_fqn: &str) -> Result<usize> {
        let doc: Value =
            serde_yaml::from_str(text).map_err(|e| anyhow!("{source}: invalid YAML: {e}"))?;
        let entries = match doc {
            Value::Null => return Ok(0),
            Value::Mapping(m) => m,
            _ => bail!(
                "{source}: a parameter file must be a mapping of node names to `ros__parameters:`"
            ),
        };
        let mut found = Vec::new();
        collect_entries(&entries, String::new(), source, &mut found)?;
        let mut matched = 0;
        for (pattern, params) in found {
            if !node_matches(&pattern, node_fqn) {
                continue;
            }
            matched += 1;
            let mut flat = Vec::new();
            flatten(params, String::new(), &mut flat, source, &pattern)?;
            for (key, value) in flat {
                let Some(decl) = self.decl(&key).cloned() else {
                    bail!(
                        "{source}: {pattern}: unknown parameter {key:?} (known: {})",
                        self.known()
                    );
                };
                let v = ParamValue::from_yaml(decl.kind(), value)
                    .map_err(|e| anyhow!("{source}: {pattern}: parameter {key:?}: {e}"))?;
                self.set_checked(&decl, v)
                    .map_err(|e| anyhow!("{source}: {pattern}: parameter {key:?}: {e}"))?;
            }
        }
        Ok(matched)
    }

    /// Applies `-p name:=value` (value in YAML syntax).
    pub fn set_override(&mut self, name: &str, value_text: &str) -> Result<()> {
        let Some(decl) = self.decl(name).cloned() else {
            bail!(
                "-p {name}:={value_text}: unknown parameter {name:?} (known: {})",
                self.known()
            );
        };
        let value: Value = serde_yaml::from_str(value_text)
            .map_err(|e| anyhow!("-p {name}:={value_text}: not a YAML value: {e}"))?;
        let v = ParamValue::from_yaml(decl.kind(), &value)
            .map_err(|e| anyhow!("-p {name}:={value_text}: {e}"))?;
        self.set_checked(&decl, v)
            .map_err(|e| anyhow!("-p {name}:={value_text}: {e}"))
    }

    /// Sets a declared parameter (type and check enforced).
    pub fn set(&mut self, name: &str, value: ParamValue) -> Result<()> {
        let Some(decl) = self.decl(name).cloned() else {
            bail!("unknown parameter {name:?} (known: {})", self.known());
        };
        self.set_checked(&decl, value)
            .map_err(|e| anyhow!("parameter {name:?}: {e}"))
    }

    fn set_checked(
        &mut self,
        decl: &ParamDecl,
        value: ParamValue,
    ) -> std::result::Result<(), String> {
        let value = match (decl.kind(), value) {
            (ParamKind::Double, ParamValue::Integer(i)) => ParamValue::Double(i as f64),
            (_, v) => v,
        };
        if value.kind() != decl.kind() {
            return Err(format!("expected {}, got {value}", article(decl.kind())));
        }
        if let Some(check) = decl.check {
            check(&value)?;
        }
        self.values.insert(decl.name.to_string(), value);
        Ok(())
    }

    /// A parameter's value. Names are the program's own constants, so an undeclared one is a
    /// bug in the program, reported as such.
    pub fn get(&self, name: &str) -> &ParamValue {
        self.values
            .get(name)
            .unwrap_or_else(|| panic!("parameter {name:?} is not declared"))
    }

    /// A bool parameter.
    pub fn bool(&self, name: &str) -> bool {
        match self.get(name) {
            ParamValue::Bool(b) => *b,
            v => panic!("parameter {name:?} is {v}, not a bool"),
        }
    }

    /// An integer parameter.
    pub fn integer(&self, name: &str) -> i64 {
        match self.get(name) {
            ParamValue::Integer(i) => *i,
            v => panic!("parameter {name:?} is {v}, not an integer"),
        }
    }

    /// A double parameter.
    pub fn double(&self, name: &str) -> f64 {
        match self.get(name) {
            ParamValue::Double(d) => *d,
            v => panic!("parameter {name:?} is {v}, not a double"),
        }
    }

    /// A string parameter.
    pub fn string(&self, name: &str) -> &str {
        match self.get(name) {
            ParamValue::String(s) => s,
            v => panic!("parameter {name:?} is {v}, not a string"),
        }
    }

    /// Every value, for declaring them on a ros2-client node.
    pub fn to_ros(&self) -> Vec<(String, ParameterValue)> {
        self.values
            .iter()
            .map(|(k, v)| (k.clone(), v.to_ros()))
            .collect()
    }

    /// Reads a run-time parameter's current value from ros2-client's store (after a
    /// `ros2 param set`), falling back to this set's value.
    pub fn current(&self, name: &str, live: Option<ParameterValue>) -> ParamValue {
        let kind = self.get(name).kind();
        live.and_then(|v| ParamValue::from_ros(kind, &v))
            .unwrap_or_else(|| self.get(name).clone())
    }

    /// The validator for ros2-client's parameter services: declared names only, declared
    /// types only, value checks, and no change to a parameter that is fixed at start.
    pub fn validator(&self) -> Box<ParamValidator> {
        let decls = Arc::clone(&self.decls);
        let initial = self.values.clone();
        Box::new(move |name, value| {
            let Some(decl) = decls.iter().find(|d| d.name == name) else {
                return Err(format!("parameter {name:?} is not declared"));
            };
            let Some(v) = ParamValue::from_ros(decl.kind(), value) else {
                return Err(format!(
                    "parameter {name:?} is {}, got {value:?}",
                    article(decl.kind())
                ));
            };
            if !decl.runtime && initial.get(name) != Some(&v) {
                return Err(format!(
                    "parameter {name:?} is fixed at start (set it in the parameter file or with -p); \
                     only run-time parameters may change"
                ));
            }
            match decl.check {
                Some(check) => check(&v),
                None => Ok(()),
            }
        })
    }
}

/// Walks nested mappings down to each `ros__parameters:`; the path of keys above it is the
/// node name pattern (`/**`, `/ns/node`, or `ns:` → `node:` nested).
fn collect_entries<'a>(
    map: &'a serde_yaml::Mapping,
    prefix: String,
    source: &str,
    out: &mut Vec<(String, &'a serde_yaml::Mapping)>,
) -> Result<()> {
    for (k, v) in map {
        let Some(key) = k.as_str() else {
            bail!("{source}: node name {k:?} must be a string");
        };
        if key == "ros__parameters" {
            let pattern = if prefix.is_empty() {
                "/".to_string()
            } else {
                prefix.clone()
            };
            if map.len() > 1 {
                let others: Vec<_> = map
                    .keys()
                    .filter_map(|k| k.as_str())
                    .filter(|k| *k != "ros__parameters")
                    .collect();
                bail!("{source}: {pattern}: unexpected key(s) {others:?} beside ros__parameters");
            }
            match v {
                Value::Mapping(m) => out.push((pattern, m)),
                Value::Null => {}
                _ => bail!("{source}: {pattern}: ros__parameters must be a mapping of parameter names to values"),
            }
            continue;
        }
        let path = format!("{}/{}", prefix, key.trim_matches('/'));
        match v {
            Value::Mapping(m) => collect_entries(m, path, source, out)?,
            _ => bail!("{source}: {path}: expected `ros__parameters:` under the node name"),
        }
    }
    Ok(())
}

fn flatten<'a>(
    map: &'a serde_yaml::Mapping,
    prefix: String,
    out: &mut Vec<(String, &'a Value)>,
    source: &str,
    pattern: &str,
) -> Result<()> {
    for (k, v) in map {
        let Some(key) = k.as_str() else {
            bail!("{source}: {pattern}: parameter name {k:?} must be a string");
        };
        let name = if prefix.is_empty() {
            key.to_string()
        } else {
            format!("{prefix}.{key}")
        };
        match v {
            Value::Mapping(m) => flatten(m, name, out, source, pattern)?,
            _ => out.push((name, v)),
        }
    }
    Ok(())
}

/// Whether a parameter-file node pattern names `node_fqn`: segments match literally, `*`
/// matches one segment, `**` any number (rcl's rules).
pub fn node_matches(pattern: &str, node_fqn: &str) -> bool {
    let pat: Vec<&str> = pattern.split('/').filter(|s| !s.is_empty()).collect();
    let name: Vec<&str> = node_fqn.split('/').filter(|s| !s.is_empty()).collect();
    fn go(p: &[&str], n: &[&str]) -> bool {
        match p.split_first() {
            None => n.is_empty(),
            Some((&"**", rest)) => (0..=n.len()).any(|i| go(rest, &n[i..])),
            Some((seg, rest)) => match n.split_first() {
                Some((first, nrest)) => (*seg == "*" || seg == first) && go(rest, nrest),
                None => false,
            },
        }
    }
    go(&pat, &name)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decls() -> Vec<ParamDecl> {
        vec![
            ParamDecl::runtime("enabled", ParamValue::Bool(true), "act on frames"),
            ParamDecl::runtime(
                "action_selection",
                ParamValue::String("greedy".into()),
                "greedy or sampled",
            )
            .checked(|v| match v {
                ParamValue::String(s) if s == "greedy" || s == "sampled" => Ok(()),
                v => Err(format!("must be \"greedy\" or \"sampled\", got {v}")),
            }),
            ParamDecl::fixed("camera_timeout", ParamValue::Double(1.0), "seconds"),
            ParamDecl::fixed("seed", ParamValue::Integer(0), "sampler seed"),
            ParamDecl::fixed(
                "cmd_vel.enabled",
                ParamValue::Bool(false),
                "publish cmd_vel",
            ),
        ]
    }

    #[test]
    fn node_patterns_follow_rcl() {
        assert!(node_matches("/**", "/zsel_node"));
        assert!(node_matches("/**", "/a/b/zsel_node"));
        assert!(node_matches("/zsel_node", "/zsel_node"));
        assert!(node_matches("zsel_node", "/zsel_node"));
        assert!(!node_matches("/zsel_node", "/r1/zsel_node"));
        assert!(node_matches("/**/zsel_node", "/r1/zsel_node"));
        assert!(node_matches("/*/zsel_node", "/r1/zsel_node"));
        assert!(!node_matches("/*/zsel_node", "/zsel_node"));
        assert!(!node_matches("/other", "/zsel_node"));
    }

    #[test]
    fn files_apply_wildcard_then_node_entries_in_order() -> Result<()> {
        let mut p = Params::new(decls());
        let n = p.load_str(
            "/**:\n  ros__parameters:\n    camera_timeout: 2\n    enabled: false\n\
             zsel_node:\n  ros__parameters:\n    enabled: true\n    cmd_vel:\n      enabled: true\n\
             other_node:\n  ros__parameters:\n    whatever: 1\n\
             /r1:\n  zsel_node:\n    ros__parameters:\n      seed: 7\n",
            "t.yaml",
            "/zsel_node",
        )?;
        assert_eq!(n, 2);
        assert_eq!(
            p.double("camera_timeout"),
            2.0,
            "an integer is accepted for a double"
        );
        assert!(p.bool("enabled"));
        assert!(p.bool("cmd_vel.enabled"));
        assert_eq!(p.integer("seed"), 0, "the /r1 entry names another node");
        let mut q = Params::new(decls());
        q.load_str(
            "/r1:\n  zsel_node:\n    ros__parameters:\n      seed: 7\n",
            "t.yaml",
            "/r1/zsel_node",
        )?;
        assert_eq!(q.integer("seed"), 7);
        Ok(())
    }

    #[test]
    fn bad_files_name_file_and_key() {
        let cases = [
            (
                "zsel_node:\n  ros__parameters:\n    enable: true\n",
                "unknown parameter \"enable\"",
            ),
            (
                "zsel_node:\n  ros__parameters:\n    camera_timeout: soon\n",
                "\"camera_timeout\": expected a double, got string \"soon\"",
            ),
            (
                "zsel_node:\n  ros__parameters:\n    seed: 1.5\n",
                "\"seed\": expected an integer",
            ),
            (
                "zsel_node:\n  ros__parameters:\n    action_selection: random\n",
                "must be \"greedy\" or \"sampled\"",
            ),
            (
                "zsel_node:\n  ros__parameters: [1, 2]\n",
                "must be a mapping",
            ),
            (
                "zsel_node:\n  parameters:\n    seed: 1\n",
                "expected `ros__parameters:`",
            ),
            (
                "zsel_node:\n  ros__parameters:\n    seed: [1\n",
                "invalid YAML",
            ),
            ("- a\n- b\n", "must be a mapping"),
        ];
        for (text, want) in cases {
            let err = Params::new(decls())
                .load_str(text, "params/bad.yaml", "/zsel_node")
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("params/bad.yaml") && err.contains(want),
                "{text:?} → {err}"
            );
        }
    }

    #[test]
    fn overrides_are_typed() -> Result<()> {
        let mut p = Params::new(decls());
        p.set_override("enabled", "false")?;
        p.set_override("action_selection", "sampled")?;
        assert!(!p.bool("enabled"));
        assert_eq!(p.string("action_selection"), "sampled");
        assert!(p
            .set_override("enabled", "maybe")
            .unwrap_err()
            .to_string()
            .contains("expected a bool"));
        assert!(p.set_override("nope", "1").is_err());
        Ok(())
    }

    #[test]
    fn validator_allows_only_runtime_changes() {
        let p = Params::new(decls());
        let v = p.validator();
        assert!(v("enabled", &ParameterValue::Boolean(false)).is_ok());
        assert!(v(
            "action_selection",
            &ParameterValue::String("sampled".into())
        )
        .is_ok());
        assert!(v("action_selection", &ParameterValue::String("random".into())).is_err());
        assert!(v("enabled", &ParameterValue::Integer(1)).is_err());
        assert!(
            v("camera_timeout", &ParameterValue::Double(1.0)).is_ok(),
            "declaring the start value"
        );
        assert!(v("camera_timeout", &ParameterValue::Double(5.0))
            .unwrap_err()
            .contains("fixed at start"));
        assert!(v("missing", &ParameterValue::Boolean(true)).is_err());
        assert_eq!(
            p.current("enabled", Some(ParameterValue::Boolean(false))),
            ParamValue::Bool(false)
        );
        assert_eq!(p.current("enabled", None), ParamValue::Bool(true));
    }
}
