//! Atomic checkpoints: named tensors (weights, optimiser moments) and the run's JSON state in one
//! safetensors file, written to a temporary file, synced and renamed, so a `kill -9` at any moment
//! leaves either the previous checkpoint or the new one, never a torn file.

use std::collections::HashMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor, Var};
use candle_nn::VarMap;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// Metadata key holding the JSON state.
const STATE_KEY: &str = "zsel_train_state";

/// Writes `tensors` and `state` to `path` atomically (temp file in the same folder + rename).
pub fn save_atomic<S: Serialize>(
    path: &Path,
    tensors: &[(String, Tensor)],
    state: &S,
) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    fs::create_dir_all(dir)
        .with_context(|| format!("creating checkpoint folder {}", dir.display()))?;
    let mut meta = HashMap::new();
    meta.insert(STATE_KEY.to_string(), serde_json::to_string(state)?);
    // safetensors wants contiguous tensors; keep names unique.
    let mut seen = std::collections::HashSet::new();
    let mut owned = Vec::with_capacity(tensors.len());
    for (name, t) in tensors {
        if !seen.insert(name.as_str()) {
            bail!(
                "checkpoint {}: tensor name {name} given twice",
                path.display()
            );
        }
        owned.push((name.clone(), t.contiguous()?));
    }
    let bytes = safetensors::serialize(owned.iter().map(|(n, t)| (n.as_str(), t)), Some(meta))
        .with_context(|| format!("serializing checkpoint {}", path.display()))?;
    let tmp = temp_path(path);
    {
        let mut f =
            fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        f.write_all(&bytes)
            .with_context(|| format!("writing {}", tmp.display()))?;
        f.sync_all()
            .with_context(|| format!("syncing {}", tmp.display()))?;
    }
    fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Reads a checkpoint written by `save_atomic`: its tensors (on CPU) and its state.
pub fn load<S: DeserializeOwned>(path: &Path) -> Result<(HashMap<String, Tensor>, S)> {
    let bytes = fs::read(path).with_context(|| format!("reading checkpoint {}", path.display()))?;
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| {
        anyhow::anyhow!(
            "checkpoint {} is not a valid safetensors file: {e}",
            path.display()
        )
    })?;
    let state_json = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get(STATE_KEY))
        .with_context(|| format!("checkpoint {} has no {STATE_KEY} metadata", path.display()))?;
    let state: S = serde_json::from_str(state_json)
        .with_context(|| format!("checkpoint {}: bad state", path.display()))?;
    let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu)
        .with_context(|| format!("checkpoint {}: reading tensors", path.display()))?;
    Ok((tensors, state))
}

/// The tensors of `map` whose names start with `prefix`, with the prefix removed.
pub fn strip_prefix(map: &HashMap<String, Tensor>, prefix: &str) -> HashMap<String, Tensor> {
    map.iter()
        .filter_map(|(k, v)| k.strip_prefix(prefix).map(|s| (s.to_string(), v.clone())))
        .collect()
}

/// The variables of `vars` as named tensors `<prefix><name>`, name-sorted (for `save_atomic`).
pub fn varmap_tensors(vars: &VarMap, prefix: &str) -> Vec<(String, Tensor)> {
    let data = vars.data().lock().expect("VarMap lock poisoned");
    let mut out: Vec<(String, Tensor)> = data
        .iter()
        .map(|(k, v)| (format!("{prefix}{k}"), v.as_tensor().detach()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// Sets every variable of `vars` from `tensors[<prefix><name>]`; a missing or misshaped tensor is
/// an error naming the checkpoint `origin` and the tensor.
pub fn load_varmap(
    vars: &VarMap,
    tensors: &HashMap<String, Tensor>,
    prefix: &str,
    origin: &Path,
) -> Result<()> {
    let data = vars.data().lock().expect("VarMap lock poisoned");
    for (name, var) in data.iter() {
        let key = format!("{prefix}{name}");
        let t = tensors
            .get(&key)
            .with_context(|| format!("checkpoint {} lacks tensor {key}", origin.display()))?;
        if t.dims() != var.dims() {
            bail!(
                "checkpoint {}: tensor {key} has shape {:?}, the network has {:?}",
                origin.display(),
                t.dims(),
                var.dims()
            );
        }
        var.set(&t.to_dtype(var.dtype())?)?;
    }
    Ok(())
}

/// Restores a stage when resuming from its checkpoint at `ckpt`: every `(vars, prefix)` part and
/// the optimiser's moments (`adam.`). Returns the saved progress, or `None` for a fresh start
/// (not resuming, or no checkpoint yet).
pub fn resume_stage<S: DeserializeOwned>(
    ckpt: &Path,
    resume: bool,
    parts: &[(&VarMap, &str)],
    opt: &mut crate::optim::Adam,
) -> Result<Option<S>> {
    if !resume || !ckpt.exists() {
        return Ok(None);
    }
    let (tensors, state): (_, S) = load(ckpt)?;
    for (vars, prefix) in parts {
        load_varmap(vars, &tensors, prefix, ckpt)?;
    }
    opt.load_state(&tensors, "adam.")?;
    Ok(Some(state))
}

/// Named variables of a VarMap, excluding the input statistics (`normalize.*`), which are
/// updated from data, never by the optimiser.
pub fn trainable_vars(vars: &VarMap) -> Vec<(String, Var)> {
    let data = vars.data().lock().expect("VarMap lock poisoned");
    let mut out: Vec<(String, Var)> = data
        .iter()
        .filter(|(k, _)| !(k.starts_with("normalize.") || k.contains(".normalize.")))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn temp_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".tmp{}", std::process::id()));
    path.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct State {
        update: u64,
        note: String,
    }

    fn tmpdir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("zsel_ckpt_{tag}_{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn round_trips_tensors_and_state() {
        let d = tmpdir("rt");
        let p = d.join("latest.safetensors");
        let t = Tensor::new(&[[1.0f32, 2.0], [3.0, 4.0]], &Device::Cpu).unwrap();
        let state = State {
            update: 42,
            note: "hi".into(),
        };
        save_atomic(
            &p,
            &[("w".into(), t.clone()), ("opt.w".into(), t.t().unwrap())],
            &state,
        )
        .unwrap();
        let (map, back): (_, State) = load(&p).unwrap();
        assert_eq!(back, state);
        let w: Vec<Vec<f32>> = map["w"].to_vec2().unwrap();
        assert_eq!(w, vec![vec![1.0, 2.0], vec![3.0, 4.0]]);
        let wt: Vec<Vec<f32>> = map["opt.w"].to_vec2().unwrap();
        assert_eq!(wt, vec![vec![1.0, 3.0], vec![2.0, 4.0]]);
        assert_eq!(strip_prefix(&map, "opt.").len(), 1);
        // No temporary file is left behind.
        assert_eq!(fs::read_dir(&d).unwrap().count(), 1);
        fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_torn_temp_file_does_not_replace_the_checkpoint() {
        let d = tmpdir("torn");
        let p = d.join("latest.safetensors");
        let t = Tensor::new(&[1.0f32], &Device::Cpu).unwrap();
        save_atomic(
            &p,
            &[("w".into(), t)],
            &State {
                update: 1,
                note: String::new(),
            },
        )
        .unwrap();
        // A process killed mid-write leaves only a partial temp file.
        fs::write(temp_path(&p), b"garbage").unwrap();
        let (_, s): (_, State) = load(&p).unwrap();
        assert_eq!(s.update, 1);
        fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn corrupt_files_give_errors_naming_the_file() {
        let d = tmpdir("bad");
        let p = d.join("broken.safetensors");
        fs::write(&p, b"not a checkpoint").unwrap();
        let err = load::<State>(&p).unwrap_err().to_string();
        assert!(err.contains("broken.safetensors"), "{err}");
        let missing = load::<State>(&d.join("missing.safetensors"))
            .unwrap_err()
            .to_string();
        assert!(missing.contains("missing.safetensors"), "{missing}");
        let dup = Tensor::new(&[1.0f32], &Device::Cpu).unwrap();
        assert!(save_atomic(&p, &[("a".into(), dup.clone()), ("a".into(), dup)], &0u8).is_err());
        fs::remove_dir_all(&d).unwrap();
    }
}
