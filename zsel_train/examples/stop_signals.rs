//! What the decoding sees at every step of its real walks, beside whether a STOP there would
//! succeed: data for choosing a STOP rule offline. A rule that only adds STOPs leaves each walk
//! as it was up to its first added STOP, so its success and SPL on these episodes follow from
//! the rows alone (`runs/zsel-default/evals_session21/stop_rules.py`).
//!
//! Runs a model's full decoding on validation ImageNav episodes (the episodes, environments and
//! draws of `zsel_train eval`'s seed SEED) and writes two CSVs: OUT_steps.csv, one row per
//! episode step before its action (`inside`: a STOP here succeeds; `path`: metres walked so
//! far; the reach head's and the policy's STOP probabilities; the goal memory's weight, age and
//! the dead-reckoned distance to where it last put the goal, kept after homing forgets it), and
//! OUT_episodes.csv, one row per episode (its metrics), and OUT_hidden.f32: per step row, the
//! policy's value and GRU state (layers one after the other), little-endian f32. SPLIT (val by
//! default) takes the episodes from another split's first houses: train, to fit a rule on
//! walks that validation does not hold.
//!
//! `cargo run --release -p zsel_train --example stop_signals -- MODEL_DIR EPISODES
//! DIFFICULTY|all FIRST_HOUSES SEED OUT [SPLIT]`

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use zsel_sim_bridge::scene::wrap_angle;
use zsel_train::eval::EvalCell;
use zsel_train::goal_sight::GoalSight;
use zsel_train::pipeline::EvalSetup;

/// One episode's walk so far.
#[derive(Default, Clone, Copy)]
struct Walk {
    step: u32,
    path: f32,
    last: Option<glam::Vec2>,
    /// Where the goal memory last put the goal, in the episode's dead-reckoned frame.
    remembered: Option<[f32; 2]>,
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let usage =
        "usage: stop_signals MODEL_DIR EPISODES DIFFICULTY|all FIRST_HOUSES SEED OUT [SPLIT]";
    let arg = |i: usize| args.get(i).context(usage);
    let dir = arg(1)?;
    let count: usize = arg(2)?.parse()?;
    let houses: usize = arg(4)?.parse()?;
    let seed: u64 = arg(5)?.parse()?;
    let out = arg(6)?;
    let split = args.get(7).map(String::as_str).unwrap_or("val");
    let (setup, cells) = EvalSetup::imagenav_on(split, Path::new(dir), houses, arg(3)?)?;
    let mut steps = String::from(
        "difficulty,episode,step,inside,path,distance,heading_off_deg,reach,policy_stop,memory_weight,memory_age,memory_distance,action\n",
    );
    let mut episodes =
        String::from("difficulty,episode,success,spl,steps,path_length,start_distance\n");
    let mut hidden = Vec::new();
    for cell in &cells {
        record(
            &setup,
            cell,
            count,
            seed,
            &mut steps,
            &mut episodes,
            &mut hidden,
        )?;
    }
    let path = format!("{out}_hidden.f32");
    std::fs::write(&path, &hidden).with_context(|| format!("writing {path}"))?;
    let write = |suffix: &str, text: &str| -> Result<()> {
        let path = format!("{out}_{suffix}.csv");
        std::fs::write(&path, text).with_context(|| format!("writing {path}"))
    };
    write("steps", &steps)?;
    write("episodes", &episodes)
}

fn record(
    setup: &EvalSetup,
    cell: &EvalCell,
    count: usize,
    seed: u64,
    steps: &mut String,
    episodes_csv: &mut String,
    hidden: &mut Vec<u8>,
) -> Result<()> {
    let name = cell.difficulty_name();
    let mut walks = vec![Walk::default(); count];
    let (_, metrics) = setup.walk_cell(cell, count, seed, &mut |k, env, action, signal| {
        let walk = &mut walks[k];
        let at = GoalSight::of(env)?;
        let here = at.pose.position;
        if let Some(last) = walk.last {
            walk.path += (here - last).length();
        }
        walk.last = Some(here);
        let memory = signal.memory;
        let [x, y, heading] = memory.pose();
        if let Some([ahead, left]) = memory.offset(u32::MAX) {
            let (sn, c) = heading.sin_cos();
            walk.remembered = Some([x + ahead * c - left * sn, y + ahead * sn + left * c]);
        }
        let (weight, age) = memory.sighting().unwrap_or((0.0, u32::MAX));
        let memory_distance = walk
            .remembered
            .map_or(f32::INFINITY, |[gx, gy]| (gx - x).hypot(gy - y));
        let heading_off = env.goal_heading().map_or(f32::NAN, |g| {
            wrap_angle(at.pose.heading - g).abs().to_degrees()
        });
        writeln!(
            steps,
            "{name},{k},{},{},{:.3},{:.3},{:.1},{:.4},{:.4},{:.4},{},{:.3},{}",
            walk.step,
            u8::from(at.target.reached(at.world, here)),
            walk.path,
            at.distance,
            heading_off,
            signal.reach.unwrap_or(f32::NAN),
            signal.policy_stop,
            weight,
            if age == u32::MAX { -1 } else { age as i64 },
            memory_distance,
            action.id(),
        )?;
        for x in std::iter::once(signal.value).chain(signal.hidden.iter().copied()) {
            hidden.extend_from_slice(&x.to_le_bytes());
        }
        walk.step += 1;
        Ok(())
    })?;
    for (k, m) in metrics.iter().enumerate() {
        writeln!(
            episodes_csv,
            "{name},{k},{},{:.4},{},{:.3},{:.3}",
            u8::from(m.success),
            m.spl,
            m.steps,
            m.path_length,
            m.start_distance
        )?;
    }
    let n = metrics.len().max(1) as f32;
    println!(
        "imagenav/image/{name} seed {seed}: success {:.1}, SPL {:.1} ({} episodes)",
        100.0 * metrics.iter().filter(|m| m.success).count() as f32 / n,
        100.0 * metrics.iter().map(|m| m.spl).sum::<f32>() / n,
        metrics.len()
    );
    Ok(())
}
