//! Evaluation on houses never trained on: Success and SPL per task and goal modality (ImageNav per
//! difficulty; ObjectNav label, sketch, audio; RoomNav label; ViewNav edgemap), for the agent with
//! the modality's encoder plugged into the frozen policy (zero-shot for every modality but the
//! image), a uniformly random agent (floor) and the oracle follower (ceiling), over several
//! seeds. Episodes are generated deterministically from (scene set, task, seed, index), so any
//! scene range can be evaluated and the same command gives the same episodes.

use std::sync::Arc;

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use zsel_msgs::{Action, GoalModality};
use zsel_node::frame::{Frame, PixelEncoding};
use zsel_node::goal::{AudioClip, Goal, GoalEncoder};
use zsel_node::model_files::DEFAULT_REACH_THRESHOLD;
use zsel_node::nn::{
    GoalLocator, GoalOffsetHead, Policy, ReachFeatures, ReachHead, VisualEncoder, LOCATOR_MAP_BLOCK,
};
use zsel_sim_bridge::env::{Env, EnvConfig};
use zsel_sim_bridge::goal::{GoalData, GoalSampling, GoalSplit};
use zsel_sim_bridge::metrics::EpisodeMetrics;
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::render::{CameraConfig, FrameMut};
use zsel_sim_bridge::scene::{mix64, SceneSplit};
use zsel_sim_bridge::task::{
    generate_episode, Difficulty, Episode, GeneratorConfig, TaskKind, WorldCache,
};

use crate::embed::{encode_images, goal_features, ViewEncoder};
use crate::report::{AgentKind, ResultRow, SeedResult};
use zsel_node::agent::{
    head_action, policy_stop_or, reach_in_a_row, select_action, step_and_append, ActionSelection,
    GoalMemory, HeadMoves, HeadState, VisitFeatures, VISIT_FEATURES,
};
use zsel_node::nn::categorical::probabilities;

/// One cell of the table: a task, a goal modality and (ImageNav) a difficulty.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalCell {
    /// Task.
    pub task: TaskKind,
    /// Goal modality.
    pub modality: GoalModality,
    /// Difficulty bin (ImageNav); `None` mixes the bins.
    pub difficulty: Option<Difficulty>,
}

impl EvalCell {
    /// Difficulty name for the table (`all` when mixed).
    pub fn difficulty_name(&self) -> &'static str {
        self.difficulty.map(|d| d.name()).unwrap_or("all")
    }
}

/// Every cell of the paper's table, restricted to `tasks` when not empty.
pub fn default_cells(tasks: &[String]) -> Result<Vec<EvalCell>> {
    let mut cells = Vec::new();
    for d in Difficulty::ALL {
        cells.push(EvalCell {
            task: TaskKind::ImageNav,
            modality: GoalModality::Image,
            difficulty: Some(d),
        });
    }
    for m in [
        GoalModality::Label,
        GoalModality::Sketch,
        GoalModality::Audio,
    ] {
        cells.push(EvalCell {
            task: TaskKind::ObjectNav,
            modality: m,
            difficulty: None,
        });
    }
    cells.push(EvalCell {
        task: TaskKind::RoomNav,
        modality: GoalModality::Label,
        difficulty: None,
    });
    cells.push(EvalCell {
        task: TaskKind::ViewNav,
        modality: GoalModality::Edgemap,
        difficulty: None,
    });
    if tasks.is_empty() {
        return Ok(cells);
    }
    let wanted: Vec<TaskKind> = tasks
        .iter()
        .map(|t| TaskKind::parse(t).map_err(|e| anyhow::anyhow!("--tasks: {e}")))
        .collect::<Result<_>>()?;
    Ok(cells
        .into_iter()
        .filter(|c| wanted.contains(&c.task))
        .collect())
}

/// The scenes evaluated, as seeds.
#[derive(Clone, Debug)]
pub struct SceneSet {
    /// Scene seeds.
    pub seeds: Vec<u64>,
    /// How they were given (for the report).
    pub description: String,
}

impl SceneSet {
    /// Parses `--split` / `--scene-seeds FIRST..LAST`; `limit` keeps only the first scenes.
    pub fn parse(split: &str, range: Option<&str>, limit: Option<usize>) -> Result<Self> {
        let (seeds, description): (Vec<u64>, String) = match range {
            Some(r) => {
                let (a, b) = r
                    .split_once("..")
                    .with_context(|| format!("--scene-seeds {r:?}: expected FIRST..LAST"))?;
                let a: u64 = a
                    .trim()
                    .parse()
                    .with_context(|| format!("--scene-seeds {r:?}: bad first seed"))?;
                let b: u64 = b
                    .trim()
                    .parse()
                    .with_context(|| format!("--scene-seeds {r:?}: bad last seed"))?;
                if a >= b {
                    bail!("--scene-seeds {r:?}: empty range");
                }
                ((a..b).collect(), format!("scene seeds {a}..{b}"))
            }
            None => {
                let s = SceneSplit::parse(split).map_err(|e| anyhow::anyhow!("--split: {e}"))?;
                (
                    zsel_sim_bridge::scene::scene_seeds(s).collect(),
                    format!("{} split", s.name()),
                )
            }
        };
        let seeds = match limit {
            Some(n) if n < seeds.len() => seeds[..n].to_vec(),
            _ => seeds,
        };
        Ok(SceneSet {
            description: format!("{description} ({} houses)", seeds.len()),
            seeds,
        })
    }
}

/// The frozen agent being evaluated.
pub struct EvalAgent<'a> {
    /// f_O.
    pub observation: &'a VisualEncoder,
    /// π.
    pub policy: &'a Policy,
    /// The goal encoder of the evaluated modality.
    pub goal_encoder: &'a dyn GoalEncoder,
    /// Sample actions (true) or take the most probable (false).
    pub sample: bool,
    /// STOP only when its probability reaches this.
    pub stop_threshold: Option<f32>,
    /// With a reach head, STOP comes from it: when its probability reaches `stop_threshold`
    /// (`DEFAULT_REACH_THRESHOLD` if none); the policy's STOP is never taken.
    pub reach: Option<ReachStop<'a>>,
    /// On how many steps in a row the reach probability must reach the threshold.
    pub reach_steps: u32,
    /// How a STOP the head decides is carried out, and where the goal-offset head steers
    /// (`HeadMoves::from_decoding`).
    pub moves: HeadMoves,
    /// The temperature sampled actions are drawn at (`Decoding::move_temperature_by_modality`).
    pub move_temperature: f32,
    /// With a reach head: the goal-offset head the last mile, homing and the goal memory walk
    /// by; it reads the reach head's features (None: rules that need it do nothing).
    pub goal_offset: Option<&'a GoalOffsetHead>,
    /// With a reach head: the goal locator those rules walk by instead of the goal-offset
    /// head (image goals; None: the head, if any).
    pub goal_locator: Option<&'a GoalLocator>,
}

/// The reach head and the encoder that embeds the view for it.
#[derive(Clone, Copy)]
pub struct ReachStop<'a> {
    /// The head.
    pub head: &'a ReachHead,
    /// How it sees the view (f_G^I, or f_G^E on the view's edgemap).
    pub view: ViewEncoder<'a>,
}

impl ReachStop<'_> {
    /// The goal side of the comparison for goals `inputs` prepared by `goal_encoder` (their
    /// maps too where the head compares maps).
    pub fn goal_features(
        &self,
        goal_encoder: &dyn GoalEncoder,
        inputs: &[Tensor],
    ) -> Result<ReachFeatures> {
        goal_features(goal_encoder, inputs, self.head.map_block())
    }

    /// What the head sees of `n` HWC frames of side `res`.
    pub fn view_features(
        &self,
        frames: &[u8],
        n: usize,
        res: usize,
        dev: &Device,
    ) -> Result<ReachFeatures> {
        self.view
            .features_frames(frames, n, res, self.head.map_block(), dev)
    }

    /// The head's probabilities for `n` HWC frames against `goals`.
    pub fn probabilities(
        &self,
        frames: &[u8],
        n: usize,
        res: usize,
        goals: &ReachFeatures,
        dev: &Device,
    ) -> Result<Vec<f32>> {
        let views = self.view_features(frames, n, res, dev)?;
        Ok(self.head.probabilities(&views, goals)?.to_vec1()?)
    }
}

/// Episodes of a cell for one evaluation seed: `count` of them spread over the scene set.
pub fn cell_episodes(
    cell: &EvalCell,
    scenes: &SceneSet,
    seed: u64,
    count: usize,
    worlds: &WorldCache,
) -> Result<Vec<Episode>> {
    let config = GeneratorConfig {
        difficulty: cell.difficulty,
        ..GeneratorConfig::default()
    };
    let split = scenes
        .seeds
        .first()
        .and_then(|s| SceneSplit::of_seed(*s))
        .unwrap_or(SceneSplit::Test);
    (0..count)
        .into_par_iter()
        .map(|k| {
            let mut last = None;
            for attempt in 0..8u64 {
                let pick =
                    mix64(seed.wrapping_mul(1_000_003) ^ (k as u64) ^ (attempt << 40)) as usize;
                let house = scenes.seeds[pick % scenes.seeds.len()];
                let world = worlds.get(house);
                let index = 1_000_000 * seed as usize + 1000 * attempt as usize + k;
                match generate_episode(&world, cell.task, split, index, &config) {
                    Ok(e) => return Ok(e),
                    Err(e) => last = Some(e),
                }
            }
            Err(anyhow::anyhow!(
                "no {} episode {k}: {}",
                cell.task,
                last.map(|e| e.to_string()).unwrap_or_default()
            ))
        })
        .collect()
}

/// Converts a simulator goal into the node's goal type.
pub fn to_node_goal(g: &GoalData) -> Result<Goal<'static>> {
    Ok(match g {
        GoalData::Image(img) => Goal::Image(Frame::packed(
            img.width(),
            img.height(),
            PixelEncoding::Rgb8,
            img.as_raw().clone(),
        )?),
        GoalData::Sketch(img) => Goal::Sketch(Frame::packed(
            img.width(),
            img.height(),
            PixelEncoding::Mono8,
            img.as_raw().clone(),
        )?),
        GoalData::Edgemap(img) => Goal::Edgemap(Frame::packed(
            img.width(),
            img.height(),
            PixelEncoding::Mono8,
            img.as_raw().clone(),
        )?),
        GoalData::Label(l) => Goal::Label(l.name().to_string()),
        GoalData::Audio(a) => Goal::Audio(AudioClip {
            samples: a.samples.clone(),
            sample_rate: a.sample_rate,
        }),
    })
}

/// The environment an evaluation cell runs in: `res`² frames, the goal fixed by the episode id,
/// held-out goal material (sketches, clips) and the cell's modality.
pub fn eval_env_config(cell: &EvalCell, res: usize) -> EnvConfig {
    EnvConfig {
        camera: CameraConfig::with_size(res, res),
        sampling: GoalSampling::Fixed,
        goal_split: GoalSplit::Test,
        modality: Some(cell.modality),
        ..EnvConfig::default()
    }
}

/// Runs `episodes` with `agent` (None = random or oracle by `kind`), `batch` at a time.
#[allow(clippy::too_many_arguments)]
pub fn run_episodes(
    kind: AgentKind,
    agent: Option<&EvalAgent<'_>>,
    cell: &EvalCell,
    episodes: &[Episode],
    worlds: Arc<WorldCache>,
    res: usize,
    batch: usize,
    seed: u64,
) -> Result<Vec<EpisodeMetrics>> {
    run_episodes_observed(kind, agent, cell, episodes, worlds, res, batch, seed, None)
}

/// What an observer of `run_episodes_observed` sees before each step of a batch.
pub struct EvalStep<'a> {
    /// Index in `episodes` of the batch's first episode.
    pub first: usize,
    /// The environments, one per episode of the batch (pose, world, target).
    pub envs: &'a [Env],
    /// The actions about to be taken; an observer may replace them (oracle interventions in
    /// diagnostics), and the agent then takes the replacement as its previous action.
    pub actions: &'a mut [Action],
    /// Episodes already over (their action is not taken).
    pub done: &'a [bool],
    /// What the decoding saw this step, one per episode (empty for the random and oracle
    /// agents).
    pub signals: &'a [StepSignals],
}

/// What the decoding saw of one episode at one step, for diagnostics of its STOP.
#[derive(Clone, Debug)]
pub struct StepSignals {
    /// The policy's GRU state after this step, its layers one after the other.
    pub hidden: Vec<f32>,
    /// The policy's value estimate.
    pub value: f32,
    /// The policy's own STOP probability (the reach head's STOP replaces it).
    pub policy_stop: f32,
    /// The reach head's probability (None without a head).
    pub reach: Option<f32>,
    /// The dead-reckoned pose and remembered goal after this step's decision.
    pub memory: GoalMemory,
}

/// A hook `run_episodes_observed` calls before every step of a batch.
pub type StepObserver<'o> = &'o mut dyn FnMut(&mut EvalStep<'_>) -> Result<()>;

/// `run_episodes` with `observe` called before every step: the decoding's real walks, for
/// diagnostics that need more than the end-of-episode metrics. Without an observer the
/// per-step signals are not gathered.
#[allow(clippy::too_many_arguments)]
pub fn run_episodes_observed(
    kind: AgentKind,
    agent: Option<&EvalAgent<'_>>,
    cell: &EvalCell,
    episodes: &[Episode],
    worlds: Arc<WorldCache>,
    res: usize,
    batch: usize,
    seed: u64,
    mut observe: Option<StepObserver<'_>>,
) -> Result<Vec<EpisodeMetrics>> {
    let watched = observe.is_some();
    let config = eval_env_config(cell, res);
    let mut results = Vec::with_capacity(episodes.len());
    let len = res * res * 3;
    let dev = Device::Cpu;
    for (chunk_i, chunk) in episodes.chunks(batch.max(1)).enumerate() {
        let n = chunk.len();
        let mut envs: Vec<Env> = (0..n)
            .map(|i| {
                Env::new(
                    config,
                    worlds.clone(),
                    mix64(seed ^ (chunk_i * 1000 + i) as u64),
                )
            })
            .collect::<Result<_>>()?;
        let mut obs = vec![0u8; n * len];
        let goals = reset_all(&mut envs, &mut obs, chunk)?;
        let mut rng = StdRng::seed_from_u64(mix64(seed ^ 0xa11 ^ chunk_i as u64));
        // The goals' first-block maps, for a goal locator.
        let mut locator_goals: Option<Tensor> = None;
        let (goal_emb, mut hidden) = match agent {
            Some(a) => {
                let inputs: Vec<Tensor> = goals
                    .iter()
                    .map(|g| a.goal_encoder.prepare(&to_node_goal(g)?))
                    .collect::<Result<_>>()?;
                let emb = a
                    .goal_encoder
                    .forward(&Tensor::stack(&inputs, 0)?)?
                    .detach();
                let reach_goals = match a.reach {
                    Some(r) => Some(r.goal_features(a.goal_encoder, &inputs)?),
                    None => None,
                };
                locator_goals = match a.goal_locator {
                    Some(_) => goal_features(a.goal_encoder, &inputs, Some(LOCATOR_MAP_BLOCK))?.map,
                    None => None,
                };
                (
                    Some((emb, reach_goals)),
                    Some(a.policy.zero_state(n, &dev)?),
                )
            }
            None => (None, None),
        };
        let mut prev = vec![0u32; n];
        let mut masks = vec![0f32; n];
        let mut done = vec![false; n];
        let mut reach_recent: Vec<Vec<f32>> = vec![Vec::new(); n];
        let mut head: Vec<HeadState> = vec![HeadState::default(); n];
        let mut visits = vec![VisitFeatures::default(); n];
        while done.iter().any(|d| !d) {
            let mut signals = Vec::new();
            let mut actions: Vec<Action> = match (kind, agent) {
                (AgentKind::Oracle, _) => envs
                    .iter()
                    .map(|e| e.oracle_action().unwrap_or(Action::Stop))
                    .collect(),
                (AgentKind::Random, _) => (0..n)
                    .map(|_| Action::ALL[rng.random_range(0..4)])
                    .collect(),
                (AgentKind::Zsel, Some(a)) => {
                    let o = encode_images(&|x| a.observation.forward(x), &obs, n, res, 32, &dev)?;
                    let e = a.observation.embedding_size();
                    let o = policy_observations(a.policy, o, e, &mut visits, &prev, &masks)?;
                    let (goal, reach_goals) =
                        goal_emb.as_ref().expect("agent has a goal embedding");
                    // The views as the head sees them, kept for the goal-offset head.
                    let views = match (a.reach, reach_goals) {
                        (Some(r), Some(_)) => Some(r.view_features(&obs, n, res, &dev)?),
                        _ => None,
                    };
                    let reach: Option<Vec<f32>> = match (a.reach, reach_goals, &views) {
                        (Some(r), Some(g), Some(v)) => Some(r.head.probabilities(v, g)?.to_vec1()?),
                        _ => None,
                    };
                    let threshold = match reach {
                        Some(_) => Some(a.stop_threshold.unwrap_or(DEFAULT_REACH_THRESHOLD)),
                        None => a.stop_threshold,
                    };
                    let out = a.policy.forward_step(
                        &o,
                        goal,
                        &Tensor::from_slice(&prev, n, &dev)?,
                        &Tensor::from_slice(&masks, n, &dev)?,
                        hidden.as_ref().expect("agent has a hidden state"),
                    )?;
                    hidden = Some(out.hidden.detach());
                    // What an observer sees of the policy; nothing is copied out without one.
                    let (mut states, values): (Vec<Vec<f32>>, Vec<f32>) = if watched {
                        let (layers, _, size) = out.hidden.dims3()?;
                        (
                            out.hidden
                                .transpose(0, 1)?
                                .reshape((n, layers * size))?
                                .to_vec2()?,
                            out.values.to_vec1()?,
                        )
                    } else {
                        (Vec::new(), Vec::new())
                    };
                    let probs: Vec<Vec<f32>> = probabilities(&out.logits)?.to_vec2()?;
                    let selection = if a.sample {
                        ActionSelection::Sample { seed }
                    } else {
                        ActionSelection::Greedy
                    };
                    probs
                        .iter()
                        .enumerate()
                        .map(|(i, p)| {
                            let mut p: [f32; 4] = p[..].try_into().expect("four actions");
                            // The policy's own, before a reach head's probability replaces it.
                            let policy_stop = p[Action::Stop as usize];
                            if let Some(r) = &reach {
                                let recent = &mut reach_recent[i];
                                p[Action::Stop as usize] =
                                    reach_in_a_row(r[i], recent, a.reach_steps);
                                recent.push(r[i]);
                            }
                            let u = rng.random::<f32>();
                            let chosen = Action::ALL
                                [select_action(&p, selection, threshold, a.move_temperature, u)];
                            let (Some(v), Some(g), Some(p_reach)) =
                                (&views, reach_goals.as_ref(), reach.as_ref().map(|r| r[i]))
                            else {
                                return Ok((chosen, None, policy_stop));
                            };
                            let offset_here = |head: &GoalOffsetHead| -> Result<Option<[f32; 2]>> {
                                let row = Tensor::new(&[i as u32], &dev)?;
                                let (view, goal) = (v.rows(&row)?, g.rows(&row)?);
                                let gate_from = a.moves.offset_gate_from;
                                Ok(head
                                    .gated_offsets(&view, &goal, gate_from)?
                                    .first()
                                    .copied()
                                    .flatten())
                            };
                            let locate_here = |loc: &GoalLocator| -> Result<Option<[f32; 2]>> {
                                let goal = locator_goals
                                    .as_ref()
                                    .context("a goal locator needs the goals' maps")?
                                    .narrow(0, i, 1)?;
                                let r = a
                                    .reach
                                    .context("a goal locator needs the reach head's view")?;
                                let frame = &obs[i * res * res * 3..(i + 1) * res * res * 3];
                                let view = r
                                    .view
                                    .features_frames(frame, 1, res, Some(LOCATOR_MAP_BLOCK), &dev)?
                                    .map
                                    .context("f_G^I gave no map")?;
                                Ok(loc.gated_offset(&view, &goal, a.moves.offset_gate_from)?)
                            };
                            let recent = &reach_recent[i];
                            let last_p = recent.len().checked_sub(2).map(|k| recent[k]);
                            let previous = (masks[i] > 0.0).then(|| Action::ALL[prev[i] as usize]);
                            let action = head_action(
                                chosen,
                                p_reach,
                                last_p,
                                previous,
                                &mut head[i],
                                a.moves,
                                || match (a.goal_locator, a.goal_offset) {
                                    (Some(loc), _) => locate_here(loc),
                                    (None, Some(head)) => offset_here(head),
                                    (None, None) => Ok(None),
                                },
                            )?;
                            let action = policy_stop_or(action, policy_stop, a.moves);
                            Ok((action, Some(p_reach), policy_stop))
                        })
                        .collect::<Result<Vec<_>>>()?
                        .into_iter()
                        .enumerate()
                        .map(|(i, (action, reach, policy_stop))| {
                            if watched {
                                signals.push(StepSignals {
                                    hidden: std::mem::take(&mut states[i]),
                                    value: values[i],
                                    policy_stop,
                                    reach,
                                    memory: head[i].memory,
                                });
                            }
                            action
                        })
                        .collect()
                }
                (AgentKind::Zsel, None) => bail!("the zsel agent needs networks"),
            };
            if let Some(observe) = observe.as_mut() {
                observe(&mut EvalStep {
                    first: chunk_i * batch.max(1),
                    envs: &envs,
                    actions: &mut actions,
                    done: &done,
                    signals: &signals,
                })?;
            }
            step_unfinished(&mut envs, &mut obs, &actions, &mut done)?;
            prev = actions.iter().map(|a| a.id() as u32).collect();
            masks = vec![1.0; n];
        }
        for (env, ep) in envs.iter().zip(chunk) {
            results.push(
                env.result()
                    .with_context(|| format!("episode {} has no result", ep.episode_id))?,
            );
        }
    }
    Ok(results)
}

/// The policy's observations [n, E (+ visit features)] from the embeddings `o` (n × `e`): each
/// env's visit features appended where the policy takes them. `prev` and `masks` are the
/// policy's previous actions and episode masks (0: the episode starts).
pub fn policy_observations(
    policy: &Policy,
    o: Vec<f32>,
    e: usize,
    visits: &mut [VisitFeatures],
    prev: &[u32],
    masks: &[f32],
) -> Result<Tensor> {
    let n = visits.len();
    let dev = Device::Cpu;
    if policy.config().extra_inputs == 0 {
        return Ok(Tensor::from_vec(o, (n, e), &dev)?);
    }
    let previous: Vec<Option<Action>> = (0..n)
        .map(|i| (masks[i] > 0.0).then(|| Action::ALL[prev[i] as usize]))
        .collect();
    let with = step_and_append(visits, &o, e, &previous);
    Ok(Tensor::from_vec(with, (n, e + VISIT_FEATURES), &dev)?)
}

/// Resets environment i to `episodes[i]`, all in parallel, rendering its first RGB frame into
/// its slice of `obs`; returns each episode's goal.
pub fn reset_all(envs: &mut [Env], obs: &mut [u8], episodes: &[Episode]) -> Result<Vec<GoalData>> {
    let len = obs.len() / envs.len().max(1);
    envs.par_iter_mut()
        .zip(obs.par_chunks_mut(len.max(1)))
        .zip(episodes.par_iter())
        .map(|((env, o), ep)| {
            env.reset(
                ep,
                FrameMut {
                    rgb: o,
                    depth: None,
                    semantic: None,
                },
            )
        })
        .collect()
}

/// Steps every environment whose episode is not `done` with its action, in parallel, rendering
/// its next RGB frame into its slice of `obs`, and marks the episodes that end.
pub fn step_unfinished(
    envs: &mut [Env],
    obs: &mut [u8],
    actions: &[Action],
    done: &mut [bool],
) -> Result<()> {
    let len = obs.len() / envs.len().max(1);
    envs.par_iter_mut()
        .zip(obs.par_chunks_mut(len))
        .zip(actions.par_iter())
        .zip(done.par_iter_mut())
        .map(|(((env, o), a), d)| {
            if !*d {
                let info = env.step(
                    *a,
                    FrameMut {
                        rgb: o,
                        depth: None,
                        semantic: None,
                    },
                )?;
                *d = info.done;
            }
            Ok(())
        })
        .collect::<Result<Vec<()>>>()?;
    Ok(())
}

/// Success rate and mean SPL of finished episodes, as a seed's result.
pub fn summarize(seed: u64, metrics: &[EpisodeMetrics]) -> SeedResult {
    let n = metrics.len().max(1) as f64;
    SeedResult {
        seed,
        episodes: metrics.len(),
        success: metrics.iter().filter(|m| m.success).count() as f64 / n,
        spl: metrics.iter().map(|m| m.spl as f64).sum::<f64>() / n,
    }
}

/// Every agent of the table: ZSEL with the random floor and the oracle ceiling.
pub const ALL_AGENTS: [AgentKind; 3] = [AgentKind::Zsel, AgentKind::Random, AgentKind::Oracle];

/// Evaluates every cell for every agent kind in `kinds`, with `agent_for(modality)` giving the
/// ZSEL agent.
#[allow(clippy::too_many_arguments)]
pub fn evaluate<'a>(
    cells: &[EvalCell],
    scenes: &SceneSet,
    episodes: usize,
    seeds: u64,
    res: usize,
    kinds: &[AgentKind],
    agent_for: &dyn Fn(GoalModality) -> Result<Option<EvalAgent<'a>>>,
    log: &dyn Fn(&str),
) -> Result<Vec<ResultRow>> {
    let worlds = Arc::new(WorldCache::new(NavConfig::default(), 64));
    let mut rows = Vec::new();
    for cell in cells {
        let agent = agent_for(cell.modality)?;
        for &kind in kinds {
            if kind == AgentKind::Zsel && agent.is_none() {
                log(&format!(
                    "{} {}: no {} encoder in the model; skipped",
                    cell.task, cell.modality, cell.modality
                ));
                continue;
            }
            let mut per_seed = Vec::new();
            let (mut steps, mut dtg, mut count) = (0.0f64, 0.0f64, 0usize);
            // Failures split by how they end: a STOP away from the goal, or the step limit.
            let (mut wrong_stops, mut step_limits) = (0usize, 0usize);
            for s in 0..seeds {
                let eps = cell_episodes(cell, scenes, s, episodes, &worlds)?;
                let m = run_episodes(
                    kind,
                    agent.as_ref(),
                    cell,
                    &eps,
                    worlds.clone(),
                    res,
                    16,
                    mix64(s ^ 0xe7a1),
                )?;
                for (e, ep) in m.iter().zip(&eps) {
                    if !e.success {
                        if e.steps >= ep.max_steps {
                            step_limits += 1;
                        } else {
                            wrong_stops += 1;
                        }
                    }
                }
                steps += m.iter().map(|e| e.steps as f64).sum::<f64>();
                dtg += m.iter().map(|e| e.distance_to_goal as f64).sum::<f64>();
                count += m.len();
                per_seed.push(summarize(s, &m));
            }
            let row = ResultRow::from_seeds(
                cell.task.name(),
                cell.modality.name(),
                cell.difficulty_name(),
                kind,
                per_seed,
            );
            log(&format!(
                "{} {} {} {}: success {:.1} ± {:.1} %, SPL {:.1} ± {:.1} %, mean {:.0} steps, \
                 {:.2} m to the goal at the end; failed: {} STOPs away from the goal, {} at \
                 the step limit",
                row.task,
                row.modality,
                row.difficulty,
                kind.name(),
                100.0 * row.success,
                100.0 * row.success_std,
                100.0 * row.spl,
                100.0 * row.spl_std,
                steps / count.max(1) as f64,
                dtg / count.max(1) as f64,
                wrong_stops,
                step_limits
            ));
            rows.push(row);
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oracle_succeeds_and_random_mostly_fails_on_test_houses() {
        let scenes = SceneSet::parse("test", None, Some(3)).unwrap();
        let worlds = Arc::new(WorldCache::new(NavConfig::default(), 8));
        let cell = EvalCell {
            task: TaskKind::ObjectNav,
            modality: GoalModality::Label,
            difficulty: None,
        };
        let eps = cell_episodes(&cell, &scenes, 0, 4, &worlds).unwrap();
        assert!(eps.iter().all(|e| scenes.seeds.contains(&e.scene_seed)));
        // Same seed, same episodes.
        assert_eq!(eps, cell_episodes(&cell, &scenes, 0, 4, &worlds).unwrap());
        let oracle = run_episodes(
            AgentKind::Oracle,
            None,
            &cell,
            &eps,
            worlds.clone(),
            32,
            4,
            1,
        )
        .unwrap();
        assert_eq!(summarize(0, &oracle).success, 1.0);
        let random = run_episodes(AgentKind::Random, None, &cell, &eps, worlds, 32, 4, 1).unwrap();
        assert!(summarize(0, &random).success <= 0.5);
    }

    #[test]
    fn with_a_reach_head_stop_comes_from_it_alone() {
        use zsel_node::model_files::{build_reach_head, Manifest, Model};
        use zsel_node::nn::Kernels;
        let dev = Device::Cpu;
        let model = Model::init(Manifest::reference(32), 5, Kernels::Stock, &dev).unwrap();
        let head = build_reach_head(&model.manifest, GoalModality::Image, 6, &dev).unwrap();
        let scenes = SceneSet::parse("test", None, Some(2)).unwrap();
        let worlds = Arc::new(WorldCache::new(NavConfig::default(), 4));
        let cell = EvalCell {
            task: TaskKind::ImageNav,
            modality: GoalModality::Image,
            difficulty: Some(Difficulty::Easy),
        };
        let eps = cell_episodes(&cell, &scenes, 0, 2, &worlds).unwrap();
        let offsets = zsel_node::model_files::build_goal_offset_head(
            &model.manifest,
            GoalModality::Image,
            7,
            &dev,
        )
        .unwrap();
        let agent_with =
            |threshold: f32, reach_steps: u32, last_mile_side: Option<f32>| EvalAgent {
                observation: &model.observation.net,
                policy: &model.policy.net,
                goal_encoder: model.goal_encoders[&GoalModality::Image].net.as_ref(),
                sample: true,
                stop_threshold: Some(threshold),
                reach: Some(ReachStop {
                    head: &head.net,
                    view: ViewEncoder {
                        view: zsel_node::goal::ReachView::Image,
                        encoder: model.goal_encoders[&GoalModality::Image].net.as_ref(),
                    },
                }),
                reach_steps,
                moves: HeadMoves {
                    last_mile_side,
                    ..HeadMoves::NONE
                },
                move_temperature: 1.0,
                goal_offset: Some(&offsets.net),
                goal_locator: None,
            };
        let run_with = |threshold: f32, reach_steps: u32, last_mile_side: Option<f32>| {
            let agent = agent_with(threshold, reach_steps, last_mile_side);
            run_episodes(
                AgentKind::Zsel,
                Some(&agent),
                &cell,
                &eps,
                worlds.clone(),
                32,
                2,
                3,
            )
            .unwrap()
        };
        let run = |threshold: f32, reach_steps: u32| run_with(threshold, reach_steps, None);
        // Threshold 0: the head's first probability already reaches it; with three steps in a
        // row, its third.
        assert!(run(0.0, 1).iter().all(|m| m.steps == 1));
        assert!(run(0.0, 3).iter().all(|m| m.steps == 3));
        // Threshold 1: a fresh head never gets there, and the policy's STOP is masked.
        let full = run(1.0, 1);
        assert!(full.iter().zip(&eps).all(|(m, e)| m.steps == e.max_steps));
        // … unless the policy's own STOP may decide beside it: from 0, it STOPs at once.
        let mut both = agent_with(1.0, 1, None);
        both.moves.policy_stop_from = Some(0.0);
        let stopped = run_episodes(
            AgentKind::Zsel,
            Some(&both),
            &cell,
            &eps,
            worlds.clone(),
            32,
            2,
            3,
        )
        .unwrap();
        assert!(stopped.iter().all(|m| m.steps == 1), "{stopped:?}");
        // A last mile from any side distance: a quarter turn, 1–3 steps, then the STOP.
        let walked = run_with(0.0, 1, Some(1e-6));
        assert!(
            walked.iter().all(|m| (5..=7).contains(&m.steps)),
            "{walked:?}"
        );
        // An observer sees the policy's own STOP probability, not the head's that replaced it.
        let agent = agent_with(1.0, 1, None);
        let mut seen = Vec::new();
        let short: Vec<Episode> = eps
            .iter()
            .map(|e| Episode {
                max_steps: 4,
                ..e.clone()
            })
            .collect();
        run_episodes_observed(
            AgentKind::Zsel,
            Some(&agent),
            &cell,
            &short,
            worlds.clone(),
            32,
            2,
            3,
            Some(&mut |s| {
                seen.extend(s.signals.iter().map(|g| (g.policy_stop, g.reach.unwrap())));
                Ok(())
            }),
        )
        .unwrap();
        assert!(!seen.is_empty());
        assert!(
            seen.iter()
                .all(|&(policy, reach)| (0.0..=1.0).contains(&policy) && policy != reach),
            "{seen:?}"
        );
    }

    #[test]
    fn scene_sets_and_task_filters_parse_or_explain() {
        let s = SceneSet::parse("test", Some("2000000..2000005"), None).unwrap();
        assert_eq!(s.seeds.len(), 5);
        assert!(SceneSet::parse("test", Some("5..5"), None).is_err());
        assert!(SceneSet::parse("nope", None, None)
            .unwrap_err()
            .to_string()
            .contains("--split"));
        assert_eq!(default_cells(&[]).unwrap().len(), 8);
        assert_eq!(default_cells(&["objectnav".into()]).unwrap().len(), 3);
        assert!(default_cells(&["flynav".into()]).is_err());
    }
}
