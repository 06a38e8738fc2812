//! Progress reporting: an indicatif bar on a terminal, and a plain status line every
//! `log_every` seconds otherwise (a background run logging to a file).

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Reports progress of one stage towards `total` units (env steps, samples, episodes).
pub struct Progress {
    stage: String,
    total: u64,
    bar: Option<ProgressBar>,
    last_line: Instant,
    log_every: Duration,
}

impl Progress {
    /// A reporter for `stage`, starting at `done` of `total`.
    pub fn new(stage: &str, done: u64, total: u64, log_every_s: f64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{prefix:>10} [{elapsed_precise}] {wide_bar} {pos}/{len} ({eta}) {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b.set_prefix(stage.to_string());
            b.set_position(done);
            b
        });
        Progress {
            stage: stage.to_string(),
            total,
            bar,
            last_line: Instant::now() - Duration::from_secs(3600),
            log_every: Duration::from_secs_f64(log_every_s.max(0.0)),
        }
    }

    /// Sets the position and a short status message (e.g. "reward 1.2 success 0.30").
    pub fn update(&mut self, done: u64, msg: &str) {
        match &self.bar {
            Some(b) => {
                b.set_position(done);
                b.set_message(msg.to_string());
            }
            None => {
                if self.last_line.elapsed() >= self.log_every {
                    self.last_line = Instant::now();
                    eprintln!(
                        "[{}] {} {}/{} {}",
                        timestamp(),
                        self.stage,
                        done,
                        self.total,
                        msg
                    );
                }
            }
        }
    }

    /// Prints a line above the bar (or plainly).
    pub fn println(&self, line: &str) {
        match &self.bar {
            Some(b) => b.println(line),
            None => eprintln!("[{}] {} {}", timestamp(), self.stage, line),
        }
    }

    /// Ends the bar.
    pub fn finish(&self, msg: &str) {
        match &self.bar {
            Some(b) => b.finish_with_message(msg.to_string()),
            None => eprintln!("[{}] {} done: {}", timestamp(), self.stage, msg),
        }
    }
}

/// UTC wall-clock time as HH:MM:SS, for log lines.
pub fn timestamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    format!(
        "{:02}:{:02}:{:02}",
        (secs / 3600) % 24,
        (secs / 60) % 60,
        secs % 60
    )
}
