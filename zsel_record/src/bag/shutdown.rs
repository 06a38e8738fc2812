//! One process-wide Ctrl-C / SIGTERM handler: it finishes every registered bag (footer,
//! summary, statistics) and raises a flag the node's loop polls to exit cleanly.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use super::Recorder;

/// The shutdown request of this process (Ctrl-C, SIGTERM, SIGHUP).
#[derive(Clone)]
pub struct Shutdown {
    requested: Arc<AtomicBool>,
    recorders: Arc<Mutex<Vec<Recorder>>>,
}

static SHUTDOWN: OnceLock<Result<Shutdown, String>> = OnceLock::new();

impl Shutdown {
    /// Installs the signal handler (once per process; later calls return the same handle).
    /// On the first signal every registered recorder is finished and the flag is raised; a
    /// second signal exits at once with status 130.
    pub fn install() -> Result<Shutdown, String> {
        SHUTDOWN
            .get_or_init(|| {
                let shutdown = Shutdown {
                    requested: Arc::new(AtomicBool::new(false)),
                    recorders: Arc::new(Mutex::new(Vec::new())),
                };
                let handler = shutdown.clone();
                ctrlc::set_handler(move || {
                    if handler.requested.swap(true, Ordering::SeqCst) {
                        std::process::exit(130);
                    }
                    handler.finish_recorders();
                })
                .map_err(|e| format!("cannot install the Ctrl-C/SIGTERM handler: {e}"))?;
                Ok(shutdown)
            })
            .clone()
    }

    /// Whether a shutdown signal arrived: the node should stop its loop.
    pub fn requested(&self) -> bool {
        self.requested.load(Ordering::SeqCst)
    }

    /// The flag itself, for loops that poll an `AtomicBool`.
    pub fn flag(&self) -> Arc<AtomicBool> {
        self.requested.clone()
    }

    /// Raises the flag and finishes the recorders, as a signal would (e.g. on a fatal error).
    pub fn request(&self) {
        self.requested.store(true, Ordering::SeqCst);
        self.finish_recorders();
    }

    /// Has `recorder` finished when a shutdown signal arrives.
    pub fn register(&self, recorder: Recorder) {
        self.recorders
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(recorder);
    }

    fn finish_recorders(&self) {
        let recorders = self
            .recorders
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        for recorder in recorders {
            match recorder.finish() {
                Ok(summary) => {
                    eprintln!(
                        "bag {} finished: {} messages",
                        summary.path.display(),
                        summary.message_count
                    )
                }
                Err(e) => eprintln!(
                    "bag {} could not be finished: {e}",
                    recorder.path().display()
                ),
            }
        }
    }
}
