//! Is it the walking or the stopping? Runs a model's policy on validation episodes with STOP
//! never taken (sampled, STOP masked out) for the full step limit, and records at every step
//! whether a STOP there would have succeeded, the policy's STOP probability and (models with a
//! reach head) the head's probability. Prints how many episodes ever reach a successful-stop
//! place (the navigation ceiling) and, per threshold, the success that "STOP at the first step
//! whose probability reaches t" would have had on these paths, for the policy and the head.
//!
//! With SCAN_EVERY, it also renders a look-around (the eleven other 30° headings) at every
//! SCAN_EVERY-th step and prints "STOP at the first step where the head, or a look-around's
//! best heading, reaches t", with the turns counted against the step limit.
//!
//! Where the head reaches 0.8 it also walks up to four MOVE_FORWARDs ahead and prints the
//! climb rules: forward until the head's probability drops (at most 2–4 moves), then STOP.
//!
//! `cargo run --release -p zsel_train --example stop_diagnosis -- MODEL_DIR [EPISODES] [CELL|all]
//! [SCAN_EVERY]` (CELL e.g. imagenav/image/medium, the default; objectnav/label; roomnav/label)

use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
use rayon::prelude::*;
use zsel_node::agent::reach_in_a_row;
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::render::FrameMut;
use zsel_sim_bridge::scene::Pose;
use zsel_sim_bridge::task::WorldCache;
use zsel_train::cli::SceneArgs;

use zsel_train::eval::{cell_episodes, default_cells, eval_env_config, EvalCell, ReachStop};
use zsel_train::masked_walk::{walk_masked, WalkStep, WalkViews};
use zsel_train::pipeline::EvalSetup;

/// Which probability of a step a threshold applies to.
type Probability = fn(&StepRecord) -> f32;

/// One step of a STOP-masked path.
#[derive(Clone, Copy)]
struct StepRecord {
    /// A STOP here would have succeeded.
    success: bool,
    /// Geodesic distance (m) to the goal (infinite where unreachable).
    distance: f32,
    /// A STOP after one / two more MOVE_FORWARDs (exact motion, collisions stop) would succeed.
    forward_success: [bool; 2],
    /// The policy's STOP probability.
    p_stop: f32,
    /// The reach head's probability (0 without a head).
    p_reach: f32,
    /// The head probability a STOP sees when the decoding asks for two steps in a row
    /// (`reach_steps_by_modality: 2`).
    p_reach_twice: f32,
    /// … three steps in a row.
    p_reach_thrice: f32,
    /// At a look-around step: the head's highest probability over the twelve 30° headings at
    /// this position.
    p_scan: Option<f32>,
    /// Where the head reaches `CLIMB_FROM`: the head's probability and whether a STOP would
    /// succeed after each of `CLIMB_MOVES` more MOVE_FORWARDs (exact motion, collisions stop).
    climb: Option<ForwardChain>,
    /// Where the goal pose lies from here: metres ahead, metres to the left, and the goal
    /// view's heading minus this one's (degrees, −180..180); None without a pose goal.
    goal_from_here: Option<[f32; 3]>,
    /// With a goal-offset head, where the head reaches `CLIMB_FROM`: whether a STOP succeeds
    /// after the last mile (`last_mile_moves`, one step forward where it does not turn) from
    /// each of `LAST_MILE_SIDES`.
    last_mile: Option<[bool; LAST_MILE_SIDES.len()]>,
}

/// Side distances (m) the last-mile rows try.
const LAST_MILE_SIDES: [f32; 3] = [0.5, 0.7, 0.9];

/// The lowest head probability whose forward chain is recorded (the climb rules' thresholds
/// start here).
const CLIMB_FROM: f32 = 0.8;
/// MOVE_FORWARDs recorded past a step the head reaches `CLIMB_FROM`.
const CLIMB_MOVES: usize = 4;
/// After each of those moves: the head's probability, and whether a STOP there succeeds.
type ForwardChain = [(f32, bool); CLIMB_MOVES];

/// New headings a look-around sees (30° apart, beyond the current one).
const SCAN_TURNS: usize = 11;
/// Steps a look-around costs: a full circle of 30° turns, back to where it began.
const SCAN_STEPS: usize = 12;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args
        .get(1)
        .context("usage: stop_diagnosis MODEL_DIR [EPISODES] [CELL|all] [SCAN_EVERY]")?;
    let count: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(30);
    let wanted = args
        .get(3)
        .map(String::as_str)
        .unwrap_or("imagenav/image/medium");
    let scan_every: usize = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(0);
    let scenes = SceneArgs {
        split: "val".into(),
        scene_seeds: None,
        max_houses: Some(30),
    };
    let setup = EvalSetup::load(Path::new(dir), &scenes, zsel_node::nn::Kernels::Zsel)?;
    let cells: Vec<EvalCell> = default_cells(&[])?
        .into_iter()
        .filter(|c| wanted == "all" || cell_name(c) == wanted)
        .collect();
    if cells.is_empty() {
        let names: Vec<String> = default_cells(&[])?.iter().map(cell_name).collect();
        anyhow::bail!("CELL must be all or one of {names:?}, got {wanted:?}");
    }
    for cell in &cells {
        diagnose(&setup, cell, count, scan_every)?;
    }
    Ok(())
}

/// `task/modality[/difficulty]`.
fn cell_name(c: &EvalCell) -> String {
    match c.difficulty {
        Some(_) => format!("{}/{}/{}", c.task, c.modality, c.difficulty_name()),
        None => format!("{}/{}", c.task, c.modality),
    }
}

/// One cell's STOP-masked paths and the threshold tables.
fn diagnose(setup: &EvalSetup, cell: &EvalCell, count: usize, scan_every: usize) -> Result<()> {
    let cell = *cell;
    let agent = setup
        .agent_for(cell.modality, true, &|_| None)
        .context("model has no encoder for the modality")?;
    let worlds = Arc::new(WorldCache::new(NavConfig::default(), 64));
    let episodes = cell_episodes(&cell, &setup.scenes, 0, count, &worlds)?;
    let config = eval_env_config(&cell, setup.resolution());
    let n = episodes.len();
    let mut trace: Vec<Vec<StepRecord>> = vec![Vec::new(); n];
    let reach = setup.reach_stop(cell.modality);
    let offset_head = setup
        .model
        .goal_offset_heads
        .get(&cell.modality)
        .map(|p| &p.net);
    walk_masked(
        &agent,
        reach.map_or(WalkViews::None, WalkViews::Reach),
        &episodes,
        config,
        worlds,
        77,
        5,
        &mut |w| {
            let p_reach: Vec<f32> = match (reach, w.views) {
                (Some(r), Some(v)) => r.head.probabilities(v, w.goals)?.to_vec1()?,
                _ => vec![0.0; n],
            };
            let p_scan: Vec<Option<f32>> = match (reach, w.views) {
                (Some(r), Some(_)) if scan_every > 0 && w.step % scan_every == 0 => {
                    look_around(&r, w, &p_reach)?
                }
                _ => vec![None; n],
            };
            let offsets: Vec<Option<[f32; 2]>> = match (offset_head, w.views) {
                (Some(h), Some(v)) => h.offsets(v, w.goals)?.into_iter().map(Some).collect(),
                _ => vec![None; n],
            };
            let climb: Vec<Option<ForwardChain>> = match (reach, w.views) {
                (Some(r), Some(_)) => forward_chains(&r, w, &p_reach)?,
                _ => vec![None; n],
            };
            for i in (0..n).filter(|&i| w.live[i]) {
                let env = &w.envs[i];
                let distance = env
                    .target()
                    .zip(env.world())
                    .zip(env.pose())
                    .and_then(|((t, world), p)| t.distance(world, p.position))
                    .unwrap_or(f32::INFINITY);
                let forward_success = forward_success(env)?;
                let goal_from_here = goal_from_here(env);
                let last_mile = match offsets[i] {
                    Some(o) if p_reach[i] >= CLIMB_FROM => last_mile_success(env, o),
                    _ => None,
                };
                let t = &trace[i];
                let before: Vec<f32> = t[t.len().saturating_sub(2)..]
                    .iter()
                    .map(|s| s.p_reach)
                    .collect();
                trace[i].push(StepRecord {
                    success: w.success[i],
                    distance,
                    forward_success,
                    p_stop: w.probs[i][0],
                    p_reach: p_reach[i],
                    p_reach_twice: reach_in_a_row(p_reach[i], &before, 2),
                    p_reach_thrice: reach_in_a_row(p_reach[i], &before, 3),
                    p_scan: p_scan[i],
                    climb: climb[i],
                    goal_from_here,
                    last_mile,
                });
            }
            Ok(())
        },
    )?;
    let reached: Vec<Option<usize>> = trace
        .iter()
        .map(|t| t.iter().position(|s| s.success))
        .collect();
    let ever = reached.iter().filter(|r| r.is_some()).count();
    let mut first: Vec<usize> = reached.iter().flatten().copied().collect();
    first.sort();
    println!(
        "{}: {n} episodes; a successful STOP place is reached in {ever} ({:.1} %), first at step \
         (median) {:?}",
        cell_name(&cell),
        100.0 * ever as f64 / n as f64,
        first.get(first.len() / 2)
    );
    let (mut p_in, mut n_in, mut p_out, mut n_out) = (0.0f64, 0usize, 0.0f64, 0usize);
    for t in &trace {
        for &StepRecord {
            success: ok,
            p_stop: p,
            ..
        } in t
        {
            if ok {
                p_in += p as f64;
                n_in += 1;
            } else {
                p_out += p as f64;
                n_out += 1;
            }
        }
    }
    println!(
        "mean p(STOP): {:.3} at successful-stop places ({n_in} steps), {:.3} elsewhere ({n_out} \
         steps)",
        p_in / n_in.max(1) as f64,
        p_out / n_out.max(1) as f64
    );
    let policy: (&str, Probability) = ("policy p(STOP)", |s| s.p_stop);
    let heads: &[(&str, Probability)] = if reach.is_some() { &HEAD_RULES } else { &[] };
    for (name, prob) in std::iter::once(&policy).chain(heads) {
        first_reach_table(&cell, name, &trace, *prob, |s| s.success);
    }
    if reach.is_some() {
        wrong_stop_distances(&trace, |s| s.p_reach);
        wrong_stop_places(&trace, |s| s.p_reach);
        for (name, prob) in heads {
            for k in 0..2 {
                let rule = format!("{name} then {} forward", k + 1);
                first_reach_table(&cell, &rule, &trace, *prob, |s| s.forward_success[k]);
            }
        }
    }
    if offset_head.is_some() {
        for k in 0..LAST_MILE_SIDES.len() {
            last_mile_table(&cell, k, &trace);
        }
    }
    if reach.is_some() {
        for (name, prob) in heads {
            for moves in 2..=CLIMB_MOVES {
                climb_table(&cell, name, moves, &trace, *prob);
            }
        }
    }
    if scan_every > 0 && reach.is_some() {
        for every in [scan_every, 2 * scan_every, 4 * scan_every] {
            scan_table(&cell, &trace, every, scan_every);
        }
    }
    Ok(())
}

/// The head's highest probability over the twelve headings at each live row's position: the
/// current view's `p_reach` and eleven more rendered 30° apart.
fn look_around(
    reach: &ReachStop<'_>,
    w: &WalkStep<'_>,
    p_reach: &[f32],
) -> Result<Vec<Option<f32>>> {
    let mut at = Vec::new();
    for i in (0..w.live.len()).filter(|&i| w.live[i]) {
        let pose = w.envs[i].pose().context("pose")?;
        for k in 0..SCAN_TURNS {
            let mut turned = pose;
            turned.heading += (k + 1) as f32 * 30f32.to_radians();
            at.push((i, turned));
        }
    }
    let p = head_at_poses(reach, w, &at)?;
    let mut out = vec![None; w.live.len()];
    for (turns, rows) in p.chunks(SCAN_TURNS).zip(at.chunks(SCAN_TURNS)) {
        let i = rows[0].0;
        out[i] = Some(turns.iter().copied().fold(p_reach[i], f32::max));
    }
    Ok(out)
}

/// The head's probability for row i's goal at each (i, pose) of `at`, rendered in row i's
/// world with its camera.
fn head_at_poses(
    reach: &ReachStop<'_>,
    w: &WalkStep<'_>,
    at: &[(usize, Pose)],
) -> Result<Vec<f32>> {
    let Some(&(first, _)) = at.first() else {
        return Ok(Vec::new());
    };
    let cam = w.envs[first].camera();
    let len = cam.width() * cam.height() * 3;
    let mut pixels = vec![0u8; at.len() * len];
    pixels
        .par_chunks_mut(len)
        .zip(at)
        .try_for_each(|(rgb, (i, pose))| -> Result<()> {
            let world = w.envs[*i].world().context("world")?;
            world
                .renderer
                .render(
                    cam,
                    pose,
                    FrameMut {
                        rgb,
                        depth: None,
                        semantic: None,
                    },
                )
                .map_err(|e| anyhow::anyhow!("render at a diagnosis pose: {e}"))
        })?;
    let dev = Device::Cpu;
    let idx: Vec<u32> = at.iter().map(|(i, _)| *i as u32).collect();
    let goals = w.goals.rows(&Tensor::from_vec(idx, at.len(), &dev)?)?;
    reach.probabilities(&pixels, at.len(), cam.width(), &goals, &dev)
}

/// "STOP at the first step whose head probability reaches t, looking around every `every`
/// steps": success per threshold, with the look-arounds' turns counted against the episode's
/// step limit (the recorded path's length).
fn scan_table(cell: &EvalCell, trace: &[Vec<StepRecord>], every: usize, recorded_every: usize) {
    let thresholds = [0.8f32, 0.85, 0.9, 0.93, 0.95, 0.97, 0.98, 0.99];
    let rule = format!("look around every {every}");
    threshold_table(cell, &rule, &thresholds, trace.len(), |t| {
        let (mut success, mut early) = (0, 0);
        for tr in trace {
            let mut spent = 0;
            for (step, s) in tr.iter().enumerate() {
                if spent >= tr.len() {
                    break;
                }
                let scan = (step % every == 0 && step % recorded_every == 0)
                    .then_some(s.p_scan)
                    .flatten();
                if scan.unwrap_or(s.p_reach) >= t {
                    match s.success {
                        true => success += 1,
                        false => early += 1,
                    }
                    break;
                }
                spent += 1 + if scan.is_some() { SCAN_STEPS } else { 0 };
            }
        }
        (success, early)
    });
}

/// For each live row whose head probability reaches `CLIMB_FROM`: the head's probability and a
/// STOP's success after each of `CLIMB_MOVES` MOVE_FORWARDs from its pose.
fn forward_chains(
    reach: &ReachStop<'_>,
    w: &WalkStep<'_>,
    p_reach: &[f32],
) -> Result<Vec<Option<ForwardChain>>> {
    let mut at = Vec::new();
    let mut success = Vec::new();
    for i in (0..w.live.len()).filter(|&i| w.live[i] && p_reach[i] >= CLIMB_FROM) {
        let walk = forward_walk(&w.envs[i], CLIMB_MOVES).context("a pose goal's walk")?;
        for (pose, reached) in walk {
            at.push((i, pose));
            success.push(reached);
        }
    }
    let p = head_at_poses(reach, w, &at)?;
    let mut out = vec![None; w.live.len()];
    for (k, rows) in at.chunks(CLIMB_MOVES).enumerate() {
        let mut chain: ForwardChain = [(0.0, false); CLIMB_MOVES];
        for (j, c) in chain.iter_mut().enumerate() {
            *c = (p[k * CLIMB_MOVES + j], success[k * CLIMB_MOVES + j]);
        }
        out[rows[0].0] = Some(chain);
    }
    Ok(out)
}

/// "Once the head reaches t, MOVE_FORWARD while its probability does not drop, at most `moves`
/// times, then STOP": the STOP lands on the first pose whose probability is below the one
/// before it, or after `moves` moves. With `moves` 1 it is "then 1 forward".
fn climb_table(
    cell: &EvalCell,
    name: &str,
    moves: usize,
    trace: &[Vec<StepRecord>],
    prob: Probability,
) {
    let rule = format!("{name} then climb {moves}");
    fired_table(cell, &rule, &climb_thresholds(), trace, prob, |s| {
        // The single-view probability starts the climb, whatever rule fired.
        let chain = s
            .climb
            .expect("a chain is recorded wherever the head reaches CLIMB_FROM");
        let mut last = s.p_reach;
        for &(p, reached) in &chain[..moves] {
            if p < last {
                return reached;
            }
            last = p;
        }
        chain[moves - 1].1
    });
}

/// The thresholds of the rules that need a step's forward moves recorded (`CLIMB_FROM` up).
fn climb_thresholds() -> Vec<f32> {
    THRESHOLDS
        .iter()
        .copied()
        .filter(|&t| t >= CLIMB_FROM)
        .collect()
}

/// Whether a STOP succeeds after the last mile from each of `LAST_MILE_SIDES`, with the goal
/// where `offset` puts it (exact motion); None without a running episode.
fn last_mile_success(
    env: &zsel_sim_bridge::env::Env,
    offset: [f32; 2],
) -> Option<[bool; LAST_MILE_SIDES.len()]> {
    let mut out = [false; LAST_MILE_SIDES.len()];
    for (o, side) in out.iter_mut().zip(LAST_MILE_SIDES) {
        let moves = zsel_node::agent::last_mile_moves(Some(offset), Some(side), 1);
        *o = walk_from(env, &moves)?
            .last()
            .is_some_and(|(_, reached)| *reached);
    }
    Some(out)
}

/// "Once the head reaches t: the decoding's last mile (`last_mile_moves` from side distance
/// `LAST_MILE_SIDES[k]`: a quarter turn and 1–3 steps where the goal-offset head puts the goal
/// that far to one side, else one step forward), then STOP".
fn last_mile_table(cell: &EvalCell, k: usize, trace: &[Vec<StepRecord>]) {
    let rule = format!("reach head then last mile (side {} m)", LAST_MILE_SIDES[k]);
    fired_table(
        cell,
        &rule,
        &climb_thresholds(),
        trace,
        |s| s.p_reach,
        |s| {
            s.last_mile
                .expect("recorded where the head reaches CLIMB_FROM")[k]
        },
    );
}

/// Whether a STOP after one and after two MOVE_FORWARDs from the row's pose would succeed.
fn forward_success(env: &zsel_sim_bridge::env::Env) -> Result<[bool; 2]> {
    Ok(forward_walk(env, 2).map_or([false; 2], |w| [w[0].1, w[1].1]))
}

/// The poses `moves` MOVE_FORWARDs from the row's pose pass, each with whether a STOP there
/// would succeed; None without a running episode.
fn forward_walk(env: &zsel_sim_bridge::env::Env, moves: usize) -> Option<Vec<(Pose, bool)>> {
    walk_from(env, &vec![zsel_msgs::Action::MoveForward; moves])
}

/// The poses `actions` take the row through from its pose (exact motion, collisions stop),
/// each with whether a STOP there would succeed; None without a running episode.
fn walk_from(
    env: &zsel_sim_bridge::env::Env,
    actions: &[zsel_msgs::Action],
) -> Option<Vec<(Pose, bool)>> {
    let (target, world, mut pose) = (env.target()?, env.world()?, env.pose()?);
    let motion = zsel_sim_bridge::motion::MotionConfig::default();
    let mut rng = zsel_sim_bridge::scene::SimRng::new(0);
    let mut out = Vec::with_capacity(actions.len());
    for &action in actions {
        pose = zsel_sim_bridge::motion::step(&world.grid, pose, action, &motion, &mut rng).pose;
        out.push((pose, target.reached(world, pose.position)));
    }
    Some(out)
}

/// Where the head's wrong STOPs happen: for a few thresholds, the geodesic distance to the goal
/// at the first step the head reaches it, in bins — near misses call for a finer head, far ones
/// for a more discriminating one.
fn wrong_stop_distances(trace: &[Vec<StepRecord>], prob: Probability) {
    const BINS: [f32; 5] = [1.5, 2.5, 4.0, 8.0, f32::INFINITY];
    for t in [0.9f32, 0.95, 0.97] {
        let mut counts = [0usize; BINS.len()];
        let mut later = 0;
        for tr in trace {
            if let Some(k) = tr.iter().position(|s| prob(s) >= t) {
                let s = tr[k];
                if !s.success {
                    counts[BINS.iter().position(|b| s.distance < *b).unwrap_or(4)] += 1;
                    later += tr[k..].iter().any(|s| s.success) as usize;
                }
            }
        }
        println!(
            "reach head wrong STOPs at {t} by distance to the goal (m): <1.5 {}, 1.5-2.5 {}, \
             2.5-4 {}, 4-8 {}, >=8 {}; {later} of them reach a successful place later",
            counts[0], counts[1], counts[2], counts[3], counts[4]
        );
    }
}

/// The goal pose seen from the row's pose: [ahead m, left m, heading difference °].
fn goal_from_here(env: &zsel_sim_bridge::env::Env) -> Option<[f32; 3]> {
    let zsel_sim_bridge::task::EpisodeGoal::Pose { position } = env.target()?.goal else {
        return None;
    };
    let (pose, goal_heading) = (env.pose()?, env.goal_heading()?);
    let d = position - pose.position;
    let (sin, cos) = pose.heading.sin_cos();
    let turn = (goal_heading - pose.heading).to_degrees();
    let turn = (turn + 540.0).rem_euclid(360.0) - 180.0;
    Some([d.x * cos + d.y * sin, -d.x * sin + d.y * cos, turn])
}

/// Where, from the goal's point of view, the head's near wrong STOPs (< 2.5 m) happen after
/// one step forward: the goal pose ahead, behind or to the side, and how far the heading is
/// off — a STOP short of the goal facing its way can be walked in; one beside it or past it
/// needs turns.
fn wrong_stop_places(trace: &[Vec<StepRecord>], prob: Probability) {
    for t in [0.8f32, 0.9] {
        let (mut ahead, mut behind, mut side, mut facing) = (0, 0, 0, 0);
        let mut rows = Vec::new();
        for tr in trace {
            let Some(k) = tr.iter().position(|s| prob(s) >= t) else {
                continue;
            };
            let s = tr[k];
            let Some([f, l, turn]) = s.goal_from_here else {
                continue;
            };
            if s.forward_success[0] || s.distance >= 2.5 {
                continue;
            }
            match () {
                _ if l.abs() >= 0.75 => side += 1,
                _ if f >= 0.0 => ahead += 1,
                _ => behind += 1,
            }
            facing += (turn.abs() <= 30.0) as usize;
            rows.push(format!("({f:.2} {l:.2} {turn:.0})"));
        }
        println!(
            "reach head near wrong STOPs (< 2.5 m, then 1 forward) at {t}: goal ahead {ahead}, \
             behind {behind}, to the side (>= 0.75 m) {side}; facing its way (<= 30°) {facing}; \
             (ahead m, left m, heading °): {}",
            rows.join(" ")
        );
    }
}

/// The reach head's rules: one sure step, two and three in a row.
const HEAD_RULES: [(&str, Probability); 3] = [
    ("reach head", |s| s.p_reach),
    ("reach head twice", |s| s.p_reach_twice),
    ("reach head thrice", |s| s.p_reach_thrice),
];

/// The table of "STOP at the first step whose `prob` reaches t", a STOP at step s succeeding
/// where `succeeds(s)`.
fn first_reach_table(
    cell: &EvalCell,
    rule: &str,
    trace: &[Vec<StepRecord>],
    prob: Probability,
    succeeds: impl Fn(&StepRecord) -> bool,
) {
    fired_table(cell, rule, &THRESHOLDS, trace, prob, succeeds);
}

/// The same over `thresholds`.
fn fired_table(
    cell: &EvalCell,
    rule: &str,
    thresholds: &[f32],
    trace: &[Vec<StepRecord>],
    prob: Probability,
    succeeds: impl Fn(&StepRecord) -> bool,
) {
    threshold_table(cell, rule, thresholds, trace.len(), |t| {
        let (mut success, mut early) = (0, 0);
        for tr in trace {
            match tr.iter().find(|s| prob(s) >= t) {
                Some(s) if succeeds(s) => success += 1,
                Some(_) => early += 1,
                None => {}
            }
        }
        (success, early)
    });
}

/// Thresholds of the single-view rules.
const THRESHOLDS: [f32; 17] = [
    0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.93, 0.95, 0.97, 0.98, 0.99,
];

/// Prints, for each threshold, the success / wrong-STOP / never shares of `n` episodes that
/// `outcome(t)` = (successes, wrong STOPs) gives, and the best threshold.
fn threshold_table(
    cell: &EvalCell,
    rule: &str,
    thresholds: &[f32],
    n: usize,
    outcome: impl Fn(f32) -> (usize, usize),
) {
    let pct = |k: usize| 100.0 * k as f64 / n.max(1) as f64;
    let mut best = (0usize, f32::NAN);
    for &t in thresholds {
        let (success, early) = outcome(t);
        println!(
            "{rule} threshold {t}: success {:.1} %, wrong STOP {:.1} %, never {:.1} %",
            pct(success),
            pct(early),
            pct(n - success - early)
        );
        if success > best.0 {
            best = (success, t);
        }
    }
    println!(
        "BEST {} {rule}: threshold {} success {:.1} %",
        cell_name(cell),
        best.1,
        pct(best.0)
    );
}
