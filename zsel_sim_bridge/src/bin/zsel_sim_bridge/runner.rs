//! The episode loop on DDS: publish the goal, wait until the navigation node accepts it, then
//! pace frames and actions — lockstep (each action answers one frame and yields the next,
//! unanswered frames are resent) or real time (frames at a fixed rate, actions executed as
//! they arrive) — and publish EpisodeInfo, the pose and EpisodeResult.

use super::config::{Mode, SimConfig};
use super::convert::{camera_image, goal_message, pose_message, GoalOut, StampClock};
use super::report::EpisodeRecord;
use super::taps::{Taps, RESULT_QOS};
use anyhow::{anyhow, bail, Result};
use futures::stream::{FusedStream, Stream, StreamExt};
use futures::{select, FutureExt};
use ros2_client::Publisher;
use std::collections::HashSet;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zsel_msgs::builtin_interfaces::Time;
use zsel_msgs::geometry_msgs::PoseStamped;
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::std_msgs::{self, Header};
use zsel_msgs::{
    Action, AudioClip, EpisodeInfo, EpisodeResult, GoalModality, NavAction, NavStatus, RosMessage,
};
use zsel_record::bag::Qos;
use zsel_sim_bridge::env::{Env, StepInfo};
use zsel_sim_bridge::render::FrameMut;
use zsel_sim_bridge::task::{Episode, EpisodeGoal};

/// The simulator node's publishers.
pub struct Topics {
    pub camera: Publisher<Image>,
    pub pose: Publisher<PoseStamped>,
    pub goal_image: Publisher<Image>,
    pub goal_sketch: Publisher<Image>,
    pub goal_edgemap: Publisher<Image>,
    pub goal_label: Publisher<std_msgs::String>,
    pub goal_audio: Publisher<AudioClip>,
    pub info: Publisher<EpisodeInfo>,
    pub result: Publisher<EpisodeResult>,
}

/// Records `msg` on `topic` with `qos` (when recording), then publishes it.
fn publish<M: RosMessage>(taps: &mut Taps, p: &Publisher<M>, msg: M, topic: &str, qos: &Qos) {
    taps.record(topic, &msg, qos);
    if let Err(e) = p.publish(msg) {
        eprintln!("zsel_sim_bridge: publishing on {topic} failed: {e}");
    }
}

/// What arrived while waiting.
pub enum Event {
    Action(NavAction),
    Status(NavStatus),
    /// The deadline passed (or a shutdown was requested).
    Timeout,
}

type MsgStream<'a, M> = Pin<Box<dyn FusedStream<Item = M> + 'a>>;

/// The node's answers: actions and statuses, with the latest status kept.
pub struct Inbox<'a> {
    actions: MsgStream<'a, NavAction>,
    statuses: MsgStream<'a, NavStatus>,
    /// The last status received.
    pub last_status: Option<NavStatus>,
}

fn messages<'a, M: 'a>(
    s: impl Stream<Item = ros2_client::ReadResult<(M, ros2_client::MessageInfo)>> + 'a,
) -> MsgStream<'a, M> {
    Box::pin(
        s.filter_map(|r| async move { r.ok().map(|(m, _)| m) })
            .fuse(),
    )
}

impl<'a> Inbox<'a> {
    /// Reads these streams.
    pub fn new(
        actions: impl Stream<Item = ros2_client::ReadResult<(NavAction, ros2_client::MessageInfo)>> + 'a,
        statuses: impl Stream<Item = ros2_client::ReadResult<(NavStatus, ros2_client::MessageInfo)>>
            + 'a,
    ) -> Inbox<'a> {
        Inbox {
            actions: messages(actions),
            statuses: messages(statuses),
            last_status: None,
        }
    }

    /// The next action or status before `deadline` (at most 100 ms, so shutdowns are seen).
    pub async fn next(&mut self, deadline: Instant) -> Event {
        let until = deadline.min(Instant::now() + Duration::from_millis(100));
        let mut timer = FutureExt::fuse(smol::Timer::at(until));
        select! {
            a = self.actions.next() => match a { Some(a) => Event::Action(a), None => Event::Timeout },
            s = self.statuses.next() => match s {
                Some(s) => { self.last_status = Some(s.clone()); Event::Status(s) }
                None => Event::Timeout,
            },
            _ = timer => Event::Timeout,
        }
    }
}

/// Runs episodes one after the other.
pub struct Runner<'a> {
    env: Env,
    topics: &'a Topics,
    inbox: Inbox<'a>,
    config: &'a SimConfig,
    clock: StampClock,
    shutdown: Arc<AtomicBool>,
    rgb: Vec<u8>,
    taps: Taps,
}

/// How an episode went on the wire.
#[derive(Default)]
struct Pace {
    frames: u32,
    actions: u32,
    resent: u32,
    action_ms: Vec<f64>,
    collisions: u32,
    last: Option<StepInfo>,
    stopped: bool,
}

impl<'a> Runner<'a> {
    /// A runner over `env` publishing on `topics` and reading `inbox`.
    pub fn new(
        env: Env,
        topics: &'a Topics,
        inbox: Inbox<'a>,
        config: &'a SimConfig,
        shutdown: Arc<AtomicBool>,
        taps: Taps,
    ) -> Runner<'a> {
        let rgb = vec![0; config.width * config.height * 3];
        Runner {
            env,
            topics,
            inbox,
            config,
            clock: StampClock::default(),
            shutdown,
            rgb,
            taps,
        }
    }

    /// Finishes the recording and the rerun log (call once, after the last episode).
    pub fn finish_taps(&mut self) {
        self.taps.finish();
    }

    /// The next action or status from the inbox (see [`Inbox::next`]), recorded as received.
    async fn next_event(&mut self, deadline: Instant) -> Event {
        let event = self.inbox.next(deadline).await;
        match &event {
            Event::Action(a) => self.taps.record("action", a, &Qos::DEFAULT),
            Event::Status(s) => self.taps.record("status", s, &Qos::DEFAULT),
            Event::Timeout => {}
        }
        event
    }

    fn stopping(&self) -> bool {
        self.shutdown.load(Ordering::SeqCst)
    }

    /// Waits until the navigation node has said something on `status`.
    pub async fn wait_for_node(&mut self) -> Result<NavStatus> {
        let deadline = Instant::now() + self.config.node_timeout;
        while Instant::now() < deadline && !self.stopping() {
            if let Event::Status(s) = self.next_event(deadline).await {
                return Ok(s);
            }
        }
        bail!(
            "no navigation node answered on status within {:.0} s (is zsel_node running on the same ROS_DOMAIN_ID?)",
            self.config.node_timeout.as_secs_f64()
        )
    }

    fn publish_frame(&mut self, stamp: Time) {
        let img = camera_image(
            &self.rgb,
            self.config.width,
            self.config.height,
            stamp,
            &self.config.frame_id,
        );
        self.taps.frame(&img);
        publish(
            &mut self.taps,
            &self.topics.camera,
            img,
            "camera/image_raw",
            &Qos::SENSOR_DATA,
        );
    }

    fn publish_pose(&mut self, stamp: Time) {
        if let Some(p) = self.env.pose() {
            let msg = PoseStamped {
                header: Header::new(stamp, "map"),
                pose: pose_message(&p),
            };
            publish(
                &mut self.taps,
                &self.topics.pose,
                msg,
                "pose",
                &Qos::DEFAULT,
            );
        }
    }

    /// Runs one episode; failures of the episode (not of the run) are recorded in it.
    pub async fn run_episode(&mut self, index: u32, episode: &Episode) -> Result<EpisodeRecord> {
        let mut frame = std::mem::take(&mut self.rgb);
        let goal = self.env.reset(
            episode,
            FrameMut {
                rgb: &mut frame,
                depth: None,
                semantic: None,
            },
        );
        self.rgb = frame;
        let goal = goal?;
        let modality = goal.modality();
        let stamp = self.clock.next();
        let info = EpisodeInfo {
            header: Header::new(stamp, "map"),
            index,
            episode_id: episode.episode_id.clone(),
            scene: episode.scene_seed.to_string(),
            task: episode.task.name().to_string(),
            goal_modality: modality.name().to_string(),
            goal: describe_goal(episode, self.env.goal_heading()),
            start_pose: pose_message(&episode.start),
            start_distance: episode.geodesic_distance,
            max_steps: episode.max_steps,
        };
        publish(
            &mut self.taps,
            &self.topics.info,
            info.clone(),
            "episode/info",
            &Qos::LATCHED,
        );
        let before = self.inbox.last_status.as_ref().map_or(0, |s| s.goal_id);
        let goal = goal_message(&goal, Header::new(stamp, &self.config.frame_id));
        self.taps.episode_start(index, &self.env, &goal, modality);
        self.publish_goal(goal, modality);
        let mut pace = Pace::default();
        let aborted = match self.wait_for_goal(before).await {
            Err(e) => Some(format!("{e:#}")),
            Ok(()) => match self.config.mode {
                Mode::Lockstep => self
                    .lockstep(&mut pace)
                    .await
                    .err()
                    .map(|e| format!("{e:#}")),
                Mode::Realtime { rate } => self
                    .realtime(rate, &mut pace)
                    .await
                    .err()
                    .map(|e| format!("{e:#}")),
            },
        };
        let result = self.result(&info, &pace, aborted);
        self.taps.episode_end(&result);
        publish(
            &mut self.taps,
            &self.topics.result,
            result.clone(),
            "episode/result",
            &RESULT_QOS,
        );
        let mean_ms = if pace.action_ms.is_empty() {
            0.0
        } else {
            pace.action_ms.iter().sum::<f64>() / pace.action_ms.len() as f64
        };
        Ok(EpisodeRecord::new(
            &result,
            pace.frames,
            pace.actions,
            pace.resent,
            mean_ms,
        ))
    }

    fn publish_goal(&mut self, goal: GoalOut, modality: GoalModality) {
        let (t, taps, q) = (self.topics, &mut self.taps, &Qos::LATCHED);
        match (goal, modality) {
            (GoalOut::Image(img), GoalModality::Sketch) => {
                publish(taps, &t.goal_sketch, img, "goal/sketch", q)
            }
            (GoalOut::Image(img), GoalModality::Edgemap) => {
                publish(taps, &t.goal_edgemap, img, "goal/edgemap", q)
            }
            (GoalOut::Image(img), _) => publish(taps, &t.goal_image, img, "goal/image", q),
            (GoalOut::Label(s), _) => publish(taps, &t.goal_label, s, "goal/label", q),
            (GoalOut::Audio(a), _) => publish(taps, &t.goal_audio, a, "goal/audio", q),
        }
    }

    /// Waits for a status whose goal counter passed `before`: the node took the goal.
    async fn wait_for_goal(&mut self, before: u32) -> Result<()> {
        let deadline = Instant::now() + self.config.goal_timeout;
        while Instant::now() < deadline {
            if self.stopping() {
                bail!("shut down");
            }
            if let Event::Status(s) = self.next_event(deadline).await {
                if s.goal_id > before {
                    return Ok(());
                }
            }
        }
        let last = self
            .inbox
            .last_status
            .as_ref()
            .map(|s| s.message.clone())
            .unwrap_or_default();
        bail!("the navigation node did not accept the goal within {:.0} s (its last status: {last:?})", self.config.goal_timeout.as_secs_f64())
    }

    fn execute(&mut self, a: &NavAction, pace: &mut Pace) -> Result<bool> {
        let action = Action::from_id(a.action)
            .ok_or_else(|| anyhow!("action id {} is not an action", a.action))?;
        let mut frame = std::mem::take(&mut self.rgb);
        let info = self.env.step(
            action,
            FrameMut {
                rgb: &mut frame,
                depth: None,
                semantic: None,
            },
        );
        self.rgb = frame;
        let info = info?;
        pace.actions += 1;
        pace.collisions += info.collided as u32;
        pace.stopped = action == Action::Stop;
        pace.last = Some(info);
        let stamp = self.clock.next();
        self.publish_pose(stamp);
        self.taps.moved(&self.env);
        Ok(info.done)
    }

    /// One action per frame: publish, wait for the answer (resending it if late), step.
    async fn lockstep(&mut self, pace: &mut Pace) -> Result<()> {
        loop {
            let stamp = self.clock.next();
            self.publish_frame(stamp);
            pace.frames += 1;
            let sent = Instant::now();
            let give_up = sent + self.config.action_timeout;
            let mut resend_at = sent + self.config.resend_timeout;
            let answer = loop {
                if self.stopping() {
                    bail!("shut down");
                }
                match self.next_event(resend_at.min(give_up)).await {
                    Event::Action(a) if a.header.stamp == stamp => break a,
                    Event::Action(_) | Event::Status(_) => {}
                    Event::Timeout => {
                        let now = Instant::now();
                        if now >= give_up {
                            bail!(
                                "no action for frame {} within {:.0} s",
                                pace.frames,
                                self.config.action_timeout.as_secs_f64()
                            );
                        }
                        if now >= resend_at {
                            self.publish_frame(stamp);
                            pace.resent += 1;
                            resend_at = now + self.config.resend_timeout;
                        }
                    }
                }
            };
            pace.action_ms.push(sent.elapsed().as_secs_f64() * 1e3);
            if self.execute(&answer, pace)? {
                return Ok(());
            }
        }
    }

    /// Frames at `rate` Hz; each action answering one of this episode's frames is executed
    /// once, when it arrives.
    async fn realtime(&mut self, rate: f64, pace: &mut Pace) -> Result<()> {
        let period = Duration::from_secs_f64(1.0 / rate);
        let mut next_frame = Instant::now();
        let mut sent: std::collections::HashMap<Time, Instant> = Default::default();
        let mut answered: HashSet<Time> = HashSet::new();
        let mut last_action = Instant::now();
        loop {
            if self.stopping() {
                bail!("shut down");
            }
            let now = Instant::now();
            if now >= next_frame {
                let stamp = self.clock.next();
                self.publish_frame(stamp);
                sent.insert(stamp, now);
                pace.frames += 1;
                next_frame += period;
                if next_frame < now {
                    next_frame = now + period; // fell behind: keep the rate, skip the backlog
                }
            }
            if now.duration_since(last_action) > self.config.action_timeout {
                bail!(
                    "no action within {:.0} s",
                    self.config.action_timeout.as_secs_f64()
                );
            }
            if let Event::Action(a) = self.next_event(next_frame).await {
                let Some(t) = sent.get(&a.header.stamp) else {
                    continue;
                };
                if !answered.insert(a.header.stamp) {
                    continue;
                }
                pace.action_ms.push(t.elapsed().as_secs_f64() * 1e3);
                last_action = Instant::now();
                if self.execute(&a, pace)? {
                    return Ok(());
                }
            }
        }
    }

    fn result(&self, info: &EpisodeInfo, pace: &Pace, aborted: Option<String>) -> EpisodeResult {
        let base = EpisodeResult {
            header: Header::new(Time::now(), "map"),
            index: info.index,
            episode_id: info.episode_id.clone(),
            scene: info.scene.clone(),
            task: info.task.clone(),
            goal_modality: info.goal_modality.clone(),
            goal: info.goal.clone(),
            stopped: pace.stopped,
            collisions: pace.collisions,
            steps: pace.actions,
            distance_to_goal: pace
                .last
                .map_or(info.start_distance, |s| s.state.distance_to_goal),
            ..EpisodeResult::default()
        };
        match (aborted, self.env.result()) {
            (None, Some(m)) => EpisodeResult {
                success: m.success,
                spl: m.spl,
                soft_spl: m.soft_spl,
                steps: m.steps,
                path_length: m.path_length,
                distance_to_goal: m.distance_to_goal,
                ..base
            },
            (aborted, _) => EpisodeResult {
                message: aborted.unwrap_or_else(|| "episode did not finish".into()),
                ..base
            },
        }
    }
}

/// The goal in words, for EpisodeInfo and the per-episode lines.
fn describe_goal(episode: &Episode, heading: Option<f32>) -> String {
    match episode.goal {
        EpisodeGoal::Pose { position } => format!(
            "view from ({:.2}, {:.2}) heading {:.0} deg",
            position.x,
            position.y,
            heading.unwrap_or(0.0).to_degrees()
        ),
        EpisodeGoal::Object { category } => category.name().to_string(),
        EpisodeGoal::Room { room_type } => room_type.name().to_string(),
    }
}
