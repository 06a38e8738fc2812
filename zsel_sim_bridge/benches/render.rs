//! Simulator benchmarks, one `BENCH <name> <value> <unit>` line per figure.
//! Rendering: frames/s of RGB+depth+semantic (and RGB only) on one thread and on all rayon
//! threads (set RAYON_NUM_THREADS), over poses sampled in validation houses. The `t1` figures
//! are per wall-clock second; `t1_cpu_time` per second of CPU the rendering thread actually got,
//! which is the fair figure on a machine shared with other jobs; `t1_best_chunks` counts
//! each chunk of poses at its fastest of repeated passes, the least disturbed figure there
//! (for comparing builds).
//! The vectorized-environment figure is added by its own function below `main`'s render part.

mod vec_env_figure;

use rayon::prelude::*;
use std::time::{Duration, Instant};
use zsel_sim_bridge::nav::{NavConfig, OccupancyGrid};
use zsel_sim_bridge::render::{Camera, CameraConfig, Frame, FrameMut, Renderer};
use zsel_sim_bridge::scene::{scene_seeds, Pose, Scene, SceneSplit, SimRng};

/// Houses with their renderers and sampled poses.
struct Workload {
    renderers: Vec<Renderer>,
    poses: Vec<(usize, Pose)>,
}

fn workload(houses: usize, poses_per_house: usize) -> Workload {
    let mut renderers = Vec::new();
    let mut poses = Vec::new();
    let mut rng = SimRng::new(99);
    for (h, seed) in scene_seeds(SceneSplit::Val).take(houses).enumerate() {
        let scene = Scene::generate(seed);
        let grid = OccupancyGrid::from_scene(&scene, &NavConfig::default());
        for _ in 0..poses_per_house {
            let p = grid.sample_navigable(&mut rng).expect("navigable house");
            poses.push((
                h,
                Pose {
                    position: p,
                    heading: rng.uniform(-std::f32::consts::PI, std::f32::consts::PI),
                },
            ));
        }
        renderers.push(Renderer::new(&scene));
    }
    Workload { renderers, poses }
}

/// CPU time this thread has run, from /proc (so other processes on a shared machine do not
/// count against the renderer); `None` where /proc is unavailable.
fn thread_cpu_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns as f64 * 1e-9)
}

/// Frames per wall-clock second and per CPU second of this thread, rendering `w`'s poses
/// round-robin for about `budget`.
fn frames_per_s(w: &Workload, cam: &Camera, full: bool, budget: Duration) -> (f64, Option<f64>) {
    let mut f = Frame::new(cam.width(), cam.height());
    let start = Instant::now();
    let cpu0 = thread_cpu_s();
    let mut n = 0usize;
    while start.elapsed() < budget {
        for &(h, pose) in w.poses.iter().cycle().skip(n % w.poses.len()).take(256) {
            if full {
                w.renderers[h].render(cam, &pose, f.as_mut()).unwrap();
            } else {
                w.renderers[h]
                    .render(
                        cam,
                        &pose,
                        FrameMut {
                            rgb: &mut f.rgb,
                            depth: None,
                            semantic: None,
                        },
                    )
                    .unwrap();
            }
        }
        n += 256;
    }
    std::hint::black_box(&f);
    let wall = n as f64 / start.elapsed().as_secs_f64();
    let cpu = match (cpu0, thread_cpu_s()) {
        (Some(a), Some(b)) if b > a => Some(n as f64 / (b - a)),
        _ => None,
    };
    (wall, cpu)
}

/// Frames per second of one thread rendering every pose of `w` in chunks of [`CHUNK`],
/// pass after pass for about `budget`, counting for each chunk only its fastest pass: on a
/// machine shared with other jobs, the speed with the least interference (preemption,
/// caches flushed by others), so two builds compare even when the load changes.
fn frames_per_s_best_chunks(w: &Workload, cam: &Camera, budget: Duration) -> f64 {
    const CHUNK: usize = 16;
    let mut f = Frame::new(cam.width(), cam.height());
    let chunks = w.poses.len().div_ceil(CHUNK);
    let mut best = vec![f64::INFINITY; chunks];
    let start = Instant::now();
    while start.elapsed() < budget {
        for (c, poses) in w.poses.chunks(CHUNK).enumerate() {
            let t0 = Instant::now();
            for &(h, pose) in poses {
                w.renderers[h].render(cam, &pose, f.as_mut()).unwrap();
            }
            best[c] = best[c].min(t0.elapsed().as_secs_f64());
        }
    }
    std::hint::black_box(&f);
    w.poses.len() as f64 / best.iter().sum::<f64>()
}

/// Frames per second with every rayon thread rendering its own share.
fn frames_per_s_parallel(w: &Workload, cam: &Camera, budget: Duration) -> f64 {
    let threads = rayon::current_num_threads();
    let start = Instant::now();
    let counts: Vec<usize> = (0..threads)
        .into_par_iter()
        .map(|t| {
            let mut f = Frame::new(cam.width(), cam.height());
            let mut n = 0usize;
            let mut i = t * 997;
            while start.elapsed() < budget {
                for _ in 0..64 {
                    let (h, pose) = w.poses[i % w.poses.len()];
                    w.renderers[h].render(cam, &pose, f.as_mut()).unwrap();
                    i += 1;
                }
                n += 64;
            }
            std::hint::black_box(&f);
            n
        })
        .collect();
    counts.iter().sum::<usize>() as f64 / start.elapsed().as_secs_f64()
}

fn render_benches() {
    let w = workload(8, 128);
    let budget = Duration::from_millis(1500);
    for size in [128usize, 64] {
        let cam = Camera::new(CameraConfig::with_size(size, size)).unwrap();
        let full = wanted(&format!("sim.render.t1.{size}"))
            || wanted(&format!("sim.render.t1_cpu_time.{size}"));
        let rgb_only = wanted(&format!("sim.render_rgb.t1.{size}"))
            || wanted(&format!("sim.render_rgb.t1_cpu_time.{size}"));
        if full || rgb_only {
            // Warm up caches and clocks.
            frames_per_s(&w, &cam, full, Duration::from_millis(200));
        }
        if full {
            let (t1, t1_cpu) = frames_per_s(&w, &cam, true, budget);
            println!("BENCH sim.render.t1.{size} {t1:.0} frames/s");
            if let Some(c) = t1_cpu {
                println!("BENCH sim.render.t1_cpu_time.{size} {c:.0} frames/s");
            }
        }
        if wanted(&format!("sim.render.t1_best_chunks.{size}")) {
            let best = frames_per_s_best_chunks(&w, &cam, budget);
            println!("BENCH sim.render.t1_best_chunks.{size} {best:.0} frames/s");
        }
        if rgb_only {
            let (rgb, rgb_cpu) = frames_per_s(&w, &cam, false, budget);
            println!("BENCH sim.render_rgb.t1.{size} {rgb:.0} frames/s");
            if let Some(c) = rgb_cpu {
                println!("BENCH sim.render_rgb.t1_cpu_time.{size} {c:.0} frames/s");
            }
        }
        if wanted(&format!("sim.render.tN.{size}")) {
            let tn = frames_per_s_parallel(&w, &cam, budget);
            println!("BENCH sim.render.tN.{size} {tn:.0} frames/s");
            println!(
                "BENCH sim.render.threads {} threads",
                rayon::current_num_threads()
            );
        }
    }
}

/// The figure-name filter: the first argument not starting with `-` (`cargo bench -p
/// zsel_sim_bridge --bench render -- t1.128` runs only the figures whose names contain
/// `t1.128`, e.g. for profiling one path); every figure without one.
fn filter() -> Option<String> {
    std::env::args().skip(1).find(|a| !a.starts_with('-'))
}

/// Whether the figure `name` (without the `BENCH ` prefix) is to be measured.
fn wanted(name: &str) -> bool {
    filter().is_none_or(|f| name.contains(&f))
}

fn main() {
    render_benches();
    // Further simulator figures (vectorized env steps/s) go in their own functions, called here.
    if wanted("sim.vec_env") {
        vec_env_figure::vec_env_benches();
    }
}
