//! Where the simulator's shipped data (human sketches, the real audio clip) lives at run time.
//! Built binaries are often copied away from the source tree (a stable training binary, an
//! install), so the compile-time crate path is only one of the places looked at.

use std::path::{Path, PathBuf};

/// Environment variable naming the data folder explicitly (it holds `sketches/` and `audio/`).
pub const DATA_DIR_ENV: &str = "ZSEL_DATA_DIR";

/// The data folder: `$ZSEL_DATA_DIR`, else this crate's `data/` if it still exists, else the
/// first `zsel_sim_bridge/data` above the executable or the working directory. When none
/// exists the crate path is returned, so the error of whoever opens a file names it.
pub fn data_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os(DATA_DIR_ENV) {
        return PathBuf::from(dir);
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    if built.is_dir() {
        return built;
    }
    let starts = [std::env::current_exe().ok(), std::env::current_dir().ok()];
    starts
        .iter()
        .flatten()
        .find_map(|start| find_above(start))
        .unwrap_or(built)
}

/// The first `zsel_sim_bridge/data` folder in `start` or one of its ancestors.
fn find_above(start: &Path) -> Option<PathBuf> {
    start
        .ancestors()
        .map(|a| a.join("zsel_sim_bridge").join("data"))
        .find(|d| d.join("sketches").is_dir())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_source_tree_data_is_found_from_the_crate_and_from_below_the_checkout() {
        assert!(data_dir().join("sketches").is_dir());
        let target = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/release/x");
        let found = find_above(&target).expect("found above target/");
        assert!(found.join("audio").is_dir(), "{}", found.display());
        assert!(find_above(Path::new("/")).is_none());
    }
}
