//! Task tests: deterministic generation, difficulty bins, the oracle follower succeeding on
//! every generated episode, ObjectNav's sight lines against the renderer, and bad episodes.

use super::*;
use crate::env::{Env, EnvConfig};
use crate::metrics::MetricSummary;
use crate::nav::NavConfig;
use crate::render::{Camera, CameraConfig, Frame};
use crate::scene::{Pose, SceneSplit};
use std::sync::{Arc, OnceLock};
use zsel_msgs::vocab::Action;

fn worlds() -> Arc<WorldCache> {
    static CACHE: OnceLock<Arc<WorldCache>> = OnceLock::new();
    CACHE
        .get_or_init(|| Arc::new(WorldCache::new(NavConfig::default(), 32)))
        .clone()
}

fn config() -> GeneratorConfig {
    GeneratorConfig {
        episodes_per_scene: 6,
        ..GeneratorConfig::default()
    }
}

fn dataset(task: TaskKind, n: usize) -> Dataset {
    generate_dataset(task, SceneSplit::Val, 0..n, &config(), &worlds()).unwrap()
}

#[test]
fn generation_is_deterministic() {
    for task in [TaskKind::ImageNav, TaskKind::ObjectNav] {
        let a = generate_dataset(task, SceneSplit::Test, 0..4, &config(), &worlds()).unwrap();
        // A fresh cache rebuilds the houses: the episodes must not depend on cache state.
        let fresh = WorldCache::new(NavConfig::default(), 4);
        let b = generate_dataset(task, SceneSplit::Test, 0..4, &config(), &fresh).unwrap();
        assert_eq!(a, b);
        // Episode 3 alone equals episode 3 of the batch.
        let w = worlds().get(episode_scene_seed(SceneSplit::Test, 3, &config()));
        assert_eq!(
            generate_episode(&w, task, SceneSplit::Test, 3, &config()).unwrap(),
            a.episodes[3]
        );
    }
}

#[test]
fn difficulty_bins_and_ratio_filter_are_respected() {
    let ds = dataset(TaskKind::ImageNav, 12);
    for (k, ep) in ds.episodes.iter().enumerate() {
        let bin = Difficulty::ALL[k % 3];
        assert_eq!(ep.difficulty, Some(bin));
        assert!(
            bin.range().contains(&ep.geodesic_distance),
            "{}: {} not in {:?}",
            ep.episode_id,
            ep.geodesic_distance,
            bin.range()
        );
        assert!(
            ep.euclidean_distance <= ep.geodesic_distance + 0.05,
            "{ep:?}"
        );
        assert_eq!(ep.max_steps, 1000);
    }
    let cfg = GeneratorConfig {
        difficulty: Some(Difficulty::Hard),
        min_geodesic_ratio: Some(1.2),
        ..config()
    };
    let ds = generate_dataset(TaskKind::ViewNav, SceneSplit::Val, 0..6, &cfg, &worlds()).unwrap();
    for ep in &ds.episodes {
        assert!(Difficulty::Hard.range().contains(&ep.geodesic_distance));
        assert!(
            ep.geodesic_distance / ep.euclidean_distance >= 1.2,
            "{ep:?}"
        );
    }
    for ep in &dataset(TaskKind::RoomNav, 6).episodes {
        assert_eq!(ep.max_steps, 500);
        assert!(ep.geodesic_distance >= generate::MIN_REGION_START_DISTANCE);
    }
}

/// Runs the oracle on every episode and returns the metric means.
fn oracle_run(ds: &Dataset) -> MetricSummary {
    let camera = CameraConfig::with_size(32, 32);
    let mut env = Env::new(
        EnvConfig {
            camera,
            ..EnvConfig::default()
        },
        worlds(),
        7,
    )
    .unwrap();
    let mut results = Vec::new();
    for ep in &ds.episodes {
        env.reset_frame(ep).unwrap();
        loop {
            let action = env.oracle_action().unwrap();
            let (_, info) = env.step_frame(action).unwrap();
            if info.done {
                break;
            }
        }
        let m = env.result().unwrap();
        assert!(
            m.success,
            "oracle failed {}: {m:?} at {:?}",
            ep.episode_id,
            env.pose()
        );
        results.push(m);
    }
    MetricSummary::of(&results)
}

#[test]
fn oracle_succeeds_on_every_episode_of_every_task() {
    for task in TaskKind::ALL {
        let ds = dataset(task, 24);
        let s = oracle_run(&ds);
        assert_eq!(s.success, 1.0, "{task}");
        assert!(s.spl >= 0.85, "{task}: oracle SPL {}", s.spl);
    }
}

#[test]
fn objectnav_region_cells_see_the_object_in_the_renderer() {
    // The sight-line approximation of "visible by turning in place", checked against the
    // semantic buffer: from sampled goal-region cells, some turn shows the instance.
    let camera = Camera::new(CameraConfig::with_size(64, 64)).unwrap();
    let ds = dataset(TaskKind::ObjectNav, 12);
    let (mut checked, mut seen) = (0, 0);
    for ep in &ds.episodes {
        let world = worlds().get(ep.scene_seed);
        let target = GoalTarget::resolve(&world, &ep.goal).unwrap();
        let ids: Vec<u16> = target
            .instances
            .iter()
            .map(|&i| world.scene.objects()[i].id)
            .collect();
        for p in target
            .region
            .iter()
            .step_by((target.region.len() / 8).max(1))
        {
            let mut frame = Frame::new(64, 64);
            let visible = (0..12).any(|k| {
                let pose = Pose {
                    position: *p,
                    heading: k as f32 * 30f32.to_radians(),
                };
                world
                    .renderer
                    .render(&camera, &pose, frame.as_mut())
                    .unwrap();
                frame.semantic.iter().any(|s| ids.contains(&s.instance))
            });
            checked += 1;
            seen += visible as usize;
        }
    }
    assert!(checked >= 50, "{checked}");
    assert!(
        seen * 100 >= checked * 95,
        "instance rendered from {seen}/{checked} region cells"
    );
}

#[test]
fn generated_datasets_survive_a_file_round_trip() {
    let ds = dataset(TaskKind::ObjectNav, 6);
    let path = std::env::temp_dir().join(format!("zsel_gen_{}.json.gz", std::process::id()));
    ds.save(&path).unwrap();
    assert_eq!(Dataset::load(&path).unwrap(), ds);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn oracle_copes_with_actuation_noise() {
    use crate::motion::{ActuationNoise, MotionConfig};
    let ds = dataset(TaskKind::ImageNav, 12);
    let motion = MotionConfig {
        noise: Some(ActuationNoise::locobot()),
        ..MotionConfig::default()
    };
    let config = EnvConfig {
        camera: CameraConfig::with_size(16, 16),
        motion,
        ..EnvConfig::default()
    };
    let mut env = Env::new(config, worlds(), 9).unwrap();
    let mut successes = 0;
    for ep in &ds.episodes {
        env.reset_frame(ep).unwrap();
        while env.is_running() {
            let a = env.oracle_action().unwrap();
            env.step_frame(a).unwrap();
        }
        successes += env.result().unwrap().success as usize;
    }
    assert!(
        successes >= 11,
        "{successes}/12 noisy oracle episodes succeeded"
    );
}

#[test]
fn episode_without_path_or_goal_is_an_error() {
    let mut ep = dataset(TaskKind::ImageNav, 1).episodes[0].clone();
    let world = worlds().get(ep.scene_seed);
    let mut env = Env::new(
        EnvConfig {
            camera: CameraConfig::with_size(16, 16),
            ..EnvConfig::default()
        },
        worlds(),
        1,
    )
    .unwrap();
    // A start outside the house.
    let mut bad = ep.clone();
    bad.start.position = world.scene.bounds().max + glam::Vec2::splat(5.0);
    let e = env.reset_frame(&bad).unwrap_err().to_string();
    assert!(e.contains(&ep.episode_id) && e.contains("start"), "{e}");
    // A goal inside a wall (no navigable cell there): no path.
    let wall = world.scene.walls()[0].footprint.center();
    ep.goal = EpisodeGoal::Pose { position: wall };
    let e = format!("{:#}", env.reset_frame(&ep).unwrap_err());
    assert!(
        e.contains(&ep.episode_id) && (e.contains("no path") || e.contains("no navigable")),
        "{e}"
    );
    // A category the house lacks.
    let mut obj = dataset(TaskKind::ObjectNav, 1).episodes[0].clone();
    let w = worlds().get(obj.scene_seed);
    if let Some(absent) = zsel_msgs::vocab::ObjectCategory::ALL
        .into_iter()
        .find(|c| w.scene.objects_of(*c).next().is_none())
    {
        obj.goal = EpisodeGoal::Object { category: absent };
        let e = format!("{:#}", env.reset_frame(&obj).unwrap_err());
        assert!(
            e.contains(&obj.episode_id) && e.contains(absent.name()),
            "{e}"
        );
    }
    // A task whose goal kind does not fit.
    let mut wrong = obj.clone();
    wrong.task = TaskKind::RoomNav;
    assert!(env
        .reset_frame(&wrong)
        .unwrap_err()
        .to_string()
        .contains("not a roomnav goal"));
    // Stepping before a reset, and after the end.
    let mut fresh = Env::new(EnvConfig::default(), worlds(), 2).unwrap();
    assert!(fresh.step_frame(Action::Stop).is_err());
    let good = dataset(TaskKind::ImageNav, 1).episodes[0].clone();
    fresh.reset_frame(&good).unwrap();
    assert!(fresh.step_frame(Action::Stop).unwrap().1.done);
    assert!(fresh
        .step_frame(Action::MoveForward)
        .unwrap_err()
        .to_string()
        .contains("reset"));
}

#[test]
fn world_targets_are_shared_between_generation_and_reset() {
    let ds = dataset(TaskKind::ImageNav, 1);
    let world = worlds().get(ds.episodes[0].scene_seed);
    let a = world.target(&ds.episodes[0].goal).unwrap();
    let b = world.target(&ds.episodes[0].goal).unwrap();
    assert!(
        Arc::ptr_eq(&a, &b),
        "a just-resolved goal position is reused"
    );
    let room = EpisodeGoal::Room {
        room_type: world.scene.rooms()[0].room_type,
    };
    assert!(Arc::ptr_eq(
        &world.target(&room).unwrap(),
        &world.target(&room).unwrap()
    ));
}
