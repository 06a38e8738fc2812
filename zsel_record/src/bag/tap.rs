//! A node's `--record` side channel: a bag of every message the node publishes and receives,
//! finished on exit and on Ctrl-C/SIGTERM, whose failures never stop the node: the first
//! failure of any of the node's taps is reported once on stderr, later ones are dropped.

use std::fmt::Display;
use std::path::Path;

use zsel_msgs::RosMessage;

use super::{now_ns, BagError, Qos, Recorder, Shutdown};

/// An optional bag being recorded, and the once-only failure report of a node's taps
/// (shared with its rerun logging, so one broken side channel prints one line).
pub struct BagTap {
    program: &'static str,
    recorder: Option<Recorder>,
    failed: bool,
}

impl BagTap {
    /// Records nothing until [`BagTap::start`]; reports are prefixed `program: `.
    pub fn new(program: &'static str) -> BagTap {
        BagTap {
            program,
            recorder: None,
            failed: false,
        }
    }

    /// Starts a new bag at `path`, which `shutdown` also finishes on Ctrl-C/SIGTERM.
    pub fn start(&mut self, path: &Path, shutdown: &Shutdown) -> Result<(), BagError> {
        let recorder = Recorder::create(path)?;
        shutdown.register(recorder.clone());
        self.recorder = Some(recorder);
        Ok(())
    }

    /// Whether a bag is open (callers skip work that only recording needs).
    pub fn is_recording(&self) -> bool {
        self.recorder.is_some()
    }

    /// Records `msg` on `topic` now, with the QoS it was published or received with; a failed
    /// write is reported (see [`BagTap::report_failure`]), not returned.
    pub fn record<M: RosMessage>(&mut self, topic: &str, msg: &M, qos: &Qos) {
        if let Some(r) = &self.recorder {
            if let Err(e) = r.write(topic, msg, now_ns(), qos) {
                self.report_failure("recording", e);
            }
        }
    }

    /// Says on stderr that `what` failed with `e`, if no tap of this node failed before.
    pub fn report_failure(&mut self, what: &str, e: impl Display) {
        if !self.failed {
            eprintln!(
                "{}: {what} failed (further failures not reported): {e}",
                self.program
            );
            self.failed = true;
        }
    }

    /// Finishes the bag, if one is open, and says so on stderr; later calls do nothing.
    pub fn finish(&mut self) {
        if let Some(r) = self.recorder.take() {
            match r.finish() {
                Ok(s) => eprintln!(
                    "{}: bag {} finished: {} messages",
                    self.program,
                    s.path.display(),
                    s.message_count
                ),
                Err(e) => eprintln!("{}: bag could not be finished: {e}", self.program),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::tests::{sample, temp_bag, Sample, Text};
    use crate::bag::BagReader;

    #[test]
    fn without_a_bag_nothing_is_recorded() {
        let mut tap = BagTap::new("test");
        assert!(!tap.is_recording());
        tap.record("/t", &sample(1, 4), &Qos::DEFAULT);
        tap.finish();
        assert!(!tap.failed);
    }

    #[test]
    fn a_failed_write_is_reported_once_and_recording_goes_on() {
        let path = temp_bag("tap.mcap");
        let mut tap = BagTap::new("test");
        tap.start(&path, &Shutdown::install().unwrap()).unwrap();
        assert!(tap.is_recording());
        let hello = Text {
            data: "hello".into(),
        };
        tap.record("/t", &hello, &Qos::LATCHED);
        tap.record("/t", &sample(2, 4), &Qos::DEFAULT); // wrong type for /t
        assert!(tap.failed);
        tap.record("/t", &sample(3, 4), &Qos::DEFAULT);
        tap.record("/n", &sample(4, 4), &Qos::DEFAULT);
        tap.finish();
        assert!(!tap.is_recording());
        tap.finish(); // a second finish does nothing

        let reader = BagReader::open(&path).unwrap();
        assert_eq!(reader.topic("/t").map(|t| t.message_count), Some(1));
        let messages: Vec<_> = reader.messages().unwrap().map(|m| m.unwrap()).collect();
        assert_eq!(messages.len(), 2);
        assert_eq!(messages[0].decode::<Text>().unwrap(), hello);
        assert_eq!(&*messages[1].topic, "/n");
        assert_eq!(messages[1].decode::<Sample>().unwrap(), sample(4, 4));
    }

    #[test]
    fn a_bag_that_cannot_be_created_names_its_path() {
        let path = Path::new("/nonexistent/zsel/tap.mcap");
        let mut tap = BagTap::new("test");
        let err = tap
            .start(path, &Shutdown::install().unwrap())
            .unwrap_err()
            .to_string();
        assert!(err.contains("/nonexistent/zsel/tap.mcap"), "{err}");
        assert!(!tap.is_recording());
    }
}
