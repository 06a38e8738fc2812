//! Vectorized-environment throughput: env steps/s of `VecEnv` at 128×128 RGB for several N.
//! `sim.vec_env.n<N>.128`: a forward-heavy random policy with rare STOPs (long episodes, as a
//! trained agent runs). `sim.vec_env_uniform.n<N>.128`: uniformly random actions, so a quarter
//! of the steps are STOP and auto-reset (new episode, goal image) dominates, as at the start of
//! training. The `_cpu_time` figures divide by the CPU time all of this process's threads got
//! (from /proc), not by wall time, so a busy shared machine distorts them less.

use std::sync::Arc;
use std::time::{Duration, Instant};
use zsel_msgs::vocab::Action;
use zsel_sim_bridge::env::EnvConfig;
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::scene::{SceneSplit, SimRng};
use zsel_sim_bridge::task::{GeneratorConfig, TaskKind, WorldCache};
use zsel_sim_bridge::vec_env::{EpisodeSource, VecEnv, VecEnvConfig};

/// CPU time (s) all threads of this process have run, summed from /proc (so other processes on
/// a shared machine do not count); `None` where /proc is unavailable.
fn process_cpu_s() -> Option<f64> {
    let mut ns = 0u64;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let text = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        ns += text.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(ns as f64 * 1e-9)
}

/// Env steps per wall-clock second and per CPU second of `n` environments under `policy`
/// (a uniform draw in [0, 1) → action).
fn steps_per_s(
    n: usize,
    worlds: &Arc<WorldCache>,
    policy: fn(f32) -> Action,
) -> (f64, Option<f64>) {
    let source = EpisodeSource::Generated {
        task: TaskKind::ImageNav,
        split: SceneSplit::Train,
        config: GeneratorConfig {
            episodes_per_scene: 10,
            ..GeneratorConfig::default()
        },
    };
    let config = VecEnvConfig {
        num_envs: n,
        seed: 11,
        env: EnvConfig::training(),
        depth: false,
        semantic: false,
    };
    let mut v = VecEnv::new(config, source, worlds.clone()).expect("vec env builds");
    let mut rng = SimRng::new(5);
    let mut actions = vec![Action::MoveForward; n];
    let mut run = |budget: Duration| {
        let start = Instant::now();
        let cpu0 = process_cpu_s();
        let mut steps = 0usize;
        while start.elapsed() < budget {
            for a in actions.iter_mut() {
                *a = policy(rng.next_f32());
            }
            v.step(&actions).expect("vec env steps");
            steps += n;
        }
        std::hint::black_box(v.rgb());
        let wall = steps as f64 / start.elapsed().as_secs_f64();
        let cpu = cpu0
            .zip(process_cpu_s())
            .map(|(a, b)| steps as f64 / (b - a).max(1e-9));
        (wall, cpu)
    };
    run(Duration::from_millis(300));
    run(Duration::from_millis(2000))
}

fn forward_heavy(u: f32) -> Action {
    match u {
        u if u < 0.6 => Action::MoveForward,
        u if u < 0.8 => Action::TurnLeft,
        u if u < 0.998 => Action::TurnRight,
        _ => Action::Stop,
    }
}

fn uniform(u: f32) -> Action {
    Action::ALL[((u * 4.0) as usize).min(3)]
}

/// Prints the `BENCH sim.vec_env*.n<N>.128 <steps/s> steps/s` lines.
pub fn vec_env_benches() {
    let worlds = Arc::new(WorldCache::new(NavConfig::default(), 64));
    for n in [1usize, 8, 32] {
        let (rate, cpu) = steps_per_s(n, &worlds, forward_heavy);
        println!("BENCH sim.vec_env.n{n}.128 {rate:.0} steps/s");
        if let Some(c) = cpu {
            println!("BENCH sim.vec_env_cpu_time.n{n}.128 {c:.0} steps/cpu-s");
        }
    }
    let (rate, cpu) = steps_per_s(8, &worlds, uniform);
    println!("BENCH sim.vec_env_uniform.n8.128 {rate:.0} steps/s");
    if let Some(c) = cpu {
        println!("BENCH sim.vec_env_uniform_cpu_time.n8.128 {c:.0} steps/cpu-s");
    }
}
