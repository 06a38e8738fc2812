//! Test fixtures: scratch directories and a randomly initialised model directory (a legitimate
//! stand-in for plumbing tests; it says nothing about navigation quality).

use anyhow::Result;
use candle_core::Device;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use zsel_node::model_files::{Manifest, Model};
use zsel_node::nn::Kernels;

/// A fresh empty directory under the system temp dir, unique to this process and call.
pub fn scratch_dir(tag: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let n = N.fetch_add(1, Ordering::SeqCst);
    let dir = std::env::temp_dir().join(format!("zsel_e2e_{}_{n}_{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("creating a scratch directory");
    dir
}

/// Writes a seeded random model (reference architecture at `resolution`, every modality)
/// into `dir` and returns it.
pub fn fixture_model(dir: &Path, resolution: usize, seed: u64) -> Result<PathBuf> {
    let model = Model::init(
        Manifest::reference(resolution),
        seed,
        Kernels::Stock,
        &Device::Cpu,
    )?;
    model.save(dir)?;
    Ok(dir.to_path_buf())
}
