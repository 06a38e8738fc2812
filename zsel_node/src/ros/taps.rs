//! The node's optional side channels, beside the data flow and never steering it: a
//! rosbag2-compatible recording of every message received and published (`--record`), and
//! rerun logging of frames, goals and policy steps (`--rerun`). A failing tap is reported once.

use crate::bag::{BagTap, Qos, Shutdown};
#[cfg(feature = "rerun")]
use crate::viz::{Viz, VizGoal, VizImage, VizStep};
use anyhow::{Context as _, Result};
use std::path::Path;
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::{NavAction, RosMessage};

/// Recording and visualization handles (each optional).
pub struct Taps {
    bag: BagTap,
    #[cfg(feature = "rerun")]
    viz: Option<Viz>,
    episode: u64,
    step: u64,
}

impl Taps {
    /// Opens the taps asked for: `record` an .mcap path; `rerun` an .rrd path, `connect` or a
    /// viewer URL. The bag is finished on Ctrl-C/SIGTERM through `shutdown`.
    pub fn open(record: Option<&Path>, rerun: Option<&str>, shutdown: &Shutdown) -> Result<Taps> {
        let mut taps = Taps {
            bag: BagTap::new("zsel_node"),
            #[cfg(feature = "rerun")]
            viz: None,
            episode: 0,
            step: 0,
        };
        if let Some(path) = record {
            taps.bag
                .start(path, shutdown)
                .with_context(|| format!("--record {}", path.display()))?;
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

    /// Records a message on `topic` (received or published) with its QoS.
    pub fn record<M: RosMessage>(&mut self, topic: &str, msg: &M, qos: &Qos) {
        self.bag.record(topic, msg, qos);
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
                self.bag.report_failure("rerun logging", e);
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
                self.bag.report_failure("rerun logging", e);
            }
        }
        #[cfg(not(feature = "rerun"))]
        let _ = (frame, action);
    }

    /// Finishes the bag and flushes rerun (also done by the signal handler for the bag).
    pub fn finish(&mut self) {
        self.bag.finish();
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
