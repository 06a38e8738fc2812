//! The checks written in Python against independent readers (`tests/python/*.py`), run with
//! the venv's interpreter: each returns whether it passed and everything it printed, so a
//! test can assert on both (and on a check that must refuse its input).

use std::ffi::OsStr;
use std::path::Path;
use std::process::Command;

use crate::python;

/// Runs `tests/python/<script> args...` with [`python`]; returns (success, stdout + stderr).
pub fn run_python_check<S: AsRef<OsStr>>(script: &str, args: &[S]) -> (bool, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("python")
        .join(script);
    let out = Command::new(python())
        .arg(&path)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", path.display()));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

/// Checks an .rrd with check_rrd.py and the venv's `rerun` CLI (PyPI rerun-sdk of the crate's
/// version): `rrd verify` must verify exactly one file and `rrd print` list every entity path.
pub fn check_rrd(rrd: &Path, entities: &[&str]) -> (bool, String) {
    let cli = python().with_file_name("rerun");
    assert!(
        cli.exists(),
        "{} missing: the venv lacks rerun-sdk",
        cli.display()
    );
    let mut args = vec![cli.as_os_str(), rrd.as_os_str()];
    args.extend(entities.iter().map(OsStr::new));
    run_python_check("check_rrd.py", &args)
}
