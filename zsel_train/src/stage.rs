//! The files of one training stage inside a run folder (`<run>/<stage>/`): its checkpoint, CSV
//! log and learning-curve PNG, plus the timer that says when the next checkpoint is due.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Paths of a stage.
#[derive(Clone, Debug)]
pub struct StageDir {
    dir: PathBuf,
}

impl StageDir {
    /// `<run_dir>/<name>/`.
    pub fn new(run_dir: &Path, name: &str) -> Self {
        StageDir {
            dir: run_dir.join(name),
        }
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The latest checkpoint (atomically replaced).
    pub fn checkpoint(&self) -> PathBuf {
        self.dir.join("checkpoint.safetensors")
    }

    /// The CSV log.
    pub fn csv(&self) -> PathBuf {
        self.dir.join("log.csv")
    }

    /// The learning curves.
    pub fn curves(&self) -> PathBuf {
        self.dir.join("curves.png")
    }
}

/// Says when `interval` has passed since the last checkpoint.
pub struct CheckpointTimer {
    last: Instant,
    interval: Duration,
}

impl CheckpointTimer {
    /// A timer with `interval_s` seconds between checkpoints.
    pub fn new(interval_s: f64) -> Self {
        CheckpointTimer {
            last: Instant::now(),
            interval: Duration::from_secs_f64(interval_s.max(1.0)),
        }
    }

    /// Whether a checkpoint is due; restarts the interval when it is.
    pub fn due(&mut self) -> bool {
        if self.last.elapsed() >= self.interval {
            self.last = Instant::now();
            true
        } else {
            false
        }
    }
}
