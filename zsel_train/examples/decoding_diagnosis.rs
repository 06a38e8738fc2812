//! Where does the shipped decoding lose its SPL? Runs a model's full decoding (reach-head STOP,
//! homing, goal memory, last mile — what `zsel_train eval` runs, on the same episodes and
//! seeds) on validation ImageNav episodes and follows every walk: the path walked when the goal
//! first comes into sight within 3 m (a clear sight line inside the 90° view), at the first
//! step a STOP would succeed, and at the end. Prints the cell's success and SPL (the
//! evaluation's own, for a check) and the SPL the same walks would have had with a perfect STOP
//! at their first arrival, and with the shortest path walked on from the first sight; splits the
//! failures into STOPs before ever arriving, STOPs after leaving the goal, and the step limit.
//!
//! ORACLE bounds what recognising the first arrival would buy: `look` turns the agent once
//! around on the spot (eleven 30° turns) at its first arrival, `face` turns it there to the
//! goal view's heading; the decoding goes on from there (a STOP it decides is kept).
//!
//! `cargo run --release -p zsel_train --example decoding_diagnosis -- MODEL_DIR [EPISODES]
//! [DIFFICULTY|all] [FIRST_HOUSES] [none|look|face] [SEED]` (SEED: `eval`'s seed index, 0 by
//! default)

use std::path::Path;

use anyhow::{Context, Result};
use zsel_msgs::Action;
use zsel_node::agent::LOOK_TURNS;
use zsel_sim_bridge::scene::wrap_angle;
use zsel_train::eval::{eval_env_config, EvalCell};
use zsel_train::goal_sight::GoalSight;
use zsel_train::pipeline::EvalSetup;

/// Sight distance (m): the goal is in view and this near.
const SIGHT_M: f32 = 3.0;

/// One episode's walk: (path walked, geodesic distance left) at moments of interest.
#[derive(Default, Clone, Copy)]
struct Walk {
    path: f32,
    last: Option<glam::Vec2>,
    at_sight: Option<(f32, f32)>,
    at_arrival: Option<f32>,
    /// The agent's heading off the goal view's (°) at the first arrival.
    heading_off_at_arrival: Option<f32>,
    /// It stood where a STOP succeeds and then left.
    left_goal: bool,
    was_in: bool,
    /// Oracle turns still to make (`look`), or turning to the goal view's heading (`face`).
    oracle_turns: u32,
    facing: bool,
}

/// An oracle intervention at the first arrival.
#[derive(Clone, Copy, PartialEq)]
enum Oracle {
    None,
    Look,
    Face,
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args.get(1).context(
        "usage: decoding_diagnosis MODEL_DIR [EPISODES] [DIFFICULTY|all] [FIRST_HOUSES]",
    )?;
    let count: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(150);
    let wanted = args.get(3).map(String::as_str).unwrap_or("all");
    let houses: usize = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(30);
    let oracle = match args.get(5).map(String::as_str).unwrap_or("none") {
        "none" => Oracle::None,
        "look" => Oracle::Look,
        "face" => Oracle::Face,
        other => anyhow::bail!("ORACLE is none, look or face, not {other:?}"),
    };
    let seed: u64 = args.get(6).map(|s| s.parse()).transpose()?.unwrap_or(0);
    let (setup, cells) = EvalSetup::imagenav_validation(Path::new(dir), houses, wanted)?;
    for cell in &cells {
        diagnose(&setup, cell, count, oracle, seed)?;
    }
    Ok(())
}

fn diagnose(
    setup: &EvalSetup,
    cell: &EvalCell,
    count: usize,
    oracle: Oracle,
    seed: u64,
) -> Result<()> {
    let half_fov = eval_env_config(cell, setup.resolution())
        .camera
        .hfov_deg
        .to_radians()
        / 2.0;
    let mut walks = vec![Walk::default(); count];
    let (episodes, metrics) = setup.walk_cell(cell, count, seed, &mut |k, env, action, _| {
        let walk = &mut walks[k];
        let at = GoalSight::of(env)?;
        let (pose, world, target, distance) = (at.pose, at.world, at.target, at.distance);
        let here = pose.position;
        if let Some(last) = walk.last {
            walk.path += (here - last).length();
        }
        walk.last = Some(here);
        let seen = at.in_sight(half_fov, SIGHT_M);
        if seen && walk.at_sight.is_none() {
            walk.at_sight = Some((walk.path, distance));
        }
        let inside = target.reached(world, here);
        if inside && walk.at_arrival.is_none() {
            walk.at_arrival = Some(walk.path);
            match oracle {
                Oracle::None => {}
                Oracle::Look => walk.oracle_turns = LOOK_TURNS,
                Oracle::Face => walk.facing = true,
            }
            walk.heading_off_at_arrival = env
                .goal_heading()
                .map(|g| wrap_angle(pose.heading - g).abs().to_degrees());
        }
        if *action == Action::Stop {
            (walk.oracle_turns, walk.facing) = (0, false);
        } else if walk.oracle_turns > 0 {
            walk.oracle_turns -= 1;
            *action = Action::TurnLeft;
        } else if walk.facing {
            let off = env
                .goal_heading()
                .map_or(0.0, |g| wrap_angle(g - pose.heading).to_degrees());
            if off.abs() <= 15.0 {
                walk.facing = false;
            } else {
                *action = if off > 0.0 {
                    Action::TurnLeft
                } else {
                    Action::TurnRight
                };
            }
        }
        walk.left_goal |= walk.was_in && !inside;
        walk.was_in = inside;
        Ok(())
    })?;
    let n = metrics.len().max(1) as f32;
    let pct = |x: f32| 100.0 * x / n;
    let success = metrics.iter().filter(|m| m.success).count() as f32;
    let spl: f32 = metrics.iter().map(|m| m.spl).sum();
    let spl_for = |path: &dyn Fn(&Walk) -> Option<f32>| -> f32 {
        metrics
            .iter()
            .zip(&walks)
            .filter_map(|(m, w)| {
                let p = path(w)?;
                Some(m.start_distance / p.max(m.start_distance).max(1e-3))
            })
            .sum()
    };
    let perfect_stop = spl_for(&|w| w.at_arrival);
    let shortcut = spl_for(&|w| {
        let arrival = w.at_arrival?;
        Some(w.at_sight.map_or(arrival, |(p, d)| (p + d).min(arrival)))
    });
    let arrived = walks.iter().filter(|w| w.at_arrival.is_some()).count() as f32;
    println!(
        "== imagenav/image/{} · {} episodes (seed {seed}), full decoding{} ==",
        cell.difficulty_name(),
        metrics.len(),
        match oracle {
            Oracle::None => "",
            Oracle::Look => ", an oracle look around at the first arrival",
            Oracle::Face => ", an oracle turn to the goal view's heading at the first arrival",
        }
    );
    println!(
        "success {:.1}, SPL {:.1}; arrived at some step {:.1}; SPL with a perfect STOP at the first arrival {:.1}; and with the shortest path on from the first sight within {SIGHT_M} m {:.1}",
        pct(success),
        pct(spl),
        pct(arrived),
        pct(perfect_stop),
        pct(shortcut)
    );
    // Per success: the path's parts against the shortest path.
    let wins: Vec<(&_, &Walk)> = metrics
        .iter()
        .zip(&walks)
        .filter(|(m, _)| m.success)
        .collect();
    let mean = |f: &dyn Fn(&zsel_sim_bridge::metrics::EpisodeMetrics, &Walk) -> f32| {
        wins.iter().map(|(m, w)| f(m, w)).sum::<f32>() / wins.len().max(1) as f32
    };
    println!(
        "successes: path / shortest {:.2}; walked before the first sight {:.2} m, from there to the STOP {:.2} m (shortest from the sight {:.2} m), shortest from the start {:.2} m; sighted {:.1} %",
        mean(&|m, _| m.path_length / m.start_distance.max(1e-3)),
        mean(&|_, w| w.at_sight.map_or(0.0, |(p, _)| p)),
        mean(&|m, w| w.at_sight.map_or(m.path_length, |(p, _)| m.path_length - p)),
        mean(&|_, w| w.at_sight.map_or(0.0, |(_, d)| d)),
        mean(&|m, _| m.start_distance),
        100.0 * wins.iter().filter(|(_, w)| w.at_sight.is_some()).count() as f32
            / wins.len().max(1) as f32,
    );
    println!(
        "successes: from the first sight to the first arrival {:.2} m, from the first arrival to the STOP {:.2} m",
        mean(&|_, w| match (w.at_sight, w.at_arrival) {
            (Some((s, _)), Some(a)) => (a - s).max(0.0),
            _ => 0.0,
        }),
        mean(&|m, w| w.at_arrival.map_or(0.0, |a| m.path_length - a)),
    );
    // How the agent faces when it first arrives: the head knows the goal only facing its view.
    let offs: Vec<f32> = walks
        .iter()
        .filter_map(|w| w.heading_off_at_arrival)
        .collect();
    let within = |deg: f32| {
        100.0 * offs.iter().filter(|o| **o <= deg).count() as f32 / offs.len().max(1) as f32
    };
    println!(
        "first arrivals facing within 30° / 60° / 90° of the goal view's heading: {:.1} / {:.1} / {:.1} % of {}",
        within(30.0),
        within(60.0),
        within(90.0),
        offs.len()
    );
    let (mut never, mut left, mut limit) = (0, 0, 0);
    for ((m, w), ep) in metrics.iter().zip(&walks).zip(&episodes) {
        if m.success {
            continue;
        }
        if m.steps >= ep.max_steps {
            limit += 1;
        } else if w.at_arrival.is_some() {
            left += 1;
        } else {
            never += 1;
        }
    }
    let limit_arrived = metrics
        .iter()
        .zip(&walks)
        .zip(&episodes)
        .filter(|((m, w), ep)| !m.success && m.steps >= ep.max_steps && w.at_arrival.is_some())
        .count();
    println!(
        "failures: STOP without ever arriving {never}, STOP away after arriving {left}, step limit {limit} (of which arrived at some step {limit_arrived})"
    );
    Ok(())
}
