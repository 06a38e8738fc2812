//! The simulator's environments behind the trainer's `TrainEnvs`: N `Env`s stepped in parallel
//! (rayon), observations rendered straight into one contiguous buffer, and every finished
//! episode replaced at once by a freshly generated ImageNav episode in a random training house,
//! its goal view drawn anew (view augmentation). The oracle's labels turn to face the goal view
//! before STOP, which is what the view reward pays for.

use std::collections::HashSet;
use std::sync::Arc;

use anyhow::{bail, Result};
use rayon::prelude::*;
use zsel_msgs::Action;
use zsel_sim_bridge::env::{Env, EnvConfig};
use zsel_sim_bridge::goal::GoalData;
use zsel_sim_bridge::metrics::{SLACK_REWARD, SUCCESS_DISTANCE};
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::render::{CameraConfig, FrameMut};
use zsel_sim_bridge::scene::{mix64, wrap_angle, SceneSplit, SimRng};
use zsel_sim_bridge::task::{generate_episode, GeneratorConfig, TaskKind, WorldCache};

use crate::envs::{EpisodeEnd, StepResult, TrainEnvs};

/// Within this angle (degrees) of the goal view the oracle label is STOP rather than a turn.
pub const ORACLE_VIEW_TOLERANCE_DEG: f32 = 15.0;

/// With `stop_on_view`, the environment STOPs for the agent within this angle (degrees) of the
/// goal view (the image reach head's positives lie within it).
pub const VIEW_STOP_TOLERANCE_DEG: f32 = crate::reach_pairs::POSITIVE_HEADING_DEG;

/// Where the environment STOPs for the agent with `stop_on_view`: within `radius_m` (geodesic)
/// of the goal position, inside the success region, facing the goal view within `heading_deg`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewStopZone {
    /// Geodesic distance (m) to the goal position; the success distance by default.
    pub radius_m: f32,
    /// Heading off the goal view's (°).
    pub heading_deg: f32,
}

impl ViewStopZone {
    /// The default zone with the bounds that are given in place of its own.
    pub fn narrowed(radius_m: Option<f32>, heading_deg: Option<f32>) -> Self {
        let d = ViewStopZone::default();
        ViewStopZone {
            radius_m: radius_m.unwrap_or(d.radius_m),
            heading_deg: heading_deg.unwrap_or(d.heading_deg),
        }
    }
}

impl Default for ViewStopZone {
    fn default() -> Self {
        ViewStopZone {
            radius_m: SUCCESS_DISTANCE,
            heading_deg: VIEW_STOP_TOLERANCE_DEG,
        }
    }
}

struct Slot {
    env: Env,
    rng: SimRng,
    /// The 0.5 m floor cells this episode has stood in (for the coverage bonus).
    visited: HashSet<(i32, i32)>,
    /// STOPs away from the goal this episode has been charged for and went on after
    /// (`wrong_stop_penalty`).
    wrong_stops: u32,
}

/// How many STOPs away from the goal an episode may go on after (`wrong_stop_penalty`); the
/// next is a real STOP, so a policy that keeps stopping still ends its episode.
pub const WRONG_STOPS_PER_EPISODE: u32 = 50;

/// Side (m) of the floor cells the coverage bonus counts.
const COVERAGE_CELL_M: f32 = 0.5;

impl Slot {
    /// Whether the agent stands in a floor cell of this episode's it had not stood in before
    /// (and marks it).
    fn on_new_ground(&mut self) -> bool {
        let Some(pose) = self.env.pose() else {
            return false;
        };
        let p = pose.position / COVERAGE_CELL_M;
        self.visited
            .insert((p.x.floor() as i32, p.y.floor() as i32))
    }
}

/// N ImageNav training environments over a fixed set of houses.
pub struct SimTrainEnvs {
    slots: Vec<Slot>,
    worlds: Arc<WorldCache>,
    houses: Arc<Vec<u64>>,
    res: usize,
    obs: Vec<u8>,
    goals: Vec<u8>,
    generator: GeneratorConfig,
    stop_on_view: bool,
    coverage_bonus: f32,
    success_spl_bonus: f32,
    path_cost: f32,
    view_stop_zone: ViewStopZone,
    wrong_stop_penalty: Option<f32>,
}

/// Starts a fresh training episode in `slot`, writing its first observation and goal image.
fn new_episode(
    slot: &mut Slot,
    worlds: &WorldCache,
    houses: &[u64],
    gen: &GeneratorConfig,
    obs: &mut [u8],
    goal: &mut [u8],
) -> Result<()> {
    slot.visited.clear();
    slot.wrong_stops = 0;
    let mut last_err = None;
    for _ in 0..20 {
        let seed = houses[slot.rng.below(houses.len())];
        let world = worlds.get(seed);
        let index = (slot.rng.next_u64() % 1_000_000_000) as usize;
        let episode =
            match generate_episode(&world, TaskKind::ImageNav, SceneSplit::Train, index, gen) {
                Ok(e) => e,
                Err(e) => {
                    last_err = Some(anyhow::Error::from(e));
                    continue;
                }
            };
        let g = slot.env.reset(
            &episode,
            FrameMut {
                rgb: obs,
                depth: None,
                semantic: None,
            },
        )?;
        slot.on_new_ground();
        match g {
            GoalData::Image(img) if img.as_raw().len() == goal.len() => {
                goal.copy_from_slice(img.as_raw());
                return Ok(());
            }
            GoalData::Image(img) => bail!(
                "goal image of {} bytes, expected {}",
                img.as_raw().len(),
                goal.len()
            ),
            other => bail!(
                "training episodes need image goals, got {:?}",
                other.modality()
            ),
        }
    }
    Err(last_err.unwrap_or_else(|| anyhow::anyhow!("no training episode could be generated")))
}

/// The oracle action, turning toward the goal view instead of stopping when more than
/// [`ORACLE_VIEW_TOLERANCE_DEG`] off.
pub fn oracle_with_view(env: &Env) -> Action {
    let a = env.oracle_action().unwrap_or(Action::Stop);
    if a != Action::Stop {
        return a;
    }
    match (env.goal_heading(), env.pose()) {
        (Some(goal), Some(pose)) => {
            let d = wrap_angle(goal - pose.heading);
            if d > ORACLE_VIEW_TOLERANCE_DEG.to_radians() {
                Action::TurnLeft
            } else if d < -ORACLE_VIEW_TOLERANCE_DEG.to_radians() {
                Action::TurnRight
            } else {
                Action::Stop
            }
        }
        _ => a,
    }
}

impl SimTrainEnvs {
    /// `n` environments at side `res` drawing episodes from `houses` (training scene seeds).
    pub fn new(n: usize, houses: Vec<u64>, res: usize, seed: u64) -> Result<Self> {
        if n == 0 || houses.is_empty() {
            bail!(
                "training environments need at least one env ({n}) and one house ({})",
                houses.len()
            );
        }
        if let Some(h) = houses
            .iter()
            .find(|h| SceneSplit::of_seed(**h) != Some(SceneSplit::Train))
        {
            bail!("scene {h} is not a training scene");
        }
        let config = EnvConfig {
            camera: CameraConfig::with_size(res, res),
            ..EnvConfig::training()
        };
        let worlds = Arc::new(WorldCache::new(NavConfig::default(), houses.len()));
        let mut slots = Vec::with_capacity(n);
        for i in 0..n {
            let s = mix64(seed ^ (i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            slots.push(Slot {
                env: Env::new(config, worlds.clone(), s)?,
                rng: SimRng::new(s ^ 0xe9150de),
                visited: HashSet::new(),
                wrong_stops: 0,
            });
        }
        let len = res * res * 3;
        let mut envs = SimTrainEnvs {
            slots,
            worlds,
            houses: Arc::new(houses),
            res,
            obs: vec![0; n * len],
            goals: vec![0; n * len],
            generator: GeneratorConfig::default(),
            stop_on_view: false,
            coverage_bonus: 0.0,
            success_spl_bonus: 0.0,
            path_cost: 0.0,
            view_stop_zone: ViewStopZone::default(),
            wrong_stop_penalty: None,
        };
        let (worlds, houses, gen) = (envs.worlds.clone(), envs.houses.clone(), envs.generator);
        envs.slots
            .par_iter_mut()
            .zip(envs.obs.par_chunks_mut(len))
            .zip(envs.goals.par_chunks_mut(len))
            .map(|((slot, o), g)| new_episode(slot, &worlds, &houses, &gen, o, g))
            .collect::<Result<Vec<()>>>()?;
        Ok(envs)
    }
}

impl SimTrainEnvs {
    /// Ends an episode with a STOP on the agent's behalf as soon as it stands where a STOP
    /// succeeds and faces the goal view within [`VIEW_STOP_TOLERANCE_DEG`] (for a policy whose
    /// STOP a reach head takes over); the STOP's reward is added to the step's.
    pub fn stop_on_view(mut self, on: bool) -> Self {
        self.stop_on_view = on;
        self
    }

    /// Narrows where `stop_on_view` STOPs (`PpoConfig::view_stop_radius_m`, `…_heading_deg`).
    pub fn view_stop_zone(mut self, zone: ViewStopZone) -> Self {
        self.view_stop_zone = zone;
        self
    }

    /// Adds `bonus` to the reward of every step that first enters a 0.5 m floor cell of its
    /// episode (`PpoConfig::coverage_bonus`).
    pub fn coverage_bonus(mut self, bonus: f32) -> Self {
        self.coverage_bonus = bonus;
        self
    }

    /// Adds `bonus` × SPL to the reward of the step that ends a successful episode
    /// (`PpoConfig::success_spl_bonus`).
    pub fn success_spl_bonus(mut self, bonus: f32) -> Self {
        self.success_spl_bonus = bonus;
        self
    }

    /// Takes `cost` off the reward per metre each step walks (`PpoConfig::path_cost`).
    pub fn path_cost(mut self, cost: f32) -> Self {
        self.path_cost = cost;
        self
    }

    /// A STOP where no STOP succeeds costs `penalty` and the episode goes on, the agent where
    /// it stood (`PpoConfig::wrong_stop_penalty`; None: a STOP always ends the episode).
    pub fn wrong_stop_penalty(mut self, penalty: Option<f32>) -> Self {
        self.wrong_stop_penalty = penalty;
        self
    }
}

/// A frame that renders RGB only.
fn rgb_only(rgb: &mut [u8]) -> FrameMut<'_> {
    FrameMut {
        rgb,
        depth: None,
        semantic: None,
    }
}

/// Whether `env`'s agent stands where a STOP succeeds.
fn at_success(env: &Env) -> bool {
    match (env.pose(), env.target(), env.world()) {
        (Some(pose), Some(target), Some(world)) => target.reached(world, pose.position),
        _ => false,
    }
}

/// Whether `env`'s agent stands where a STOP succeeds, inside `zone`.
pub fn at_goal_view(env: &Env, zone: ViewStopZone) -> bool {
    let (Some(pose), Some(target), Some(world)) = (env.pose(), env.target(), env.world()) else {
        return false;
    };
    let facing = env
        .goal_heading()
        .is_none_or(|g| wrap_angle(g - pose.heading).abs() <= zone.heading_deg.to_radians());
    let near = target
        .field
        .distance(pose.position)
        .is_some_and(|d| d < zone.radius_m);
    facing && near && target.reached(world, pose.position)
}

impl TrainEnvs for SimTrainEnvs {
    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    fn resolution(&self) -> usize {
        self.res
    }

    fn observations(&self) -> &[u8] {
        &self.obs
    }

    fn goal_images(&self) -> &[u8] {
        &self.goals
    }

    fn oracle_actions(&mut self) -> Result<Vec<Action>> {
        Ok(self
            .slots
            .par_iter()
            .map(|s| oracle_with_view(&s.env))
            .collect())
    }

    fn step(&mut self, actions: &[Action]) -> Result<Vec<StepResult>> {
        if actions.len() != self.slots.len() {
            bail!(
                "{} actions for {} environments",
                actions.len(),
                self.slots.len()
            );
        }
        let len = self.res * self.res * 3;
        let (worlds, houses, gen) = (self.worlds.clone(), self.houses.clone(), self.generator);
        let zone = self.view_stop_zone;
        let wrong_stop_penalty = self.wrong_stop_penalty;
        let (stop_on_view, bonus, spl_bonus, path_cost) = (
            self.stop_on_view,
            self.coverage_bonus,
            self.success_spl_bonus,
            self.path_cost,
        );
        self.slots
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(len))
            .zip(self.goals.par_chunks_mut(len))
            .zip(actions.par_iter())
            .map(|(((slot, o), g), a)| {
                if let Some(penalty) = wrong_stop_penalty {
                    if *a == Action::Stop
                        && slot.wrong_stops < WRONG_STOPS_PER_EPISODE
                        && !at_success(&slot.env)
                    {
                        // The view stays as it is: nothing moved.
                        slot.wrong_stops += 1;
                        return Ok(StepResult {
                            reward: SLACK_REWARD - penalty,
                            done: false,
                            end: None,
                        });
                    }
                }
                let position = |env: &Env| env.pose().map(|p| p.position);
                let before = (path_cost > 0.0).then(|| position(&slot.env)).flatten();
                let mut info = slot.env.step(*a, rgb_only(o))?;
                if let (Some(before), Some(after)) = (before, position(&slot.env)) {
                    info.reward -= path_cost * (after - before).length();
                }
                if bonus > 0.0 && !info.done && slot.on_new_ground() {
                    info.reward += bonus;
                }
                if stop_on_view && !info.done && at_goal_view(&slot.env, zone) {
                    let reward = info.reward;
                    info = slot.env.step(Action::Stop, rgb_only(o))?;
                    info.reward += reward;
                }
                let mut end = None;
                if info.done {
                    if let Some(m) = slot.env.result() {
                        if m.success {
                            info.reward += spl_bonus * m.spl;
                        }
                        end = Some(EpisodeEnd {
                            success: m.success,
                            spl: m.spl,
                            soft_spl: m.soft_spl,
                            steps: m.steps,
                            distance_to_goal: m.distance_to_goal,
                        });
                    }
                    new_episode(slot, &worlds, &houses, &gen, o, g)?;
                }
                Ok(StepResult {
                    reward: info.reward,
                    done: info.done,
                    end,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use zsel_sim_bridge::scene::scene_seeds;

    #[test]
    fn the_view_oracle_solves_training_episodes() {
        let houses: Vec<u64> = scene_seeds(SceneSplit::Train).take(2).collect();
        let mut envs = SimTrainEnvs::new(3, houses, 32, 4).unwrap();
        assert!(envs.observations().iter().any(|p| *p != 0));
        let mut ends = Vec::new();
        for _ in 0..400 {
            let a = envs.oracle_actions().unwrap();
            for r in envs.step(&a).unwrap() {
                ends.extend(r.end);
            }
            if ends.len() >= 6 {
                break;
            }
        }
        assert!(ends.len() >= 6, "{} episodes ended", ends.len());
        let success = ends.iter().filter(|e| e.success).count();
        assert_eq!(success, ends.len(), "{ends:?}");
        assert!(SimTrainEnvs::new(1, vec![scene_seeds(SceneSplit::Test).start], 32, 1).is_err());
    }

    #[test]
    fn stop_on_view_ends_episodes_where_the_goal_view_is_faced() {
        // The oracle walks to the goal and turns to face it; with stop_on_view the environment
        // ends the episode as a success before the oracle's own STOP, facing the goal view.
        let houses: Vec<u64> = scene_seeds(SceneSplit::Train).take(2).collect();
        let mut envs = SimTrainEnvs::new(3, houses, 32, 4)
            .unwrap()
            .stop_on_view(true);
        let mut ends = Vec::new();
        for _ in 0..400 {
            let a: Vec<Action> = envs
                .oracle_actions()
                .unwrap()
                .into_iter()
                .map(|a| {
                    if a == Action::Stop {
                        Action::TurnLeft
                    } else {
                        a
                    }
                })
                .collect();
            for r in envs.step(&a).unwrap() {
                if r.done {
                    assert!(r.reward > 0.0, "the success bonus is paid: {}", r.reward);
                }
                ends.extend(r.end);
            }
            if ends.len() >= 6 {
                break;
            }
        }
        assert!(ends.len() >= 6, "{} episodes ended", ends.len());
        assert!(ends.iter().all(|e| e.success), "{ends:?}");
    }

    #[test]
    fn the_view_stop_zone_bounds_the_distance_and_the_heading() {
        // Walked by the oracle to where a STOP first succeeds (the edge of the success region),
        // the agent is in the default zone with any heading, but not within 0.5 m, and inside
        // a heading bound only if it faces the goal view that closely.
        let houses: Vec<u64> = scene_seeds(SceneSplit::Train).take(2).collect();
        let mut envs = SimTrainEnvs::new(1, houses, 32, 4).unwrap();
        let env = &mut envs.slots[0].env;
        let mut rgb = vec![0u8; 32 * 32 * 3];
        let inside = |env: &Env| {
            let (pose, target, world) = (
                env.pose().unwrap(),
                env.target().unwrap(),
                env.world().unwrap(),
            );
            target.reached(world, pose.position)
        };
        for _ in 0..200 {
            if inside(env) {
                break;
            }
            let a = env.oracle_action().unwrap();
            assert_ne!(a, Action::Stop, "the oracle STOPs only inside");
            env.step(a, rgb_only(&mut rgb)).unwrap();
        }
        assert!(inside(env), "the oracle walked to the goal");
        let pose = env.pose().unwrap();
        let d = env.target().unwrap().field.distance(pose.position).unwrap();
        assert!(
            (0.5..SUCCESS_DISTANCE).contains(&d),
            "first arrival at {d} m"
        );
        let off = wrap_angle(env.goal_heading().unwrap() - pose.heading)
            .abs()
            .to_degrees();
        let zone = |radius_m, heading_deg| ViewStopZone {
            radius_m,
            heading_deg,
        };
        assert!(at_goal_view(env, zone(SUCCESS_DISTANCE, 180.0)));
        assert!(!at_goal_view(env, zone(0.5, 180.0)));
        assert!(at_goal_view(env, zone(SUCCESS_DISTANCE, off + 1.0)));
        if off > 1.0 {
            assert!(!at_goal_view(env, zone(SUCCESS_DISTANCE, off - 1.0)));
        }
    }

    /// Two environments over the same two training houses and seed, the second with `pay`'s
    /// reward change: stepped alike, their rewards differ by what `pay` adds.
    fn plain_and_paid(
        seed: u64,
        pay: impl FnOnce(SimTrainEnvs) -> SimTrainEnvs,
    ) -> (SimTrainEnvs, SimTrainEnvs) {
        let houses: Vec<u64> = scene_seeds(SceneSplit::Train).take(2).collect();
        let plain = SimTrainEnvs::new(2, houses.clone(), 32, seed).unwrap();
        let paid = pay(SimTrainEnvs::new(2, houses, 32, seed).unwrap());
        (plain, paid)
    }

    /// A walk forward with a turn every fourth step, never a STOP.
    fn forward_turning_every_fourth(step: usize) -> Action {
        if step % 4 == 3 {
            Action::TurnLeft
        } else {
            Action::MoveForward
        }
    }

    #[test]
    fn the_coverage_bonus_pays_for_new_floor_cells_only() {
        // The same environments and actions with and without the bonus: the rewards differ by
        // the bonus exactly on steps that enter a new 0.5 m cell, never on a turn.
        let (mut plain, mut paid) = plain_and_paid(9, |e| e.coverage_bonus(0.5));
        let (mut bonuses, mut turns_paid) = (0, 0);
        for step in 0..60 {
            let a = forward_turning_every_fourth(step);
            let actions = vec![a; 2];
            let (p, q) = (plain.step(&actions).unwrap(), paid.step(&actions).unwrap());
            for (p, q) in p.iter().zip(&q) {
                assert_eq!(p.done, q.done);
                let extra = q.reward - p.reward;
                assert!(extra.abs() < 1e-5 || (extra - 0.5).abs() < 1e-5, "{extra}");
                if extra > 0.25 {
                    bonuses += 1;
                    turns_paid += usize::from(a == Action::TurnLeft);
                }
            }
        }
        assert!(bonuses > 0, "no new cell was ever paid for");
        assert_eq!(turns_paid, 0);
    }

    #[test]
    fn the_path_cost_charges_the_metres_walked_not_the_turns() {
        // The same walk with and without the cost: each step costs the rate times the metres
        // its agent moved (0.25 m a free step forward), a turn nothing.
        let (mut plain, mut paid) = plain_and_paid(9, |e| e.path_cost(0.4));
        let (mut charged, mut turns_charged) = (0, 0);
        for step in 0..60 {
            let a = forward_turning_every_fourth(step);
            let actions = vec![a; 2];
            let before: Vec<_> = paid.slots.iter().map(|s| s.env.pose().unwrap()).collect();
            let (p, q) = (plain.step(&actions).unwrap(), paid.step(&actions).unwrap());
            for ((p, q), (slot, before)) in p.iter().zip(&q).zip(paid.slots.iter().zip(&before)) {
                assert_eq!(p.done, q.done);
                if q.done {
                    continue;
                }
                let moved = (slot.env.pose().unwrap().position - before.position).length();
                let extra = p.reward - q.reward;
                assert!((extra - 0.4 * moved).abs() < 1e-5, "{extra} for {moved} m");
                if extra > 0.05 {
                    charged += 1;
                    turns_charged += usize::from(a == Action::TurnLeft);
                }
            }
        }
        assert!(charged > 20, "only {charged} steps were charged");
        assert_eq!(turns_charged, 0);
    }

    #[test]
    fn a_charged_wrong_stop_goes_on_where_it_stood_until_the_budget_is_spent() {
        let (_, mut envs) = plain_and_paid(9, |e| e.wrong_stop_penalty(Some(1.5)));
        // Training episodes start away from their goal.
        assert!(envs.slots.iter().all(|s| !at_success(&s.env)));
        let poses: Vec<_> = envs.slots.iter().map(|s| s.env.pose().unwrap()).collect();
        let views = envs.observations().to_vec();
        for k in 0..WRONG_STOPS_PER_EPISODE {
            for r in envs.step(&[Action::Stop, Action::Stop]).unwrap() {
                assert!(
                    !r.done && r.end.is_none(),
                    "wrong STOP {k} ended the episode"
                );
                assert!(
                    (r.reward - (SLACK_REWARD - 1.5)).abs() < 1e-6,
                    "{}",
                    r.reward
                );
            }
        }
        let now: Vec<_> = envs.slots.iter().map(|s| s.env.pose().unwrap()).collect();
        assert_eq!(now, poses);
        assert_eq!(envs.observations(), &views[..]);
        // The next STOP is a real one: a failure, and a new episode.
        for r in envs.step(&[Action::Stop, Action::Stop]).unwrap() {
            assert!(r.done);
            assert!(!r.end.expect("the episode ended").success);
        }
        assert!(envs.slots.iter().all(|s| s.wrong_stops == 0));
        // The oracle's STOPs are where a STOP succeeds: they end episodes as successes.
        let mut ends = Vec::new();
        for _ in 0..400 {
            let a = envs.oracle_actions().unwrap();
            for r in envs.step(&a).unwrap() {
                ends.extend(r.end);
            }
            if ends.len() >= 2 {
                break;
            }
        }
        assert!(
            ends.len() >= 2 && ends.iter().all(|e| e.success),
            "{ends:?}"
        );
    }

    #[test]
    fn the_spl_bonus_is_paid_once_at_a_successful_end_times_its_spl() {
        // The oracle with and without the bonus: the rewards differ only on the steps that end
        // an episode, by the bonus times that episode's SPL.
        let (mut plain, mut paid) = plain_and_paid(5, |e| e.success_spl_bonus(4.0));
        let mut paid_ends = 0;
        for _ in 0..400 {
            let a = plain.oracle_actions().unwrap();
            assert_eq!(a, paid.oracle_actions().unwrap());
            let (p, q) = (plain.step(&a).unwrap(), paid.step(&a).unwrap());
            for (p, q) in p.iter().zip(&q) {
                assert_eq!(p.done, q.done);
                let extra = q.reward - p.reward;
                match &q.end {
                    Some(e) if e.success => {
                        assert!((extra - 4.0 * e.spl).abs() < 1e-4, "{extra} vs {}", e.spl);
                        assert!(e.spl > 0.0);
                        paid_ends += 1;
                    }
                    _ => assert!(extra.abs() < 1e-5, "{extra}"),
                }
            }
            if paid_ends >= 4 {
                break;
            }
        }
        assert!(paid_ends >= 4, "{paid_ends} successful ends");
    }
}
