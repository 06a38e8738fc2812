//! Child processes for end-to-end tests: the binaries next to the test executable, a DDS
//! domain no other test uses, output captured to files, and SIGTERM on drop so nodes leave
//! the DDS network cleanly.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU16, Ordering};
use std::time::{Duration, Instant};

/// A built binary of the workspace: `target/release/deps/<test>` → `target/release/<name>`
/// (works wherever CARGO_TARGET_DIR puts the target directory).
pub fn bin_path(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("test binary lives in target/<profile>/deps");
    let bin = dir.join(name);
    assert!(
        bin.exists(),
        "{} is missing: build the binaries first (scripts/test.sh does: cargo build --release --workspace --bins)",
        bin.display()
    );
    bin
}

/// A DDS domain id for one test: distinct within this process, and spread by process id so
/// test binaries running at the same time rarely meet (ids 20..220).
pub fn unique_domain() -> u16 {
    static NEXT: AtomicU16 = AtomicU16::new(0);
    let n = NEXT.fetch_add(1, Ordering::SeqCst);
    let base = (std::process::id() % 97) as u16 * 2;
    20 + (base + n * 7) % 200
}

/// The Python of the independent peers (ZSEL_PYTHON, set by scripts/test.sh); a missing
/// interpreter is a failure that says how to make one, never a silent skip.
pub fn python() -> PathBuf {
    match std::env::var_os("ZSEL_PYTHON") {
        Some(p) if Path::new(&p).exists() => PathBuf::from(p),
        Some(p) => panic!("ZSEL_PYTHON={p:?} does not exist: run scripts/setup_python.sh"),
        None => panic!(
            "ZSEL_PYTHON is not set: run scripts/test.sh, or scripts/setup_python.sh and \
             export ZSEL_PYTHON=$PWD/.venv/bin/python"
        ),
    }
}

/// A running child; its stdout and stderr go to files read back by `stdout()` / `stderr()`.
pub struct Proc {
    child: Option<Child>,
    name: String,
    out: PathBuf,
    err: PathBuf,
    status: Option<ExitStatus>,
}

impl Proc {
    /// Starts `program args` with `ROS_DOMAIN_ID=domain`, output in `dir`.
    pub fn spawn(program: &Path, args: &[&str], domain: u16, dir: &Path) -> Result<Proc> {
        let name = program
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        let out = dir.join(format!("{name}.stdout"));
        let err = dir.join(format!("{name}.stderr"));
        let child = Command::new(program)
            .args(args)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env("RUST_BACKTRACE", "1")
            .stdout(Stdio::from(std::fs::File::create(&out)?))
            .stderr(Stdio::from(std::fs::File::create(&err)?))
            .spawn()
            .with_context(|| format!("starting {}", program.display()))?;
        Ok(Proc {
            child: Some(child),
            name,
            out,
            err,
            status: None,
        })
    }

    /// What it printed on stdout so far.
    pub fn stdout(&self) -> String {
        std::fs::read_to_string(&self.out).unwrap_or_default()
    }

    /// What it printed on stderr so far.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.err).unwrap_or_default()
    }

    /// Whether it has exited (and how).
    pub fn try_status(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            if let Some(c) = self.child.as_mut() {
                self.status = c.try_wait().ok().flatten();
            }
        }
        self.status
    }

    /// Waits up to `timeout` for it to exit; an overrun is an error carrying its output.
    pub fn wait(&mut self, timeout: Duration) -> Result<ExitStatus> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Some(s) = self.try_status() {
                return Ok(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        bail!(
            "{} still running after {:.0} s\n--- stdout ---\n{}\n--- stderr ---\n{}",
            self.name,
            timeout.as_secs_f64(),
            self.stdout(),
            self.stderr()
        )
    }

    /// Asks it to stop (SIGTERM), then kills it if it has not exited within `grace`.
    pub fn stop(&mut self, grace: Duration) -> Option<ExitStatus> {
        if self.try_status().is_some() {
            return self.status;
        }
        if let Some(c) = self.child.as_ref() {
            let _ = Command::new("kill")
                .arg("-TERM")
                .arg(c.id().to_string())
                .status();
        }
        if let Ok(s) = self.wait(grace) {
            return Some(s);
        }
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            self.status = c.wait().ok();
        }
        self.status
    }

    /// Its output, for assertion messages.
    pub fn output(&self) -> String {
        format!(
            "--- {} stdout ---\n{}\n--- {} stderr ---\n{}",
            self.name,
            self.stdout(),
            self.name,
            self.stderr()
        )
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(5));
    }
}
