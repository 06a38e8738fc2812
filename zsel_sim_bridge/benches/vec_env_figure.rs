//! Vectorized-environment throughput: env steps/s of `VecEnv` at 128×128 RGB for several N.
//! `sim.vec_env.n<N>.128`: a forward-heavy random policy with rare STOPs (long episodes, as a
//! trained agent runs). `sim.vec_env_uniform.n<N>.128`: uniformly random actions, so a quarter
//! of the steps are STOP and auto-reset (new episode, goal image) dominates, as at the start of
//! training.

use std::sync::Arc;
use std::time::{Duration, Instant};
use zsel_msgs::vocab::Action;
use zsel_sim_bridge::env::EnvConfig;
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::scene::{SceneSplit, SimRng};
use zsel_sim_bridge::task::{GeneratorConfig, TaskKind, WorldCache};
use zsel_sim_bridge::vec_env::{EpisodeSource, VecEnv, VecEnvConfig};

/// Env steps per second of `n` environments under `policy` (uniform draw in [0, 1) → action).
fn steps_per_s(n: usize, worlds: &Arc<WorldCache>, policy: fn(f32) -> Action) -> f64 {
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
        let mut steps = 0usize;
        while start.elapsed() < budget {
            for a in actions.iter_mut() {
                *a = policy(rng.next_f32());
            }
            v.step(&actions).expect("vec env steps");
            steps += n;
        }
        std::hint::black_box(v.rgb());
        steps as f64 / start.elapsed().as_secs_f64()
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
        let rate = steps_per_s(n, &worlds, forward_heavy);
        println!("BENCH sim.vec_env.n{n}.128 {rate:.0} steps/s");
    }
    for n in [8usize] {
        let rate = steps_per_s(n, &worlds, uniform);
        println!("BENCH sim.vec_env_uniform.n{n}.128 {rate:.0} steps/s");
    }
}
