//! Visualization side channel: logs what the agent sees and does to rerun (an `.rrd` file or a
//! running viewer). It never changes control flow: a failed log call is reported, not fatal.
//!
//! Entity tree: `camera` (frame), `goal/{image,sketch,edgemap}` (images), `goal/label` (text),
//! `goal/audio/{waveform,spectrogram}`, `policy/probs/<ACTION>` and `policy/value` (scalars on the
//! `step` timeline), `policy/distribution` (bar chart), `policy/action` (text log),
//! `world/topdown/{map,trajectory,goal,agent}`, `episode/metrics/<name>` (on the `episode`
//! timeline) and `episode/summary`.
//!
//! ```no_run
//! use zsel_record::viz::{Viz, VizImage};
//! # fn demo() -> Result<(), zsel_record::viz::VizError> {
//! let viz = Viz::from_arg("run.rrd")?; // or "connect", or "rerun+http://host:9876/proxy"
//! viz.set_step(0, 0);
//! viz.log_frame(&VizImage { width: 2, height: 1, encoding: "rgb8", step: 6, data: &[0; 6] })?;
//! viz.finish()?;
//! # Ok(()) }
//! ```

mod audio;
mod image;

use std::path::{Path, PathBuf};

use zsel_msgs::Action;

pub use audio::{spectrogram, Spectrogram};
pub use image::VizImage;

/// Timeline of agent steps (one per camera frame), counted over the whole run.
pub const STEP_TIMELINE: &str = "step";
/// Timeline of episodes.
pub const EPISODE_TIMELINE: &str = "episode";
/// Where `Viz::connect(None)` sends to: the rerun viewer's default gRPC proxy.
pub const DEFAULT_VIEWER_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Why a visualization call failed.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    /// The recording could not be opened (file or viewer connection).
    #[error("rerun {target}: {reason}")]
    Open { target: String, reason: String },
    /// The data given cannot be shown (sizes, encodings).
    #[error("rerun {entity}: {reason}")]
    BadData { entity: String, reason: String },
    /// The rerun SDK refused a log call or a flush.
    #[error("rerun {entity}: {reason}")]
    Log { entity: String, reason: String },
}

/// A goal as it is shown; images in their message layout.
pub enum VizGoal<'a> {
    /// A goal photo.
    Image(VizImage<'a>),
    /// A hand-drawn sketch.
    Sketch(VizImage<'a>),
    /// An edge map.
    Edgemap(VizImage<'a>),
    /// An object or room name.
    Label(&'a str),
    /// A sound: mono or interleaved samples at `sample_rate` Hz.
    Audio {
        samples: &'a [f32],
        sample_rate: u32,
        channels: u16,
    },
}

/// What the agent decided at one step.
#[derive(Clone, Copy, Debug)]
pub struct VizStep {
    /// Action probabilities in policy order (STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT).
    pub probabilities: [f32; 4],
    /// The critic's value estimate.
    pub value: f32,
    /// The chosen action.
    pub action: Action,
}

/// A top-down view of an episode: a map image, the path so far and the goal, in map pixels.
pub struct VizTopDown<'a> {
    /// The map (e.g. occupancy rendered as rgb8 or mono8).
    pub map: VizImage<'a>,
    /// Agent positions so far, `[column, row]` in map pixels.
    pub trajectory: &'a [[f32; 2]],
    /// Goal position(s) in map pixels.
    pub goals: &'a [[f32; 2]],
}

/// A rerun recording: one per process run, shared by reference.
pub struct Viz {
    rec: rerun::RecordingStream,
    target: String,
}

impl Viz {
    /// Records into an `.rrd` file at `path` (created or truncated).
    pub fn save(path: impl AsRef<Path>) -> Result<Viz, VizError> {
        let path: PathBuf = path.as_ref().to_path_buf();
        let target = path.display().to_string();
        let rec = rerun::RecordingStreamBuilder::new("zsel")
            .save(&path)
            .map_err(|e| VizError::Open {
                target: target.clone(),
                reason: e.to_string(),
            })?;
        Ok(Viz { rec, target })
    }

    /// Streams to a running viewer (`rerun` started by the user) at `url`, default
    /// [`DEFAULT_VIEWER_URL`]. The connection is made in the background: no viewer, no error.
    pub fn connect(url: Option<&str>) -> Result<Viz, VizError> {
        let url = url.unwrap_or(DEFAULT_VIEWER_URL).to_string();
        let rec = rerun::RecordingStreamBuilder::new("zsel")
            .connect_grpc_opts(url.clone())
            .map_err(|e| VizError::Open {
                target: url.clone(),
                reason: e.to_string(),
            })?;
        Ok(Viz { rec, target: url })
    }

    /// The `--rerun` option's value: `connect` (default viewer), a `rerun+http://` URL, or
    /// an `.rrd` path.
    pub fn from_arg(arg: &str) -> Result<Viz, VizError> {
        if arg == "connect" {
            Viz::connect(None)
        } else if arg.starts_with("rerun+http://") || arg.starts_with("rerun+https://") {
            Viz::connect(Some(arg))
        } else if arg.ends_with(".rrd") {
            Viz::save(arg)
        } else {
            Err(VizError::Open {
                target: arg.to_string(),
                reason: "expected `connect`, a rerun+http:// URL or a path ending in .rrd"
                    .to_string(),
            })
        }
    }

    /// Where this recording goes (file path or viewer URL).
    pub fn target(&self) -> &str {
        &self.target
    }

    /// Sets the time of the following log calls: `step` (global step count) and `episode`.
    pub fn set_step(&self, episode: u64, step: u64) {
        self.rec.set_time_sequence(EPISODE_TIMELINE, episode as i64);
        self.rec.set_time_sequence(STEP_TIMELINE, step as i64);
    }

    /// Logs the camera frame (`camera`).
    pub fn log_frame(&self, frame: &VizImage<'_>) -> Result<(), VizError> {
        self.log("camera", &frame.rerun_image("camera")?)
    }

    /// Logs a goal under `goal/<modality>`; a new goal clears nothing, each modality keeps its
    /// latest goal.
    pub fn log_goal(&self, goal: &VizGoal<'_>) -> Result<(), VizError> {
        match goal {
            VizGoal::Image(img) => self.log("goal/image", &img.rerun_image("goal/image")?),
            VizGoal::Sketch(img) => self.log("goal/sketch", &img.rerun_image("goal/sketch")?),
            VizGoal::Edgemap(img) => self.log("goal/edgemap", &img.rerun_image("goal/edgemap")?),
            VizGoal::Label(label) => self.log(
                "goal/label",
                &rerun::TextDocument::from_markdown(format!("# Goal: {label}")),
            ),
            VizGoal::Audio {
                samples,
                sample_rate,
                channels,
            } => {
                let entity = "goal/audio";
                let mono = audio::mono(samples, *channels).map_err(|reason| bad(entity, reason))?;
                if mono.is_empty() || *sample_rate == 0 {
                    return Err(bad(
                        entity,
                        format!("{} samples at {sample_rate} Hz", mono.len()),
                    ));
                }
                let wave = audio::waveform(&mono, *sample_rate, 2000);
                self.log("goal/audio/waveform", &rerun::LineStrips2D::new([wave]))?;
                let spec = spectrogram(&mono, *sample_rate);
                let image = rerun::Image::from_l8(
                    spec.to_l8_image(),
                    [spec.frames as u32, spec.bins as u32],
                );
                self.log("goal/audio/spectrogram", &image)
            }
        }
    }

    /// Logs one policy step: each action's probability and the value as scalars, the
    /// distribution as a bar chart and the chosen action as text.
    pub fn log_step(&self, step: &VizStep) -> Result<(), VizError> {
        for (action, p) in Action::ALL.iter().zip(step.probabilities) {
            self.log(
                &format!("policy/probs/{}", action.name()),
                &rerun::Scalars::new([p as f64]),
            )?;
        }
        self.log("policy/value", &rerun::Scalars::new([step.value as f64]))?;
        self.log(
            "policy/distribution",
            &rerun::BarChart::new(step.probabilities.to_vec()),
        )?;
        self.log(
            "policy/action_id",
            &rerun::Scalars::new([step.action.id() as f64]),
        )?;
        self.log("policy/action", &rerun::TextLog::new(step.action.name()))
    }

    /// Logs the top-down map with the trajectory so far and the goal (`world/topdown/...`).
    pub fn log_topdown(&self, topdown: &VizTopDown<'_>) -> Result<(), VizError> {
        self.log_topdown_map(&topdown.map)?;
        self.log_topdown_path(topdown.trajectory, topdown.goals)
    }

    /// Logs only the map image (`world/topdown/map`): once per episode, so the per-step
    /// updates of [`Viz::log_topdown_path`] do not repeat the raster.
    pub fn log_topdown_map(&self, map: &VizImage<'_>) -> Result<(), VizError> {
        self.log("world/topdown/map", &map.rerun_image("world/topdown/map")?)
    }

    /// Logs the trajectory so far, the agent (its last point) and the goal(s), in map pixels.
    pub fn log_topdown_path(
        &self,
        trajectory: &[[f32; 2]],
        goals: &[[f32; 2]],
    ) -> Result<(), VizError> {
        let path: Vec<[f32; 2]> = trajectory.to_vec();
        self.log(
            "world/topdown/trajectory",
            &rerun::LineStrips2D::new([path]).with_colors([rerun::Color::from_rgb(30, 144, 255)]),
        )?;
        if let Some(&agent) = trajectory.last() {
            self.log(
                "world/topdown/agent",
                &rerun::Points2D::new([agent])
                    .with_radii([3.0])
                    .with_colors([rerun::Color::from_rgb(30, 144, 255)]),
            )?;
        }
        self.log(
            "world/topdown/goal",
            &rerun::Points2D::new(goals.to_vec())
                .with_radii([4.0])
                .with_colors([rerun::Color::from_rgb(220, 40, 40)]),
        )
    }

    /// Logs an episode's metrics (`episode/metrics/<name>` on the episode timeline) and a
    /// one-line summary; `metrics` are (name, value) pairs such as ("spl", 0.8).
    pub fn log_episode_metrics(
        &self,
        episode: u64,
        metrics: &[(&str, f64)],
    ) -> Result<(), VizError> {
        self.rec.set_time_sequence(EPISODE_TIMELINE, episode as i64);
        let mut line = format!("episode {episode}:");
        for (name, value) in metrics {
            if name.is_empty() || name.contains('/') {
                return Err(bad(
                    "episode/metrics",
                    format!("metric name {name:?} must be non-empty without '/'"),
                ));
            }
            self.log(
                &format!("episode/metrics/{name}"),
                &rerun::Scalars::new([*value]),
            )?;
            line.push_str(&format!(" {name}={value:.3}"));
        }
        self.log("episode/summary", &rerun::TextLog::new(line))
    }

    /// Sends everything logged so far (to the file or the viewer) and waits for it.
    pub fn flush(&self) -> Result<(), VizError> {
        self.rec.flush_blocking().map_err(|e| VizError::Log {
            entity: self.target.clone(),
            reason: e.to_string(),
        })
    }

    /// Flushes and closes the recording (an `.rrd` is complete afterwards).
    pub fn finish(self) -> Result<(), VizError> {
        self.flush()?;
        self.rec.disconnect();
        Ok(())
    }

    fn log(&self, entity: &str, archetype: &impl rerun::AsComponents) -> Result<(), VizError> {
        self.rec.log(entity, archetype).map_err(|e| VizError::Log {
            entity: entity.to_string(),
            reason: e.to_string(),
        })
    }
}

impl Drop for Viz {
    /// A dropped recording still flushes what it holds.
    fn drop(&mut self) {
        let _ = self.rec.flush_blocking();
    }
}

fn bad(entity: &str, reason: impl Into<String>) -> VizError {
    VizError::BadData {
        entity: entity.to_string(),
        reason: reason.into(),
    }
}

#[cfg(test)]
mod tests;
