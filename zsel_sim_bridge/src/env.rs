//! One episode runner, shared by the ROS simulator node, the trainer and the evaluations:
//! `reset(episode)` gives the first observation and the goal, `step(action)` moves the agent and
//! returns reward, done, collision and the measures; the finished episode's metrics follow.

use crate::goal::audio::{cut_clip, loudness_gain, real_toilet_clip, AudioClip};
use crate::goal::{
    audio_goal, edgemap_goal, goal_view_heading, image_goal, EdgeParams, GoalData, GoalSampling,
    GoalSplit, SketchBank,
};
use crate::metrics::{heading_difference, EpisodeMetrics, RewardKind, RewardTracker, StepState};
use crate::motion::{self, MotionConfig};
use crate::nav::OracleFollower;
use crate::render::{Camera, CameraConfig, Frame, FrameMut, RenderError};
use crate::scene::{Pose, SimRng};
use crate::task::{Episode, EpisodeGoal, GoalTarget, TaskKind, World, WorldCache};
use anyhow::{anyhow, bail, Context, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::sync::{Arc, OnceLock};
use zsel_msgs::vocab::{Action, GoalLabel, GoalModality, ObjectCategory};

/// How an environment observes, moves, pays and draws goals.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvConfig {
    /// The egocentric camera (128×128, 90°, 1.25 m by default); goal images use it too.
    pub camera: CameraConfig,
    /// Step sizes and actuation noise.
    pub motion: MotionConfig,
    /// Which reward `step` pays.
    pub reward: RewardKind,
    /// Random goals per reset (training) or fixed per episode id (evaluation).
    pub sampling: GoalSampling,
    /// Which goal sources (drawings, sound clips) goals come from.
    pub goal_split: GoalSplit,
    /// The modality goals are given in; `None` takes the task's default.
    pub modality: Option<GoalModality>,
    /// Audio goals from the one real recording (toilet only; a held-out synthetic-to-real test)
    /// instead of the synthesized clips; other categories are then an error.
    #[serde(default)]
    pub real_audio: bool,
    /// Edge detector settings of edgemap goals.
    #[serde(skip, default)]
    pub edges: EdgeParams,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            camera: CameraConfig::default(),
            motion: MotionConfig::default(),
            reward: RewardKind::View,
            sampling: GoalSampling::Fixed,
            goal_split: GoalSplit::Test,
            modality: None,
            real_audio: false,
            edges: EdgeParams::default(),
        }
    }
}

impl EnvConfig {
    /// Training settings: view reward, a fresh goal view every reset, train goal sources.
    pub fn training() -> EnvConfig {
        EnvConfig {
            sampling: GoalSampling::Random,
            goal_split: GoalSplit::Train,
            ..EnvConfig::default()
        }
    }
}

/// What one step returns besides the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepInfo {
    /// Reward for this step.
    pub reward: f32,
    /// The episode ended (STOP or step limit).
    pub done: bool,
    /// It ended by the step limit rather than STOP (a value-bootstrapping trainer treats the
    /// two differently).
    pub truncated: bool,
    /// The move was blocked.
    pub collided: bool,
    /// Measures after the step.
    pub state: StepState,
    /// Agent pose after the step.
    pub pose: Pose,
    /// Steps taken so far, this one included.
    pub steps: u32,
}

struct Running {
    episode: Episode,
    world: Arc<World>,
    target: Arc<GoalTarget>,
    /// Heading of the goal view (pose goals only).
    goal_heading: Option<f32>,
    pose: Pose,
    steps: u32,
    path_length: f32,
    reward: RewardTracker,
    state: StepState,
    result: Option<EpisodeMetrics>,
}

/// A single navigation episode at a time.
pub struct Env {
    config: EnvConfig,
    camera: Camera,
    worlds: Arc<WorldCache>,
    goal_rng: ChaCha8Rng,
    motion_rng: SimRng,
    running: Option<Running>,
}

/// The sketch drawings, loaded once per process on first use.
fn sketch_bank() -> Result<&'static SketchBank> {
    static BANK: OnceLock<std::result::Result<SketchBank, String>> = OnceLock::new();
    BANK.get_or_init(|| SketchBank::load_default().map_err(|e| format!("{e:#}")))
        .as_ref()
        .map_err(|e| anyhow!("loading sketch goals: {e}"))
}

/// The real toilet recording at unit loudness, decoded once per process.
fn real_toilet_source() -> Result<&'static AudioClip> {
    static CLIP: OnceLock<std::result::Result<AudioClip, String>> = OnceLock::new();
    CLIP.get_or_init(|| real_toilet_clip(1.0).map_err(|e| format!("{e:#}")))
        .as_ref()
        .map_err(|e| anyhow!("loading the real audio clip: {e}"))
}

impl Env {
    /// An environment drawing its houses from `worlds`; `seed` fixes its goal and noise streams.
    pub fn new(config: EnvConfig, worlds: Arc<WorldCache>, seed: u64) -> Result<Env> {
        let camera = Camera::new(config.camera).context("environment camera")?;
        Ok(Env {
            config,
            camera,
            worlds,
            goal_rng: ChaCha8Rng::seed_from_u64(seed),
            motion_rng: SimRng::new(seed ^ 0x6d6f_7469_6f6e),
            running: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// The camera observations are rendered with.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Starts `episode`: renders the first observation into `out` and returns the goal.
    /// Errors name the episode: unknown house content, no path from the start, a modality
    /// the task cannot give.
    pub fn reset(&mut self, episode: &Episode, out: FrameMut<'_>) -> Result<GoalData> {
        self.running = None;
        let id = &episode.episode_id;
        if !episode.goal.fits(episode.task) {
            bail!(
                "episode {id}: goal {:?} is not a {} goal",
                episode.goal,
                episode.task
            );
        }
        let world = self.worlds.get(episode.scene_seed);
        let target = world
            .target(&episode.goal)
            .with_context(|| format!("episode {id}"))?;
        self.reset_with_target(episode, world, target, out)
    }

    /// [`Env::reset`] with the house and resolved goal already at hand (as the episode
    /// generator hands them over), skipping the distance-field search.
    pub fn reset_with_target(
        &mut self,
        episode: &Episode,
        world: Arc<World>,
        target: Arc<GoalTarget>,
        out: FrameMut<'_>,
    ) -> Result<GoalData> {
        self.running = None;
        let id = &episode.episode_id;
        if !episode.goal.fits(episode.task) {
            bail!(
                "episode {id}: goal {:?} is not a {} goal",
                episode.goal,
                episode.task
            );
        }
        if world.scene.seed() != episode.scene_seed || target.goal != episode.goal {
            bail!("episode {id}: the given house or goal target is not this episode's");
        }
        let start = episode.start;
        if !world.grid.is_free(start.position) {
            bail!(
                "episode {id}: start {} is not free space in scene {}",
                start.position,
                episode.scene_seed
            );
        }
        let Some(d0) = target.distance(&world, start.position) else {
            bail!(
                "episode {id}: no path from start {} to the goal in scene {}",
                start.position,
                episode.scene_seed
            );
        };
        let modality = self
            .config
            .modality
            .unwrap_or(episode.task.default_modality());
        if !episode.task.modalities().contains(&modality) {
            bail!(
                "episode {id}: a {} goal cannot be given as {modality}",
                episode.task
            );
        }
        let mut rng = match self.config.sampling {
            GoalSampling::Random => {
                ChaCha8Rng::seed_from_u64(rand::Rng::random(&mut self.goal_rng))
            }
            GoalSampling::Fixed => {
                ChaCha8Rng::seed_from_u64(crate::goal::stable_hash(id.as_bytes()))
            }
        };
        let goal_heading = match episode.goal {
            EpisodeGoal::Pose { .. } => Some(goal_view_heading(id, self.config.sampling, &mut rng)),
            _ => None,
        };
        let goal = self.make_goal(episode, modality, goal_heading, d0, &world, &mut rng)?;
        let state = StepState {
            distance_to_goal: d0,
            view_angle: goal_heading.map(|h| heading_difference(start.heading, h)),
            success: false,
        };
        let reward = RewardTracker::new(self.config.reward, &state);
        world
            .renderer
            .render(&self.camera, &start, out)
            .map_err(|e| render_error(e, id))?;
        self.running = Some(Running {
            episode: episode.clone(),
            world,
            target,
            goal_heading,
            pose: start,
            steps: 0,
            path_length: 0.0,
            reward,
            state,
            result: None,
        });
        Ok(goal)
    }

    fn make_goal(
        &self,
        episode: &Episode,
        modality: GoalModality,
        goal_heading: Option<f32>,
        distance: f32,
        world: &World,
        rng: &mut ChaCha8Rng,
    ) -> Result<GoalData> {
        let id = &episode.episode_id;
        Ok(match (modality, episode.goal) {
            (GoalModality::Image, EpisodeGoal::Pose { position }) => GoalData::Image(image_goal(
                &world.renderer,
                &self.camera,
                position,
                goal_heading.unwrap_or(0.0),
            )),
            (GoalModality::Edgemap, EpisodeGoal::Pose { position }) => {
                GoalData::Edgemap(edgemap_goal(
                    &world.renderer,
                    &self.camera,
                    position,
                    goal_heading.unwrap_or(0.0),
                    &self.config.edges,
                ))
            }
            (GoalModality::Label, EpisodeGoal::Object { category }) => {
                GoalData::Label(GoalLabel::Object(category))
            }
            (GoalModality::Label, EpisodeGoal::Room { room_type }) => {
                GoalData::Label(GoalLabel::Room(room_type))
            }
            (GoalModality::Sketch, EpisodeGoal::Object { category }) => {
                GoalData::Sketch(sketch_bank()?.goal(category, self.config.goal_split, rng)?)
            }
            (GoalModality::Audio, EpisodeGoal::Object { category }) if self.config.real_audio => {
                if category != ObjectCategory::Toilet {
                    bail!("episode {id}: no real recording of a {category}; only toilet has one");
                }
                GoalData::Audio(cut_clip(real_toilet_source()?, 0, loudness_gain(distance)))
            }
            (GoalModality::Audio, EpisodeGoal::Object { category }) => {
                GoalData::Audio(audio_goal(category, self.config.goal_split, distance, rng))
            }
            (m, g) => bail!("episode {id}: a {g:?} goal cannot be given as {m}"),
        })
    }

    /// Applies `action`, renders the new observation into `out` and returns the step's reward,
    /// done flag, collision and measures. Stepping a finished episode is an error.
    pub fn step(&mut self, action: Action, out: FrameMut<'_>) -> Result<StepInfo> {
        let camera = &self.camera;
        let run = self
            .running
            .as_mut()
            .ok_or_else(|| anyhow!("step before reset"))?;
        if run.result.is_some() {
            bail!(
                "episode {} is over; reset before stepping",
                run.episode.episode_id
            );
        }
        let moved = motion::step(
            &run.world.grid,
            run.pose,
            action,
            &self.config.motion,
            &mut self.motion_rng,
        );
        run.pose = moved.pose;
        run.steps += 1;
        run.path_length += moved.moved;
        let stopped = action == Action::Stop;
        let p = run.pose.position;
        // Off the goal's reachable set (only possible with noise): keep the last distance.
        let distance = run
            .target
            .distance(&run.world, p)
            .unwrap_or(run.state.distance_to_goal);
        run.state = StepState {
            distance_to_goal: distance,
            view_angle: run
                .goal_heading
                .map(|h| heading_difference(run.pose.heading, h)),
            success: stopped && run.target.reached(&run.world, p),
        };
        let reward = run.reward.step(&run.state);
        let done = stopped || run.steps >= run.episode.max_steps;
        if done {
            run.result = Some(EpisodeMetrics::from_final(
                &run.state,
                run.episode.geodesic_distance,
                run.path_length,
                run.steps,
            ));
        }
        run.world
            .renderer
            .render(camera, &run.pose, out)
            .map_err(|e| render_error(e, &run.episode.episode_id))?;
        Ok(StepInfo {
            reward,
            done,
            truncated: done && !stopped,
            collided: moved.collided,
            state: run.state,
            pose: run.pose,
            steps: run.steps,
        })
    }

    /// Renders the current view again without acting (e.g. a node republishing its camera, or
    /// asking for depth and semantics the step did not render).
    pub fn observe(&self, out: FrameMut<'_>) -> Result<()> {
        let run = self
            .running
            .as_ref()
            .ok_or_else(|| anyhow!("observe before reset"))?;
        run.world
            .renderer
            .render(&self.camera, &run.pose, out)
            .map_err(|e| render_error(e, &run.episode.episode_id))
    }

    /// [`Env::reset`] into a new owned frame.
    pub fn reset_frame(&mut self, episode: &Episode) -> Result<(Frame, GoalData)> {
        let mut frame = Frame::new(self.camera.width(), self.camera.height());
        let goal = self.reset(episode, frame.as_mut())?;
        Ok((frame, goal))
    }

    /// [`Env::step`] into a new owned frame.
    pub fn step_frame(&mut self, action: Action) -> Result<(Frame, StepInfo)> {
        let mut frame = Frame::new(self.camera.width(), self.camera.height());
        let info = self.step(action, frame.as_mut())?;
        Ok((frame, info))
    }

    /// The finished episode's metrics (`None` while it runs or before any reset).
    pub fn result(&self) -> Option<EpisodeMetrics> {
        self.running.as_ref().and_then(|r| r.result)
    }

    /// Whether an episode is running and not over.
    pub fn is_running(&self) -> bool {
        self.running.as_ref().is_some_and(|r| r.result.is_none())
    }

    /// The current episode.
    pub fn episode(&self) -> Option<&Episode> {
        self.running.as_ref().map(|r| &r.episode)
    }

    /// The agent's pose.
    pub fn pose(&self) -> Option<Pose> {
        self.running.as_ref().map(|r| r.pose)
    }

    /// The house of the current episode.
    pub fn world(&self) -> Option<&Arc<World>> {
        self.running.as_ref().map(|r| &r.world)
    }

    /// Heading (radians) of the current goal view, for pose goals.
    pub fn goal_heading(&self) -> Option<f32> {
        self.running.as_ref().and_then(|r| r.goal_heading)
    }

    /// The goal as measured in the current house.
    pub fn target(&self) -> Option<&GoalTarget> {
        self.running.as_ref().map(|r| r.target.as_ref())
    }

    /// The shortest-path expert's next action (imitation learning, tests, SPL upper bound):
    /// the greedy oracle follower, with STOP where the task counts success.
    pub fn oracle_action(&self) -> Option<Action> {
        let run = self.running.as_ref()?;
        if run.result.is_some() {
            return None;
        }
        let p = run.pose.position;
        if run.target.reached(&run.world, p) {
            return Some(Action::Stop);
        }
        let stop_distance = match run.episode.task {
            // Region goals: walk until inside; the follower stops only where the field is 0.
            TaskKind::ObjectNav | TaskKind::RoomNav => 0.0,
            TaskKind::ImageNav | TaskKind::ViewNav => crate::metrics::SUCCESS_DISTANCE * 0.95,
        };
        let follower = OracleFollower::new(self.config.motion, stop_distance);
        Some(follower.next_action(&run.world.grid, &run.target.field, run.pose))
    }
}

fn render_error(e: RenderError, id: &str) -> anyhow::Error {
    anyhow!("episode {id}: rendering: {e}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::goal::audio::{CLIP_SAMPLES, SAMPLE_RATE};
    use crate::metrics::{SLACK_REWARD, SUCCESS_REWARD};
    use crate::nav::NavConfig;
    use crate::scene::SceneSplit;
    use crate::task::{generate_dataset, GeneratorConfig};
    use std::f32::consts::PI;

    fn worlds() -> Arc<WorldCache> {
        static CACHE: OnceLock<Arc<WorldCache>> = OnceLock::new();
        CACHE
            .get_or_init(|| Arc::new(WorldCache::new(NavConfig::default(), 16)))
            .clone()
    }

    fn episodes(task: TaskKind, n: usize) -> Vec<Episode> {
        let cfg = GeneratorConfig {
            episodes_per_scene: 4,
            ..GeneratorConfig::default()
        };
        generate_dataset(task, SceneSplit::Val, 0..n, &cfg, &worlds())
            .unwrap()
            .episodes
    }

    fn small(config: EnvConfig) -> EnvConfig {
        EnvConfig {
            camera: CameraConfig::with_size(48, 32),
            ..config
        }
    }

    #[test]
    fn view_reward_pays_the_official_formula_along_an_oracle_run() {
        let ep = &episodes(TaskKind::ImageNav, 2)[1];
        let mut env = Env::new(small(EnvConfig::default()), worlds(), 1).unwrap();
        let (frame, goal) = env.reset_frame(ep).unwrap();
        assert_eq!(frame.rgb.len(), 48 * 32 * 3);
        assert!(matches!(goal, GoalData::Image(ref img) if img.dimensions() == (48, 32)));
        let goal_heading = env.goal_heading().unwrap();
        let measure = |d: f32, h: f32| {
            d + if d <= 1.0 {
                heading_difference(h, goal_heading)
            } else {
                PI
            }
        };
        let mut prev = measure(ep.geodesic_distance, ep.start.heading);
        let mut total = 0.0;
        let mut forward_moves = 0;
        loop {
            let action = env.oracle_action().unwrap();
            let (_, info) = env.step_frame(action).unwrap();
            let m = measure(info.state.distance_to_goal, info.pose.heading);
            let theta = heading_difference(info.pose.heading, goal_heading);
            let bonus = if info.state.success {
                0.5 + if theta <= 25f32.to_radians() {
                    0.5
                } else {
                    0.0
                }
            } else {
                0.0
            };
            let want = SLACK_REWARD + (prev - m) + SUCCESS_REWARD * bonus;
            assert!(
                (info.reward - want).abs() < 1e-4,
                "step {}: {} vs {want}",
                info.steps,
                info.reward
            );
            prev = m;
            total += info.reward;
            forward_moves += (action == Action::MoveForward && !info.collided) as u32;
            if info.done {
                assert_eq!(action, Action::Stop);
                break;
            }
        }
        let r = env.result().unwrap();
        assert!(r.success && r.spl > 0.99 && r.steps >= 2, "{r:?}");
        assert!(
            (r.path_length - 0.25 * forward_moves as f32).abs() < 1e-4,
            "{r:?}"
        );
        assert!(total > 4.0, "{total}");
    }

    #[test]
    fn observe_renders_the_current_view_with_any_buffers() {
        let ep = &episodes(TaskKind::ImageNav, 1)[0];
        let mut env = Env::new(small(EnvConfig::default()), worlds(), 6).unwrap();
        let mut empty = Frame::new(48, 32);
        assert!(env
            .observe(empty.as_mut())
            .unwrap_err()
            .to_string()
            .contains("before reset"));
        let (first, _) = env.reset_frame(ep).unwrap();
        let mut again = Frame::new(48, 32);
        env.observe(again.as_mut()).unwrap();
        assert_eq!(first, again);
        let mut rgb = vec![0u8; 48 * 32 * 3];
        env.observe(FrameMut {
            rgb: &mut rgb,
            depth: None,
            semantic: None,
        })
        .unwrap();
        assert_eq!(rgb, first.rgb);
        let mut wrong = vec![0u8; 10];
        let e = env
            .observe(FrameMut {
                rgb: &mut wrong,
                depth: None,
                semantic: None,
            })
            .unwrap_err()
            .to_string();
        assert!(e.contains(&ep.episode_id) && e.contains("rgb"), "{e}");
    }

    #[test]
    fn dtg_reward_and_step_limit() {
        let mut ep = episodes(TaskKind::RoomNav, 1)[0].clone();
        ep.max_steps = 5;
        let mut env = Env::new(
            small(EnvConfig {
                reward: RewardKind::DistanceToGoal,
                ..EnvConfig::default()
            }),
            worlds(),
            2,
        )
        .unwrap();
        env.reset_frame(&ep).unwrap();
        let mut prev = ep.geodesic_distance;
        for k in 1..=5 {
            let (_, info) = env.step_frame(Action::TurnLeft).unwrap();
            assert!(
                (info.reward - (SLACK_REWARD + prev - info.state.distance_to_goal)).abs() < 1e-5
            );
            prev = info.state.distance_to_goal;
            assert_eq!(info.done, k == 5);
            assert_eq!(info.truncated, k == 5);
            assert!(info.state.view_angle.is_none(), "room goals have no view");
        }
        let r = env.result().unwrap();
        assert!(
            !r.success
                && r.spl == 0.0
                && r.steps == 5
                && r.path_length == 0.0
                && r.view_angle_deg == 180.0
        );
    }

    #[test]
    fn collisions_are_reported_and_stop_the_agent() {
        let ep = &episodes(TaskKind::ImageNav, 1)[0];
        let mut env = Env::new(small(EnvConfig::default()), worlds(), 3).unwrap();
        env.reset_frame(ep).unwrap();
        let mut collided = None;
        for _ in 0..200 {
            let before = env.pose().unwrap();
            let (_, info) = env.step_frame(Action::MoveForward).unwrap();
            if info.collided {
                assert_eq!(info.pose.position, before.position);
                collided = Some(info);
                break;
            }
        }
        assert!(collided.is_some(), "walking straight must hit something");
    }

    #[test]
    fn image_goal_is_the_view_from_the_goal_pose() {
        let ep = &episodes(TaskKind::ImageNav, 1)[0];
        let EpisodeGoal::Pose { position } = ep.goal else {
            unreachable!()
        };
        let mut env = Env::new(small(EnvConfig::training()), worlds(), 8).unwrap();
        for _ in 0..3 {
            let GoalData::Image(img) = env.reset_frame(ep).unwrap().1 else {
                panic!("imagenav gives an image")
            };
            let pose = Pose {
                position,
                heading: env.goal_heading().unwrap(),
            };
            let view = env
                .world()
                .unwrap()
                .renderer
                .render_frame(env.camera(), &pose);
            assert_eq!(img.as_raw(), &view.rgb);
            // A goal view looks at something: not one flat colour.
            assert!(img.pixels().any(|p| p != img.get_pixel(0, 0)));
        }
    }

    #[test]
    fn goal_views_are_fixed_for_evaluation_and_drawn_anew_for_training() {
        let ep = &episodes(TaskKind::ViewNav, 1)[0];
        let mut eval = Env::new(small(EnvConfig::default()), worlds(), 4).unwrap();
        let a = eval.reset_frame(ep).unwrap().1;
        let b = eval.reset_frame(ep).unwrap().1;
        assert_eq!(a, b);
        let GoalData::Edgemap(edges) = &a else {
            panic!("viewnav gives an edgemap")
        };
        assert_eq!(edges.dimensions(), (48, 32));
        assert!(
            edges.pixels().any(|p| p.0[0] == 255)
                && edges.pixels().all(|p| p.0[0] == 0 || p.0[0] == 255)
        );
        let mut train = Env::new(small(EnvConfig::training()), worlds(), 4).unwrap();
        let h1 = {
            train.reset_frame(ep).unwrap();
            train.goal_heading().unwrap()
        };
        train.reset_frame(ep).unwrap();
        assert_ne!(h1, train.goal_heading().unwrap());
    }

    #[test]
    fn real_audio_goals_are_the_recording_for_toilets_only() {
        let config = small(EnvConfig {
            modality: Some(GoalModality::Audio),
            real_audio: true,
            ..EnvConfig::default()
        });
        let mut env = Env::new(config, worlds(), 5).unwrap();
        let (mut toilet, mut other) = (0, 0);
        for ep in &episodes(TaskKind::ObjectNav, 12) {
            let EpisodeGoal::Object { category } = ep.goal else {
                unreachable!()
            };
            match env.reset_frame(ep) {
                Ok((_, GoalData::Audio(clip))) => {
                    assert_eq!(category, ObjectCategory::Toilet);
                    assert_eq!(
                        clip,
                        crate::goal::audio::real_toilet_clip(ep.geodesic_distance).unwrap()
                    );
                    toilet += 1;
                }
                Err(e) => {
                    assert!(e.to_string().contains("no real recording"), "{e}");
                    other += 1;
                }
                Ok(_) => unreachable!(),
            }
        }
        assert!(
            toilet >= 1 && other >= 1,
            "{toilet} toilet, {other} other episodes"
        );
    }

    #[test]
    fn objectnav_goals_in_every_object_modality() {
        let ep = &episodes(TaskKind::ObjectNav, 1)[0];
        let EpisodeGoal::Object { category } = ep.goal else {
            unreachable!()
        };
        for modality in [
            GoalModality::Label,
            GoalModality::Sketch,
            GoalModality::Audio,
        ] {
            let mut env = Env::new(
                small(EnvConfig {
                    modality: Some(modality),
                    ..EnvConfig::default()
                }),
                worlds(),
                5,
            )
            .unwrap();
            let goal = env.reset_frame(ep).unwrap().1;
            assert_eq!(goal.modality(), modality);
            match goal {
                GoalData::Label(l) => assert_eq!(l, GoalLabel::Object(category)),
                GoalData::Sketch(img) => assert_eq!(img.dimensions(), (128, 128)),
                GoalData::Audio(clip) => {
                    assert_eq!(
                        (clip.sample_rate, clip.samples.len()),
                        (SAMPLE_RATE, CLIP_SAMPLES)
                    );
                    // Louder when closer: gain is 1 / max(d, 1).
                    let peak = clip.samples.iter().fold(0f32, |m, s| m.max(s.abs()));
                    assert!(peak <= 0.9 / ep.geodesic_distance.max(1.0) + 1e-4, "{peak}");
                }
                _ => unreachable!(),
            }
        }
        let mut env = Env::new(
            small(EnvConfig {
                modality: Some(GoalModality::Sketch),
                ..EnvConfig::default()
            }),
            worlds(),
            5,
        )
        .unwrap();
        let room = &episodes(TaskKind::RoomNav, 1)[0];
        let e = env.reset_frame(room).unwrap_err().to_string();
        // Every modality a task lists is one the environment can give.
        for task in TaskKind::ALL {
            let ep = &episodes(task, 1)[0];
            for &m in task.modalities() {
                let mut env = Env::new(
                    small(EnvConfig {
                        modality: Some(m),
                        ..EnvConfig::default()
                    }),
                    worlds(),
                    5,
                )
                .unwrap();
                assert_eq!(
                    env.reset_frame(ep).unwrap().1.modality(),
                    m,
                    "{task} as {m}"
                );
            }
        }
        assert!(
            e.contains("cannot be given as sketch") && e.contains(&room.episode_id),
            "{e}"
        );
    }
}
