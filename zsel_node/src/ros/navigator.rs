//! The navigation node's behaviour without DDS: goals start episodes, each camera frame gets
//! one action, STOP idles until the next goal, bad input is refused with a status message,
//! and a silent camera raises ERROR (and stops the base). The DDS layer only moves messages.

use super::config::{CmdVelConfig, NavConfig};
use super::convert::{audio_goal, frame_from_image, image_goal, label_goal, nav_action};
use crate::agent::{ActionSelection, Agent};
use crate::goal::Goal;
use anyhow::Result;
use std::time::Instant;
use zsel_msgs::builtin_interfaces::Time;
use zsel_msgs::geometry_msgs::{Twist, Vector3};
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::std_msgs::Header;
use zsel_msgs::{Action, AudioClip, GoalModality, NavAction, NavState, NavStatus};

/// Where the current episode is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// No goal yet.
    Idle,
    /// Acting on every frame.
    Navigating,
    /// The policy chose STOP.
    Stopped,
    /// The last goal was refused; frames are ignored until a good one arrives.
    Refused,
}

/// What the node should publish after an event.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Output {
    /// The action answering a frame.
    pub action: Option<NavAction>,
    /// A velocity command for a real base (only with cmd_vel enabled).
    pub cmd_vel: Option<Twist>,
    /// A status message (on changes, refusals and periodically).
    pub status: Option<NavStatus>,
}

/// A goal message as it arrived, by topic.
#[derive(Clone, Copy, Debug)]
pub enum GoalMsg<'a> {
    /// `goal/image`, `goal/sketch` or `goal/edgemap`.
    Image(GoalModality, &'a Image),
    /// `goal/label`.
    Label(&'a str),
    /// `goal/audio`.
    Audio(&'a AudioClip),
}

impl<'a> GoalMsg<'a> {
    /// The goal's modality.
    pub fn modality(&self) -> GoalModality {
        match self {
            GoalMsg::Image(m, _) => *m,
            GoalMsg::Label(_) => GoalModality::Label,
            GoalMsg::Audio(_) => GoalModality::Audio,
        }
    }

    fn to_goal(self) -> Result<Goal<'a>> {
        match self {
            GoalMsg::Image(m, img) => image_goal(m, img),
            GoalMsg::Label(text) => label_goal(text),
            GoalMsg::Audio(clip) => audio_goal(clip),
        }
    }
}

/// The node's state machine around the agent.
pub struct Navigator {
    agent: Agent,
    config: NavConfig,
    phase: Phase,
    enabled: bool,
    modality: Option<GoalModality>,
    goal_id: u32,
    inference_ms: f32,
    message: String,
    started: Instant,
    last_frame: Option<Instant>,
    camera_silent: bool,
    last_status: Option<Instant>,
    /// The last frame acted on and the action sent for it (a resent frame gets it again).
    last_answer: Option<(Header, NavAction)>,
    /// When the velocity of the last action runs out.
    motion_until: Option<Instant>,
    frames_ignored: u64,
}

impl Navigator {
    /// A navigator driving `agent` with `config`; `now` starts the camera watchdog.
    pub fn new(mut agent: Agent, config: NavConfig, now: Instant) -> Navigator {
        agent.set_selection(config.selection);
        let enabled = config.enabled;
        Navigator {
            agent,
            config,
            phase: Phase::Idle,
            enabled,
            modality: None,
            goal_id: 0,
            inference_ms: 0.0,
            message: "waiting for a goal".into(),
            started: now,
            last_frame: None,
            camera_silent: false,
            last_status: None,
            last_answer: None,
            motion_until: None,
            frames_ignored: 0,
        }
    }

    /// The state reported on `status`.
    pub fn state(&self) -> NavState {
        if self.camera_silent || self.phase == Phase::Refused {
            return NavState::Error;
        }
        match self.phase {
            Phase::Idle => NavState::Idle,
            Phase::Navigating => NavState::Navigating,
            Phase::Stopped => NavState::Stopped,
            Phase::Refused => NavState::Error,
        }
    }

    /// The current status message.
    pub fn status(&self) -> NavStatus {
        NavStatus {
            header: Header::new(Time::now(), ""),
            state: self.state() as u8,
            goal_modality: self
                .modality
                .map(|m| m.name().to_string())
                .unwrap_or_default(),
            goal_id: self.goal_id,
            steps: self.agent.episode_steps() as u32,
            inference_ms: self.inference_ms,
            message: self.message.clone(),
        }
    }

    /// Frames that arrived while there was nothing to do (no goal, after STOP, disabled).
    pub fn frames_ignored(&self) -> u64 {
        self.frames_ignored
    }

    /// Goals accepted so far.
    pub fn goal_id(&self) -> u32 {
        self.goal_id
    }

    /// The agent (e.g. for its resolution or modalities).
    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    fn emit(&mut self, now: Instant, mut out: Output) -> Output {
        out.status = Some(self.status());
        self.last_status = Some(now);
        out
    }

    fn stop_base(&mut self) -> Option<Twist> {
        self.motion_until = None;
        self.config.cmd_vel.map(|_| Twist::default())
    }

    /// A goal arrived: a good one starts a new episode with its modality's encoder; a bad
    /// one ends the current episode (the robot must not keep chasing an old goal) with ERROR.
    pub fn on_goal(&mut self, goal: GoalMsg, now: Instant) -> Output {
        let modality = goal.modality();
        let topic = format!("goal/{}", modality.name());
        let started = Instant::now();
        match goal.to_goal().and_then(|g| self.agent.reset(&g)) {
            Ok(()) => {
                self.goal_id += 1;
                self.phase = Phase::Navigating;
                self.modality = Some(modality);
                self.last_answer = None;
                self.message = format!(
                    "goal {} accepted on {topic} (encoded in {:.1} ms)",
                    self.goal_id,
                    started.elapsed().as_secs_f64() * 1e3
                );
                if self.camera_silent {
                    self.message
                        .push_str(&format!("; {}", self.silence_note(now)));
                }
                self.emit(now, Output::default())
            }
            Err(e) => {
                self.phase = Phase::Refused;
                self.modality = None;
                self.last_answer = None;
                self.message = format!("refused goal on {topic}: {e:#}");
                let cmd_vel = self.stop_base();
                self.emit(
                    now,
                    Output {
                        cmd_vel,
                        ..Output::default()
                    },
                )
            }
        }
    }

    /// A camera frame arrived: while navigating (and enabled) the agent answers it.
    pub fn on_frame(&mut self, image: &Image, now: Instant) -> Output {
        let first = self.last_frame.replace(now).is_none();
        let was_silent = std::mem::replace(&mut self.camera_silent, false);
        if was_silent {
            self.message = if first {
                "camera frames arrive"
            } else {
                "camera frames are back"
            }
            .into();
        }
        if self.phase != Phase::Navigating || !self.enabled {
            self.frames_ignored += 1;
            return if was_silent {
                self.emit(now, Output::default())
            } else {
                Output::default()
            };
        }
        if let Some((header, action)) = &self.last_answer {
            if *header == image.header {
                // The same frame again (a lockstep simulator resends when an answer is late).
                return Output {
                    action: Some(action.clone()),
                    ..Output::default()
                };
            }
        }
        let started = Instant::now();
        let step = match frame_from_image(image).and_then(|f| self.agent.step(&f)) {
            Ok(step) => step,
            Err(e) => {
                self.message = format!("refused frame on camera/image_raw: {e:#}");
                return self.emit(now, Output::default());
            }
        };
        self.inference_ms = (started.elapsed().as_secs_f64() * 1e3) as f32;
        let modality = self.modality.expect("navigating implies a goal");
        let action = nav_action(
            &image.header,
            &step,
            self.agent.episode_steps() as u32,
            modality,
        );
        self.last_answer = Some((image.header.clone(), action.clone()));
        let cmd_vel = self.config.cmd_vel.map(|c| {
            self.motion_until = Some(now + c.action_duration);
            twist_for(step.action, &c)
        });
        let mut out = Output {
            action: Some(action),
            cmd_vel,
            status: None,
        };
        if step.action == Action::Stop {
            self.phase = Phase::Stopped;
            self.motion_until = None;
            self.message = format!(
                "goal {} reached: STOP after {} steps",
                self.goal_id,
                self.agent.episode_steps()
            );
            out = self.emit(now, out);
        } else if was_silent {
            out = self.emit(now, out);
        }
        out
    }

    /// Periodic work: the camera watchdog, the end of an action's motion, periodic status.
    pub fn on_tick(&mut self, now: Instant) -> Output {
        let mut out = Output::default();
        if let Some(until) = self.motion_until {
            if now >= until {
                out.cmd_vel = self.stop_base();
            }
        }
        let since = self.last_frame.unwrap_or(self.started);
        if !self.camera_silent && now.duration_since(since) >= self.config.camera_timeout {
            self.camera_silent = true;
            self.message = self.silence_note(now);
            if let Some(t) = self.stop_base() {
                out.cmd_vel = Some(t);
            }
            return self.emit(now, out);
        }
        let due = self
            .last_status
            .is_none_or(|t| now.duration_since(t) >= self.config.status_period);
        if due {
            if self.camera_silent && self.config.cmd_vel.is_some() {
                // Keep telling the base to stand still while the camera is silent.
                out.cmd_vel = Some(Twist::default());
            }
            self.message = if self.camera_silent {
                self.silence_note(now)
            } else {
                self.message.clone()
            };
            return self.emit(now, out);
        }
        out
    }

    fn silence_note(&self, now: Instant) -> String {
        match self.last_frame {
            Some(t) => format!(
                "no camera frame for {:.1} s",
                now.duration_since(t).as_secs_f64()
            ),
            None => format!(
                "no camera frame since start ({:.1} s)",
                now.duration_since(self.started).as_secs_f64()
            ),
        }
    }

    /// `ros2 param set enabled`: disabled, frames get no action and the base is stopped.
    pub fn set_enabled(&mut self, enabled: bool, now: Instant) -> Output {
        if enabled == self.enabled {
            return Output::default();
        }
        self.enabled = enabled;
        self.message = if enabled {
            "enabled".into()
        } else {
            "disabled (parameter enabled=false)".into()
        };
        let cmd_vel = if enabled { None } else { self.stop_base() };
        self.emit(
            now,
            Output {
                cmd_vel,
                ..Output::default()
            },
        )
    }

    /// `ros2 param set action_selection`.
    pub fn set_selection(&mut self, selection: ActionSelection) {
        if selection != self.agent.selection() {
            self.agent.set_selection(selection);
        }
    }

    /// The current action selection.
    pub fn selection(&self) -> ActionSelection {
        self.agent.selection()
    }
}

/// The base velocity that executes `action`.
pub fn twist_for(action: Action, c: &CmdVelConfig) -> Twist {
    let (linear, angular) = match action {
        Action::Stop => (0.0, 0.0),
        Action::MoveForward => (c.linear_speed, 0.0),
        Action::TurnLeft => (0.0, c.angular_speed),
        Action::TurnRight => (0.0, -c.angular_speed),
    };
    Twist {
        linear: Vector3 {
            x: linear,
            y: 0.0,
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: angular,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model_files::{Manifest, Model};
    use crate::nn::Kernels;
    use crate::ros::config::{declarations, NavConfig};
    use candle_core::Device;
    use std::time::Duration;
    use zsel_msgs::ros::Params;

    fn navigator(cmd_vel: bool) -> (Navigator, Instant) {
        let model = Model::init(Manifest::reference(64), 3, Kernels::Stock, &Device::Cpu).unwrap();
        let mut config = NavConfig::from_params(&Params::new(declarations())).unwrap();
        if cmd_vel {
            config.cmd_vel = Some(CmdVelConfig {
                linear_speed: 0.25,
                angular_speed: 0.5,
                action_duration: Duration::from_millis(500),
            });
        }
        let t0 = Instant::now();
        (
            Navigator::new(Agent::from_model(model).unwrap(), config, t0),
            t0,
        )
    }

    fn frame(sec: i32, encoding: &str) -> Image {
        let mut img = Image::rgb8(
            Header::new(Time { sec, nanosec: 0 }, "camera"),
            32,
            24,
            vec![90; 32 * 24 * 3],
        );
        img.encoding = encoding.into();
        img
    }

    fn state(out: &Output) -> NavState {
        out.status.as_ref().expect("a status").nav_state().unwrap()
    }

    #[test]
    fn frames_before_a_goal_are_ignored_and_each_frame_then_gets_one_action() {
        let (mut n, t0) = navigator(false);
        assert_eq!(n.on_frame(&frame(1, "rgb8"), t0), Output::default());
        assert_eq!(n.frames_ignored(), 1);
        let out = n.on_goal(GoalMsg::Label("sofa"), t0);
        assert_eq!(state(&out), NavState::Navigating);
        assert_eq!(out.status.unwrap().goal_id, 1);
        let mut steps = 0;
        for sec in 2..12 {
            let out = n.on_frame(&frame(sec, "rgb8"), t0);
            let Some(action) = out.action.clone() else {
                // After STOP frames are ignored until the next goal.
                assert_eq!(n.state(), NavState::Stopped);
                continue;
            };
            steps += 1;
            assert_eq!(
                action.header.stamp.sec, sec,
                "the action answers this frame"
            );
            assert_eq!(action.step, steps);
            assert_eq!(action.goal_modality, "label");
            assert!((action.probabilities.iter().sum::<f32>() - 1.0).abs() < 1e-4);
            if action.action == NavAction::STOP {
                assert_eq!(state(&out), NavState::Stopped);
            }
        }
        assert!(steps >= 1);
    }

    #[test]
    fn a_resent_frame_gets_the_same_action_without_a_new_step() {
        let (mut n, t0) = navigator(false);
        n.on_goal(GoalMsg::Label("tv"), t0);
        let a = n.on_frame(&frame(5, "rgb8"), t0).action.unwrap();
        if a.action == NavAction::STOP {
            return; // an untrained policy may stop at once; nothing more to check here
        }
        let again = n.on_frame(&frame(5, "rgb8"), t0).action.unwrap();
        assert_eq!(a, again);
        assert_eq!(n.agent().episode_steps(), 1);
    }

    #[test]
    fn malformed_input_is_refused_with_a_status_and_the_node_goes_on() {
        let (mut n, t0) = navigator(true);
        let out = n.on_goal(GoalMsg::Label("spaceship"), t0);
        assert_eq!(state(&out), NavState::Error);
        let msg = out.status.unwrap().message;
        assert!(
            msg.contains("goal/label") && msg.contains("spaceship") && msg.contains("potted plant"),
            "{msg}"
        );
        assert_eq!(out.cmd_vel, Some(Twist::default()));
        assert_eq!(n.goal_id(), 0);
        let nan = AudioClip {
            sample_rate: 16000,
            channels: 1,
            samples: vec![f32::NAN; 1600],
            ..AudioClip::default()
        };
        let msg = n.on_goal(GoalMsg::Audio(&nan), t0).status.unwrap().message;
        assert!(msg.contains("goal/audio") && msg.contains("NaN"), "{msg}");
        let empty = Image {
            width: 0,
            height: 0,
            step: 0,
            ..frame(0, "rgb8")
        };
        let msg = n
            .on_goal(GoalMsg::Image(GoalModality::Image, &empty), t0)
            .status
            .unwrap()
            .message;
        assert!(msg.contains("goal/image") && msg.contains("0x0"), "{msg}");
        // A good goal after bad ones works; then a bad frame is refused and the next is answered.
        assert_eq!(
            state(&n.on_goal(GoalMsg::Image(GoalModality::Sketch, &frame(0, "mono8")), t0)),
            NavState::Navigating,
            "a mono8 sketch is a good goal"
        );
        let ok = n.on_goal(GoalMsg::Image(GoalModality::Image, &frame(0, "bgr8")), t0);
        assert_eq!(state(&ok), NavState::Navigating);
        let out = n.on_frame(&frame(1, "yuv422"), t0);
        assert!(out.action.is_none());
        let msg = out.status.unwrap().message;
        assert!(
            msg.contains("camera/image_raw") && msg.contains("yuv422"),
            "{msg}"
        );
        let zero = Image {
            width: 0,
            height: 0,
            step: 0,
            data: vec![],
            ..frame(2, "rgb8")
        };
        assert!(n.on_frame(&zero, t0).action.is_none());
        assert!(n.on_frame(&frame(3, "rgb8"), t0).action.is_some());
    }

    #[test]
    fn a_silent_camera_raises_error_and_stops_the_base() {
        let (mut n, t0) = navigator(true);
        n.on_goal(GoalMsg::Label("bed"), t0);
        let out = n.on_frame(&frame(1, "rgb8"), t0);
        let moving = out.action.unwrap().action != NavAction::STOP;
        assert!(out.cmd_vel.is_some());
        // The action's velocity runs out after action_duration.
        let out = n.on_tick(t0 + Duration::from_millis(600));
        if moving {
            assert_eq!(out.cmd_vel, Some(Twist::default()));
        }
        let out = n.on_tick(t0 + Duration::from_millis(2100));
        assert_eq!(state(&out), NavState::Error);
        assert!(out.status.unwrap().message.contains("no camera frame"));
        assert_eq!(out.cmd_vel, Some(Twist::default()));
        // Frames coming back clear the error.
        let out = n.on_frame(&frame(2, "rgb8"), t0 + Duration::from_millis(2200));
        assert_ne!(n.state(), NavState::Error);
        assert!(out.status.is_some());
    }

    #[test]
    fn disabling_stops_acting() {
        let (mut n, t0) = navigator(false);
        n.on_goal(GoalMsg::Label("chair"), t0);
        let out = n.set_enabled(false, t0);
        assert!(out.status.unwrap().message.contains("disabled"));
        assert!(n.on_frame(&frame(1, "rgb8"), t0).action.is_none());
        n.set_enabled(true, t0);
        assert!(n.on_frame(&frame(2, "rgb8"), t0).action.is_some());
        n.set_selection(ActionSelection::Sample { seed: 4 });
        assert_eq!(n.selection(), ActionSelection::Sample { seed: 4 });
    }

    #[test]
    fn twists_execute_actions() {
        let c = CmdVelConfig {
            linear_speed: 0.25,
            angular_speed: 0.5,
            action_duration: Duration::from_secs(1),
        };
        assert_eq!(twist_for(Action::MoveForward, &c).linear.x, 0.25);
        assert_eq!(twist_for(Action::TurnLeft, &c).angular.z, 0.5);
        assert_eq!(twist_for(Action::TurnRight, &c).angular.z, -0.5);
        assert_eq!(twist_for(Action::Stop, &c), Twist::default());
    }
}
