//! Where does the search lose its steps? Walks a model's policy on validation ImageNav episodes
//! with STOP masked (the paths the agent walks while the heads decide) and, at every step,
//! records whether the goal position is in sight (a clear sight line at eye height, within the
//! 90° field of view, within D metres), the image head's probability, whether a STOP would
//! succeed, and the room the agent stands in. Prints per cell how often and how early the goal
//! comes into sight, the head's first alarm (0.15, homing's threshold) and the first arrival,
//! how many of the never-arriving walks ever had the goal in sight, the rooms they covered, and
//! the SPL a perfect STOP at the first arrival would give (the walk's own ceiling).
//!
//! `cargo run --release -p zsel_train --example search_diagnosis -- MODEL_DIR [EPISODES]
//! [DIFFICULTY|all] [FIRST_HOUSES]`

use std::collections::HashSet;
use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result};
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::task::WorldCache;
use zsel_train::eval::{cell_episodes, eval_env_config, EvalCell};
use zsel_train::goal_sight::GoalSight;
use zsel_train::masked_walk::{walk_masked, WalkViews};
use zsel_train::pipeline::EvalSetup;

/// Sight distances (m) reported.
const SIGHT_M: [f32; 4] = [2.0, 3.0, 4.0, 6.0];
/// Homing's head threshold in the shipped decoding.
const ALARM: f32 = 0.15;

/// One episode's walk, as first-step indices (None: never) and totals.
#[derive(Default, Clone)]
struct Walk {
    first_sight: [Option<usize>; 4],
    first_alarm: Option<usize>,
    first_arrival: Option<usize>,
    /// Path length (m) when first arriving.
    path_at_arrival: f32,
    /// Path walked (m) and geodesic distance left (m) at the first sight within 3 m and at the
    /// head's first alarm: what a perfect walk from there on would add.
    at_sight: Option<(f32, f32)>,
    at_alarm: Option<(f32, f32)>,
    start_distance: f32,
    min_distance: f32,
    path: f32,
    last: Option<glam::Vec2>,
    rooms: HashSet<u8>,
    goal_room: Option<u8>,
    entered_goal_room: Option<usize>,
    rooms_in_house: usize,
    cells: HashSet<(i32, i32)>,
    last_heading: Option<f32>,
    /// Steps that moved, that turned, and that did neither (a MOVE_FORWARD into something).
    moved: usize,
    turned: usize,
    blocked: usize,
    /// The longest run of steps without leaving a 1 m neighbourhood of where it began.
    longest_stay: usize,
    stay_anchor: Option<(glam::Vec2, usize)>,
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args
        .get(1)
        .context("usage: search_diagnosis MODEL_DIR [EPISODES] [DIFFICULTY|all] [FIRST_HOUSES]")?;
    let count: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(60);
    let wanted = args.get(3).map(String::as_str).unwrap_or("all");
    let houses: usize = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(30);
    let (setup, cells) = EvalSetup::imagenav_validation(Path::new(dir), houses, wanted)?;
    for cell in &cells {
        diagnose(&setup, cell, count)?;
    }
    Ok(())
}

fn diagnose(setup: &EvalSetup, cell: &EvalCell, count: usize) -> Result<()> {
    let agent = setup
        .agent_for(cell.modality, true, &|_| None)
        .context("model has no image encoder")?;
    let reach = setup
        .reach_stop(cell.modality)
        .context("model has no image head")?;
    let worlds = Arc::new(WorldCache::new(NavConfig::default(), 64));
    let episodes = cell_episodes(cell, &setup.scenes, 0, count, &worlds)?;
    let config = eval_env_config(cell, setup.resolution());
    let half_fov = config.camera.hfov_deg.to_radians() / 2.0;
    let mut walks = vec![Walk::default(); episodes.len()];
    walk_masked(
        &agent,
        WalkViews::Reach(reach),
        &episodes,
        config,
        worlds,
        77,
        5,
        &mut |w| {
            let p = reach
                .head
                .probabilities(w.views.context("views")?, w.goals)?
                .to_vec1::<f32>()?;
            for (i, walk) in walks.iter_mut().enumerate() {
                if !w.live[i] {
                    continue;
                }
                let env = &w.envs[i];
                let at = GoalSight::of(env)?;
                let (pose, world, goal, distance) = (at.pose, at.world, at.goal, at.distance);
                let here = pose.position;
                if w.step == 0 {
                    walk.start_distance = distance;
                    walk.min_distance = distance;
                    walk.goal_room = world.scene.room_at(goal);
                    walk.rooms_in_house = world.scene.rooms().len();
                }
                walk.min_distance = walk.min_distance.min(distance);
                if let (Some(last), Some(heading)) = (walk.last, walk.last_heading) {
                    let moved = (here - last).length();
                    walk.path += moved;
                    if moved > 1e-4 {
                        walk.moved += 1;
                    } else if (pose.heading - heading).abs() > 1e-4 {
                        walk.turned += 1;
                    } else {
                        walk.blocked += 1;
                    }
                }
                walk.last = Some(here);
                walk.last_heading = Some(pose.heading);
                match walk.stay_anchor {
                    Some((anchor, since)) if (here - anchor).length() <= 1.0 => {
                        walk.longest_stay = walk.longest_stay.max(w.step - since);
                    }
                    _ => walk.stay_anchor = Some((here, w.step)),
                }
                walk.cells
                    .insert(((here.x * 2.0).floor() as i32, (here.y * 2.0).floor() as i32));
                if let Some(r) = world.scene.room_at(here) {
                    walk.rooms.insert(r);
                    if Some(r) == walk.goal_room && walk.entered_goal_room.is_none() {
                        walk.entered_goal_room = Some(w.step);
                    }
                }
                for (k, d) in SIGHT_M.iter().enumerate() {
                    if walk.first_sight[k].is_none() && at.in_sight(half_fov, *d) {
                        walk.first_sight[k] = Some(w.step);
                        if k == 1 {
                            walk.at_sight = Some((walk.path, distance));
                        }
                    }
                }
                if p[i] >= ALARM && walk.first_alarm.is_none() {
                    walk.first_alarm = Some(w.step);
                    walk.at_alarm = Some((walk.path, distance));
                }
                if w.success[i] && walk.first_arrival.is_none() {
                    walk.first_arrival = Some(w.step);
                    walk.path_at_arrival = walk.path;
                }
            }
            Ok(())
        },
    )?;
    report(cell, &walks);
    Ok(())
}

fn median(mut v: Vec<usize>) -> String {
    if v.is_empty() {
        return "-".into();
    }
    v.sort_unstable();
    v[v.len() / 2].to_string()
}

fn share(n: usize, of: usize) -> String {
    format!("{:.1} % ({n}/{of})", 100.0 * n as f64 / of.max(1) as f64)
}

fn report(cell: &EvalCell, walks: &[Walk]) {
    let n = walks.len();
    println!(
        "== imagenav/image/{} · {n} episodes, STOP masked ==",
        cell.difficulty_name()
    );
    let arrived: Vec<&Walk> = walks.iter().filter(|w| w.first_arrival.is_some()).collect();
    let never: Vec<&Walk> = walks.iter().filter(|w| w.first_arrival.is_none()).collect();
    println!(
        "arrive (a STOP would succeed) at some step: {}, median first step {}",
        share(arrived.len(), n),
        median(arrived.iter().filter_map(|w| w.first_arrival).collect())
    );
    for (k, d) in SIGHT_M.iter().enumerate() {
        let seen: Vec<usize> = walks.iter().filter_map(|w| w.first_sight[k]).collect();
        let never_seen = never.iter().filter(|w| w.first_sight[k].is_some()).count();
        println!(
            "goal in sight within {d} m: {}, median first step {}; of the never-arriving: {}",
            share(seen.len(), n),
            median(seen),
            share(never_seen, never.len())
        );
    }
    let alarms: Vec<usize> = walks.iter().filter_map(|w| w.first_alarm).collect();
    println!(
        "head ≥ {ALARM}: {}, median first step {}; of the never-arriving: {}",
        share(alarms.len(), n),
        median(alarms),
        share(
            never.iter().filter(|w| w.first_alarm.is_some()).count(),
            never.len()
        )
    );
    let gap = |w: &&Walk| match (w.first_sight[1], w.first_arrival) {
        (Some(s), Some(a)) if a >= s => Some(a - s),
        _ => None,
    };
    println!(
        "arrivals: median steps from first sight within 3 m to arrival {}; from the start {}",
        median(arrived.iter().filter_map(gap).collect()),
        median(arrived.iter().filter_map(|w| w.first_arrival).collect())
    );
    let spl: f32 = arrived
        .iter()
        .map(|w| w.start_distance / w.path_at_arrival.max(w.start_distance).max(1e-3))
        .sum::<f32>()
        / n.max(1) as f32;
    println!(
        "SPL of a perfect STOP at the first arrival: {:.1}",
        100.0 * spl
    );
    // The same arrivals with the walk after a moment replaced by the shortest path from there.
    let shortcut = |at: &dyn Fn(&Walk) -> Option<(f32, f32)>| {
        arrived
            .iter()
            .map(|w| {
                let path = at(w)
                    .map(|(p, d)| (p + d).min(w.path_at_arrival))
                    .unwrap_or(w.path_at_arrival);
                w.start_distance / path.max(w.start_distance).max(1e-3)
            })
            .sum::<f32>()
            / n.max(1) as f32
    };
    println!(
        "SPL of the same arrivals walking the shortest path on from the first sight within 3 m: {:.1}; from the head's first alarm: {:.1}",
        100.0 * shortcut(&|w| w.at_sight),
        100.0 * shortcut(&|w| w.at_alarm)
    );
    let in_goal_room = never
        .iter()
        .filter(|w| w.entered_goal_room.is_some())
        .count();
    let mean = |f: &dyn Fn(&Walk) -> f32, ws: &[&Walk]| {
        ws.iter().map(|w| f(w)).sum::<f32>() / ws.len().max(1) as f32
    };
    println!(
        "never-arriving: entered the goal's room {}, rooms visited {:.1} of {:.1}, 0.5 m cells {:.0}, closest {:.2} m (start {:.2} m)",
        share(in_goal_room, never.len()),
        mean(&|w| w.rooms.len() as f32, &never),
        mean(&|w| w.rooms_in_house as f32, &never),
        mean(&|w| w.cells.len() as f32, &never),
        mean(&|w| w.min_distance, &never),
        mean(&|w| w.start_distance, &never),
    );
    println!(
        "arriving: entered the goal's room at median step {}, rooms visited {:.1} of {:.1}, 0.5 m cells {:.0}",
        median(arrived.iter().filter_map(|w| w.entered_goal_room).collect()),
        mean(&|w| w.rooms.len() as f32, &arrived),
        mean(&|w| w.rooms_in_house as f32, &arrived),
        mean(&|w| w.cells.len() as f32, &arrived),
    );
    for (name, ws) in [("never-arriving", &never), ("arriving", &arrived)] {
        println!(
            "{name}: steps moved {:.0}, turned {:.0}, blocked {:.0} (of the walk's 1000); longest stay within 1 m {:.0} steps",
            mean(&|w| w.moved as f32, ws),
            mean(&|w| w.turned as f32, ws),
            mean(&|w| w.blocked as f32, ws),
            mean(&|w| w.longest_stay as f32, ws),
        );
    }
}
