//! The node's optional side channels, beside the data flow and never steering it: a
//! rosbag2-compatible recording of every message received and published (`--record`), and
//! rerun logging of frames, goals and policy steps (`--rerun`). A failing tap is reported once.

use crate::bag::{now_ns, Qos, Recorder, Shutdown};
#[cfg(feature = "rerun")]
use crate::viz::{Viz, VizGoal, VizImage, VizStep};
use anyhow::{Context as _, Result};
use std::path::Path;
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::{NavAction, RosMessage};

/// Recording and visualization handles (each optional).
#[derive(Default)]
pub struct Taps {
    recorder: Option<Recorder>,
    #[cfg(feature = "rerun")]
    viz: Option<Viz>,
    failed: bool,
    episode: u64,
    step: u64,
}

impl Taps {
    /// Opens the taps asked for: `record` an .mcap path; `rerun` an .rrd path, `connect` or a
    /// viewer URL. The bag is finished on Ctrl-C/SIGTERM through `shutdown`.
    pub fn open(record: Option<&Path>, rerun: Option<&str>, shutdown: &Shutdown) -> Result<Taps> {
        let mut taps = Taps::default();
        if let Some(path) = record {
            let recorder =
                Recorder::create(path).with_context(|| format!("--record {}", path.display()))?;
            shutdown.register(recorder.clone());
            taps.recorder = Some(recorder);
        }
        if let Some(target) = rerun {
            #[cfg(feature = "rerun")]
            {
                taps.viz =
                    Some(Viz::from_arg(target).with_context(|| format!("--rerun {target}"))?);
            }
            #[cfg(not(feature = "rerun"))]
            anyhow::bail!("--rerun {target}: this zsel_node was built without the rerun feature");
        }
        Ok(taps)
    }

    fn report(&mut self, what: &str, e: impl std::fmt::Display) {
        if !self.failed {
            eprintln!("zsel_node: {what} failed (further failures not reported): {e}");
            self.failed = true;
        }
    }

    /// Records a message on `topic` (received or published) with its QoS.
    pub fn record<M: RosMessage>(&mut self, topic: &str, msg: &M, qos: &Qos) {
        if let Some(r) = &self.recorder {
            if let Err(e) = r.write(topic, msg, now_ns(), qos) {
                self.report("recording", e);
            }
        }
    }

    /// A new goal was accepted (the episode timeline advances); shows it in rerun.
    pub fn goal(&mut self, goal: GoalView<'_>) {
        self.episode += 1;
        self.step = 0;
        #[cfg(feature = "rerun")]
        if let Some(viz) = &self.viz {
            viz.set_step(self.episode, self.step);
            let g = match goal {
                GoalView::Image(m, img) => match m {
                    zsel_msgs::GoalModality::Sketch => VizGoal::Sketch(VizImage::from(img)),
                    zsel_msgs::GoalModality::Edgemap => VizGoal::Edgemap(VizImage::from(img)),
                    _ => VizGoal::Image(VizImage::from(img)),
                },
                GoalView::Label(s) => VizGoal::Label(s),
                GoalView::Audio(c) => VizGoal::Audio {
                    samples: &c.samples,
                    sample_rate: c.sample_rate,
                    channels: c.channels,
                },
            };
            if let Err(e) = viz.log_goal(&g) {
                self.report("rerun logging", e);
            }
        }
        #[cfg(not(feature = "rerun"))]
        let _ = goal;
    }

    /// A frame was answered: shows the frame and the policy's step in rerun.
    pub fn step(&mut self, frame: &Image, action: &NavAction) {
        self.step += 1;
        #[cfg(feature = "rerun")]
        if let Some(viz) = &self.viz {
            viz.set_step(self.episode, self.step);
            let Some(chosen) = action.action() else {
                return;
            };
            let step = VizStep {
                probabilities: action.probabilities,
                value: action.value,
                action: chosen,
            };
            if let Err(e) = viz
                .log_frame(&VizImage::from(frame))
                .and_then(|_| viz.log_step(&step))
            {
                self.report("rerun logging", e);
            }
        }
        #[cfg(not(feature = "rerun"))]
        let _ = (frame, action);
    }

    /// Finishes the bag and flushes rerun (also done by the signal handler for the bag).
    pub fn finish(&mut self) {
        if let Some(r) = self.recorder.take() {
            match r.finish() {
                Ok(s) => eprintln!(
                    "zsel_node: bag {} finished: {} messages",
                    s.path.display(),
                    s.message_count
                ),
                Err(e) => eprintln!("zsel_node: bag could not be finished: {e}"),
            }
        }
        #[cfg(feature = "rerun")]
        if let Some(viz) = self.viz.take() {
            if let Err(e) = viz.finish() {
                eprintln!("zsel_node: rerun: {e}");
            }
        }
    }
}

/// A goal as the taps see it.
#[derive(Clone, Copy)]
pub enum GoalView<'a> {
    /// An image-like goal and its modality.
    Image(zsel_msgs::GoalModality, &'a Image),
    /// A label.
    Label(&'a str),
    /// A sound.
    Audio(&'a zsel_msgs::AudioClip),
}
