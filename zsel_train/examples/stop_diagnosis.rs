//! Is it the walking or the stopping? Runs a model's policy on validation episodes with STOP
//! never taken (sampled, STOP masked out) for the full step limit, and records at every step
//! whether a STOP there would have succeeded, the policy's STOP probability and (models with a
//! reach head) the head's probability. Prints how many episodes ever reach a successful-stop
//! place (the navigation ceiling) and, per threshold, the success that "STOP at the first step
//! whose probability reaches t" would have had on these paths, for the policy and the head.
//!
//! `cargo run --release -p zsel_train --example stop_diagnosis -- MODEL_DIR [EPISODES] [TASK]`
//! (TASK: imagenav (default, medium), objectnav, roomnav)

use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use zsel_msgs::Action;
use zsel_node::agent::{reach_in_a_row, select_action, ActionSelection};
use zsel_node::nn::categorical::probabilities;
use zsel_sim_bridge::env::Env;
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::render::FrameMut;
use zsel_sim_bridge::task::WorldCache;
use zsel_train::cli::SceneArgs;
use zsel_train::embed::encode_images;
use zsel_train::eval::{cell_episodes, default_cells, eval_env_config, to_node_goal, EvalCell};
use zsel_train::pipeline::EvalSetup;

/// Which probability of a step a threshold applies to.
type Probability = fn(&StepRecord) -> f32;

/// One step of a STOP-masked path.
#[derive(Clone, Copy)]
struct StepRecord {
    /// A STOP here would have succeeded.
    success: bool,
    /// The policy's STOP probability.
    p_stop: f32,
    /// The reach head's probability (0 without a head).
    p_reach: f32,
    /// The head probability a STOP sees when the decoding asks for two steps in a row
    /// (`reach_steps_by_modality: 2`).
    p_reach_twice: f32,
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args
        .get(1)
        .context("usage: stop_diagnosis MODEL_DIR [EPISODES] [CELL|all]")?;
    let count: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(30);
    let wanted = args
        .get(3)
        .map(String::as_str)
        .unwrap_or("imagenav/image/medium");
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
        diagnose(&setup, cell, count)?;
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
fn diagnose(setup: &EvalSetup, cell: &EvalCell, count: usize) -> Result<()> {
    let cell = *cell;
    let agent = setup
        .agent_for(cell.modality, true, &|_| None)
        .context("model has no encoder for the modality")?;
    let res = setup.resolution();
    let worlds = Arc::new(WorldCache::new(NavConfig::default(), 64));
    let episodes = cell_episodes(&cell, &setup.scenes, 0, count, &worlds)?;
    let config = eval_env_config(&cell, res);
    let dev = Device::Cpu;
    let len = res * res * 3;
    let n = episodes.len();
    let mut envs: Vec<Env> = (0..n)
        .map(|i| Env::new(config, worlds.clone(), 77 + i as u64))
        .collect::<Result<_>>()?;
    let mut obs = vec![0u8; n * len];
    let mut goals = Vec::new();
    for (i, (env, ep)) in envs.iter_mut().zip(&episodes).enumerate() {
        let g = env.reset(
            ep,
            FrameMut {
                rgb: &mut obs[i * len..(i + 1) * len],
                depth: None,
                semantic: None,
            },
        )?;
        goals.push(agent.goal_encoder.prepare(&to_node_goal(&g)?)?);
    }
    let goal_emb = agent.goal_encoder.forward(&Tensor::stack(&goals, 0)?)?;
    let mut hidden = agent.policy.zero_state(n, &dev)?;
    let mut rng = StdRng::seed_from_u64(5);
    let (mut prev, mut masks) = (vec![0u32; n], vec![0f32; n]);
    let mut trace: Vec<Vec<StepRecord>> = vec![Vec::new(); n];
    let reach = setup.reach_stop(cell.modality);
    let mut done = vec![false; n];
    while done.iter().any(|d| !d) {
        let o = encode_images(&|x| agent.observation.forward(x), &obs, n, res, 32, &dev)?;
        let e = agent.observation.embedding_size();
        let out = agent.policy.forward_step(
            &Tensor::from_vec(o, (n, e), &dev)?,
            &goal_emb,
            &Tensor::from_slice(&prev, n, &dev)?,
            &Tensor::from_slice(&masks, n, &dev)?,
            &hidden,
        )?;
        hidden = out.hidden.detach();
        let probs: Vec<Vec<f32>> = probabilities(&out.logits)?.to_vec2()?;
        let p_reach: Vec<f32> = match reach {
            Some(r) => {
                let v = encode_images(&|x| r.view_encoder.forward(x), &obs, n, res, 32, &dev)?;
                r.head
                    .probabilities(&Tensor::from_vec(v, (n, e), &dev)?, &goal_emb)?
                    .to_vec1()?
            }
            None => vec![0.0; n],
        };
        for i in 0..n {
            if done[i] {
                continue;
            }
            let env = &mut envs[i];
            let here = env.pose().context("pose")?.position;
            let ok = env
                .target()
                .zip(env.world())
                .map(|(t, w)| t.reached(w, here))
                .unwrap_or(false);
            let before: Vec<f32> = trace[i].last().map(|s| s.p_reach).into_iter().collect();
            trace[i].push(StepRecord {
                success: ok,
                p_stop: probs[i][0],
                p_reach: p_reach[i],
                p_reach_twice: reach_in_a_row(p_reach[i], &before, 2),
            });
            let p: [f32; 4] = probs[i][..].try_into()?;
            let a = select_action(
                &p,
                ActionSelection::Sample { seed: 0 },
                Some(2.0),
                rng.random(),
            );
            prev[i] = a as u32;
            let info = env.step(
                Action::ALL[a],
                FrameMut {
                    rgb: &mut obs[i * len..(i + 1) * len],
                    depth: None,
                    semantic: None,
                },
            )?;
            done[i] = info.done;
        }
        masks = vec![1.0; n];
    }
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
    let sources: &[(&str, Probability)] = if reach.is_some() {
        &[
            ("policy p(STOP)", |s| s.p_stop),
            ("reach head", |s| s.p_reach),
            ("reach head twice", |s| s.p_reach_twice),
        ]
    } else {
        &[("policy p(STOP)", |s| s.p_stop)]
    };
    for (name, prob) in sources {
        let mut best = (0usize, f32::NAN);
        for t in [
            0.1f32, 0.2, 0.3, 0.4, 0.5, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.93, 0.95, 0.97,
            0.98, 0.99,
        ] {
            let (mut success, mut early) = (0, 0);
            for tr in &trace {
                match tr.iter().find(|s| prob(s) >= t) {
                    Some(s) if s.success => success += 1,
                    Some(_) => early += 1,
                    None => {}
                }
            }
            println!(
                "{name} threshold {t}: success {:.1} %, wrong STOP {:.1} %, never {:.1} %",
                100.0 * success as f64 / n as f64,
                100.0 * early as f64 / n as f64,
                100.0 * (n - success - early) as f64 / n as f64
            );
            if success > best.0 {
                best = (success, t);
            }
        }
        println!(
            "BEST {} {name}: threshold {} success {:.1} %",
            cell_name(&cell),
            best.1,
            100.0 * best.0 as f64 / n as f64
        );
    }
    Ok(())
}
