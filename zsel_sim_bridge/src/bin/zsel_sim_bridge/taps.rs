//! The simulator node's optional side channels, beside the episode loop and never steering it:
//! a rosbag2-compatible recording of every message published and received (`--record`), and
//! rerun logging of the camera frame, the goal, a top-down map with trajectory and goal, and
//! per-episode metrics (`--rerun`). A failing tap is reported once.

use anyhow::{Context as _, Result};
use std::path::Path;
use zsel_msgs::ros::TopicNames;
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::{EpisodeResult, GoalModality, RosMessage};
use zsel_record::bag::{BagTap, History, Qos, Reliability, Shutdown};
use zsel_sim_bridge::env::Env;

use super::convert::GoalOut;

/// QoS of `episode/result`: reliable, volatile, keep last 100 (a late reader gets every result
/// of a short run).
pub const RESULT_QOS: Qos = Qos {
    reliability: Reliability::Reliable,
    history: History::KeepLast(100),
    ..Qos::DEFAULT
};

/// Recording and visualization handles (each optional).
pub struct Taps {
    names: TopicNames,
    bag: BagTap,
    #[cfg(feature = "rerun")]
    viz: Option<view::SimViz>,
}

impl Taps {
    /// Opens the taps asked for: `record` an .mcap path; `rerun` an .rrd path, `connect` or a
    /// viewer URL. The bag is finished on Ctrl-C/SIGTERM through `shutdown`; topics are
    /// recorded under their resolved names (`names`).
    pub fn open(
        names: TopicNames,
        record: Option<&Path>,
        rerun: Option<&str>,
        shutdown: &Shutdown,
    ) -> Result<Taps> {
        let mut taps = Taps {
            names,
            bag: BagTap::new("zsel_sim_bridge"),
            #[cfg(feature = "rerun")]
            viz: None,
        };
        if let Some(path) = record {
            taps.bag
                .start(path, shutdown)
                .with_context(|| format!("--record {}", path.display()))?;
        }
        if let Some(target) = rerun {
            #[cfg(feature = "rerun")]
            {
                let viz = zsel_record::viz::Viz::from_arg(target)
                    .with_context(|| format!("--rerun {target}"))?;
                taps.viz = Some(view::SimViz::new(viz));
            }
            #[cfg(not(feature = "rerun"))]
            anyhow::bail!(
                "--rerun {target}: this zsel_sim_bridge was built without the rerun feature"
            );
        }
        Ok(taps)
    }

    /// Records a message on `topic` (relative name; published or received) with its QoS.
    pub fn record<M: RosMessage>(&mut self, topic: &str, msg: &M, qos: &Qos) {
        if self.bag.is_recording() {
            // The name the topic is on the wire (remapped, absolute), as ros_name gives it.
            let name = self.names.absolute(&self.names.resolve(topic));
            self.bag.record(&name, msg, qos);
        }
    }

    /// A new episode started in `env` (index `episode`): shows its map, goal and start.
    pub fn episode_start(&mut self, episode: u32, env: &Env, goal: &GoalOut, m: GoalModality) {
        #[cfg(feature = "rerun")]
        if let Some(viz) = &mut self.viz {
            if let Err(e) = viz.episode_start(episode, env, goal, m) {
                self.bag.report_failure("rerun logging", e);
            }
        }
        #[cfg(not(feature = "rerun"))]
        let _ = (episode, env, goal, m);
    }

    /// A camera frame was published.
    pub fn frame(&mut self, frame: &Image) {
        #[cfg(feature = "rerun")]
        if let Some(viz) = &mut self.viz {
            if let Err(e) = viz.frame(frame) {
                self.bag.report_failure("rerun logging", e);
            }
        }
        #[cfg(not(feature = "rerun"))]
        let _ = frame;
    }

    /// The agent moved: extends the trajectory on the top-down map.
    pub fn moved(&mut self, env: &Env) {
        #[cfg(feature = "rerun")]
        if let Some(viz) = &mut self.viz {
            if let Err(e) = viz.moved(env) {
                self.bag.report_failure("rerun logging", e);
            }
        }
        #[cfg(not(feature = "rerun"))]
        let _ = env;
    }

    /// An episode ended with `result`: logs its metrics.
    pub fn episode_end(&mut self, result: &EpisodeResult) {
        #[cfg(feature = "rerun")]
        if let Some(viz) = &mut self.viz {
            if let Err(e) = viz.episode_end(result) {
                self.bag.report_failure("rerun logging", e);
            }
        }
        #[cfg(not(feature = "rerun"))]
        let _ = result;
    }

    /// Finishes the bag and flushes rerun (the signal handler also finishes the bag).
    pub fn finish(&mut self) {
        self.bag.finish();
        #[cfg(feature = "rerun")]
        if let Some(viz) = self.viz.take() {
            if let Err(e) = viz.finish() {
                eprintln!("zsel_sim_bridge: rerun: {e}");
            }
        }
    }
}

#[cfg(feature = "rerun")]
mod view {
    //! What the simulator shows in rerun, on the `episode` and `step` timelines.

    use super::GoalOut;
    use zsel_msgs::sensor_msgs::Image;
    use zsel_msgs::{EpisodeResult, GoalModality};
    use zsel_record::viz::{Viz, VizError, VizGoal, VizImage};
    use zsel_sim_bridge::env::Env;
    use zsel_sim_bridge::export::TopDownMap;
    use zsel_sim_bridge::task::EpisodeGoal;

    /// Map resolution: a 10 m house is a 200-pixel image.
    const MAP_PX_PER_M: f32 = 20.0;
    /// At most this many goal-region points are drawn (ObjectNav/RoomNav regions are cells).
    const MAX_GOAL_POINTS: usize = 256;

    /// The rerun recording and the current episode's map state.
    pub struct SimViz {
        viz: Viz,
        map: Option<TopDownMap>,
        trajectory: Vec<[f32; 2]>,
        goals: Vec<[f32; 2]>,
        episode: u64,
        step: u64,
    }

    impl SimViz {
        pub fn new(viz: Viz) -> SimViz {
            SimViz {
                viz,
                map: None,
                trajectory: Vec::new(),
                goals: Vec::new(),
                episode: 0,
                step: 0,
            }
        }

        pub fn episode_start(
            &mut self,
            episode: u32,
            env: &Env,
            goal: &GoalOut,
            modality: GoalModality,
        ) -> Result<(), VizError> {
            self.episode = episode as u64;
            self.viz.set_step(self.episode, self.step);
            let shown = match goal {
                GoalOut::Image(img) => match modality {
                    GoalModality::Sketch => VizGoal::Sketch(VizImage::from(img)),
                    GoalModality::Edgemap => VizGoal::Edgemap(VizImage::from(img)),
                    _ => VizGoal::Image(VizImage::from(img)),
                },
                GoalOut::Label(s) => VizGoal::Label(&s.data),
                GoalOut::Audio(a) => VizGoal::Audio {
                    samples: &a.samples,
                    sample_rate: a.sample_rate,
                    channels: a.channels,
                },
            };
            self.viz.log_goal(&shown)?;
            self.map = env
                .world()
                .map(|w| TopDownMap::new(&w.scene, Some(&w.grid), MAP_PX_PER_M));
            self.trajectory.clear();
            self.goals.clear();
            let Some(map) = &self.map else {
                return Ok(());
            };
            if let Some(target) = env.target() {
                match target.goal {
                    EpisodeGoal::Pose { position } => self.goals.push(px(map, position)),
                    _ => {
                        let stride = target.region.len().div_ceil(MAX_GOAL_POINTS).max(1);
                        self.goals
                            .extend(target.region.iter().step_by(stride).map(|&p| px(map, p)));
                    }
                }
            }
            self.viz.log_topdown_map(&VizImage::rgb8(
                map.width as u32,
                map.height as u32,
                &map.rgb,
            ))?;
            self.moved(env)
        }

        pub fn frame(&mut self, frame: &Image) -> Result<(), VizError> {
            self.step += 1;
            self.viz.set_step(self.episode, self.step);
            self.viz.log_frame(&VizImage::from(frame))
        }

        pub fn moved(&mut self, env: &Env) -> Result<(), VizError> {
            let (Some(map), Some(pose)) = (&self.map, env.pose()) else {
                return Ok(());
            };
            self.trajectory.push(px(map, pose.position));
            self.viz.log_topdown_path(&self.trajectory, &self.goals)
        }

        pub fn episode_end(&mut self, r: &EpisodeResult) -> Result<(), VizError> {
            self.viz.log_episode_metrics(
                self.episode,
                &[
                    ("success", r.success as u8 as f64),
                    ("spl", r.spl as f64),
                    ("soft_spl", r.soft_spl as f64),
                    ("steps", r.steps as f64),
                    ("path_length", r.path_length as f64),
                    ("distance_to_goal", r.distance_to_goal as f64),
                    ("collisions", r.collisions as f64),
                ],
            )
        }

        pub fn finish(self) -> Result<(), VizError> {
            self.viz.finish()
        }
    }

    fn px(map: &TopDownMap, p: glam::Vec2) -> [f32; 2] {
        let (x, y) = map.pixel(p);
        [x, y]
    }
}
