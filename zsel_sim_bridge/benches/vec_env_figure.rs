//! Vectorized-environment throughput: env steps/s of `VecEnv` at 128×128 RGB for several N,
//! under a random policy (forward-heavy, as early in training), auto-resets included.

use std::sync::Arc;
use std::time::{Duration, Instant};
use zsel_msgs::vocab::Action;
use zsel_sim_bridge::env::EnvConfig;
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::scene::{SceneSplit, SimRng};
use zsel_sim_bridge::task::{GeneratorConfig, TaskKind, WorldCache};
use zsel_sim_bridge::vec_env::{EpisodeSource, VecEnv, VecEnvConfig};

/// Prints `BENCH sim.vec_env.n<N>.128 <steps/s> steps/s` for each N.
pub fn vec_env_benches() {
    let worlds = Arc::new(WorldCache::new(NavConfig::default(), 64));
    let source = EpisodeSource::Generated {
        task: TaskKind::ImageNav,
        split: SceneSplit::Train,
        config: GeneratorConfig {
            episodes_per_scene: 10,
            ..GeneratorConfig::default()
        },
    };
    for n in [1usize, 8, 32] {
        let config = VecEnvConfig {
            num_envs: n,
            seed: 11,
            env: EnvConfig::training(),
            depth: false,
            semantic: false,
        };
        let mut v = VecEnv::new(config, source.clone(), worlds.clone()).expect("vec env builds");
        let mut rng = SimRng::new(5);
        let mut actions = vec![Action::MoveForward; n];
        let mut run = |budget: Duration| {
            let start = Instant::now();
            let mut steps = 0usize;
            while start.elapsed() < budget {
                for a in actions.iter_mut() {
                    let u = rng.next_f32();
                    // Mostly forward, some turns, a rare STOP (which ends the episode and resets).
                    *a = if u < 0.6 {
                        Action::MoveForward
                    } else if u < 0.8 {
                        Action::TurnLeft
                    } else if u < 0.998 {
                        Action::TurnRight
                    } else {
                        Action::Stop
                    };
                }
                v.step(&actions).expect("vec env steps");
                steps += n;
            }
            std::hint::black_box(v.rgb());
            steps as f64 / start.elapsed().as_secs_f64()
        };
        run(Duration::from_millis(300));
        let rate = run(Duration::from_millis(2000));
        println!("BENCH sim.vec_env.n{n}.128 {rate:.0} steps/s");
    }
}
