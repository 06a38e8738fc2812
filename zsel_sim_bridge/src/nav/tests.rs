//! Tests of the occupancy grid, geodesic distances and the oracle follower.

use super::*;
use crate::motion::{step, MotionConfig};
use crate::scene::{Footprint, Pose, Rect, Scene, SimRng};
use glam::Vec2;

fn small_config() -> NavConfig {
    NavConfig {
        cell_size: 0.1,
        agent_radius: 0.0,
        ..NavConfig::default()
    }
}

/// A random small map: a 2 m x 2 m area with random box obstacles.
fn random_map(seed: u64) -> OccupancyGrid {
    let mut rng = SimRng::new(seed);
    let area = Rect::new(Vec2::ZERO, Vec2::splat(2.0));
    let obstacles: Vec<Footprint> = (0..6)
        .map(|_| {
            let c = Vec2::new(rng.uniform(0.2, 1.8), rng.uniform(0.2, 1.8));
            let h = Vec2::new(rng.uniform(0.05, 0.4), rng.uniform(0.05, 0.4));
            Footprint::aligned(Rect::new(c - h, c + h))
        })
        .collect();
    OccupancyGrid::from_obstacles(area, &[area], &obstacles, &small_config())
}

/// Brute force: Bellman–Ford relaxation over all cells with the same 16 moves, repeated
/// until nothing changes.
fn brute_force(g: &OccupancyGrid, src: (usize, usize)) -> Vec<f32> {
    let (nx, ny) = g.dims();
    let mut d = vec![f32::INFINITY; nx * ny];
    d[src.1 * nx + src.0] = 0.0;
    let moves: [(i64, i64); 16] = [
        (1, 0),
        (-1, 0),
        (0, 1),
        (0, -1),
        (1, 1),
        (1, -1),
        (-1, 1),
        (-1, -1),
        (1, 2),
        (-1, 2),
        (1, -2),
        (-1, -2),
        (2, 1),
        (2, -1),
        (-2, 1),
        (-2, -1),
    ];
    let free = |i: i64, j: i64| {
        i >= 0
            && j >= 0
            && (i as usize) < nx
            && (j as usize) < ny
            && g.is_free(g.cell_center(i as usize, j as usize))
    };
    loop {
        let mut changed = false;
        for j in 0..ny as i64 {
            for i in 0..nx as i64 {
                if !free(i, j) {
                    continue;
                }
                for &(di, dj) in &moves {
                    // Every cell the straight move passes through must be free.
                    let cells_ok = (1..=8).all(|s| {
                        let t = s as f32 / 8.0;
                        let x = i as f32 + 0.5 + di as f32 * t;
                        let y = j as f32 + 0.5 + dj as f32 * t;
                        free(x.floor() as i64, y.floor() as i64)
                            && free((x - 1e-3).floor() as i64, (y - 1e-3).floor() as i64)
                    });
                    let (ti, tj) = (i + di, j + dj);
                    if !free(ti, tj) || !cells_ok {
                        continue;
                    }
                    let nd = d[j as usize * nx + i as usize]
                        + (((di * di + dj * dj) as f32).sqrt()) * g.cell_size();
                    let k = tj as usize * nx + ti as usize;
                    if nd < d[k] - 1e-6 {
                        d[k] = nd;
                        changed = true;
                    }
                }
            }
        }
        if !changed {
            return d;
        }
    }
}

#[test]
fn geodesic_matches_brute_force_on_small_maps() {
    for seed in 0..6 {
        let g = random_map(seed);
        let (nx, ny) = g.dims();
        let src = (0..nx * ny)
            .find(|&k| g.is_navigable(g.cell_center(k % nx, k / nx)))
            .unwrap();
        let (si, sj) = (src % nx, src / nx);
        let field = g.distance_field(&[g.cell_center(si, sj)]);
        let brute = brute_force(&g, (si, sj));
        for j in 0..ny {
            for i in 0..nx {
                let (a, b) = (field.cell_distance(i, j), brute[j * nx + i]);
                assert!(
                    (a.is_infinite() && b.is_infinite()) || (a - b).abs() < 1e-4,
                    "seed {seed} cell ({i},{j}): {a} vs {b}"
                );
            }
        }
    }
}

#[test]
fn geodesic_is_near_euclidean_in_the_open_and_detours_around_walls() {
    let area = Rect::new(Vec2::ZERO, Vec2::splat(6.0));
    let cfg = NavConfig::default();
    let open = OccupancyGrid::from_obstacles(area, &[area], &[], &cfg);
    let mut rng = SimRng::new(5);
    for _ in 0..50 {
        let a = open.sample_navigable(&mut rng).unwrap();
        let b = open.sample_navigable(&mut rng).unwrap();
        let e = (a - b).length();
        let d = open.geodesic_distance(a, b).unwrap();
        assert!(
            d >= e - 0.03 && d <= e * 1.03 + 0.03,
            "geodesic {d} vs euclidean {e}"
        );
    }
    // A wall from y = 0 to y = 4 at x = 3: from (2, 1) to (4, 1) the way is around its end.
    let wall = Footprint::aligned(Rect::new(Vec2::new(2.95, 0.0), Vec2::new(3.05, 4.0)));
    let g = OccupancyGrid::from_obstacles(area, &[area], &[wall], &cfg);
    let d = g
        .geodesic_distance(Vec2::new(2.0, 1.0), Vec2::new(4.0, 1.0))
        .unwrap();
    // Shortest path hugs the wall end inflated by the radius: corner at (3 ± 0.15, 4.1).
    let exact = 2.0 * (Vec2::new(0.85, 3.1).length()) + 0.3;
    assert!(d >= exact - 0.05 && d <= exact * 1.03, "{d} vs {exact}");
    let path = g
        .shortest_path(Vec2::new(2.0, 1.0), Vec2::new(4.0, 1.0))
        .unwrap();
    assert!(path.iter().all(|&p| g.is_free(p)));
    assert!(path.iter().any(|p| p.y > 4.0));
}

#[test]
fn generated_houses_are_connected_and_every_room_is_reachable() {
    for seed in 0..12 {
        let scene = Scene::generate(seed);
        let g = OccupancyGrid::from_scene(&scene, &NavConfig::default());
        for room in scene.rooms() {
            let inside = g.navigable_points_where(|p| room.rect.expanded(-0.06).contains(p));
            assert!(
                !inside.is_empty(),
                "seed {seed}: room {} ({}) unreachable",
                room.id,
                room.room_type
            );
        }
        // The main component holds most of the free space.
        let (nx, ny) = g.dims();
        let free = (0..nx * ny)
            .filter(|&k| g.is_free(g.cell_center(k % nx, k / nx)))
            .count();
        assert!(
            g.navigable_cells() as f32 >= 0.9 * free as f32,
            "seed {seed}: {} of {free}",
            g.navigable_cells()
        );
        // Goal objects can be approached within 1 m.
        for o in scene
            .objects()
            .iter()
            .filter(|o| o.kind.category().is_some())
        {
            let fp = Footprint::Box {
                center: o.position,
                half: o.size.truncate() * 0.5,
                yaw: o.yaw,
            };
            let near = g.navigable_points_where(|p| fp.distance_to(p) <= 1.0);
            assert!(
                !near.is_empty(),
                "seed {seed}: object {} ({}) unreachable",
                o.id,
                o.kind.name()
            );
        }
    }
}

#[test]
fn oracle_reaches_random_goals_with_high_spl() {
    let motion = MotionConfig::default();
    let oracle = OracleFollower::new(motion, 0.2);
    let mut spl_sum = 0.0;
    let mut episodes = 0;
    for seed in 0..6 {
        let scene = Scene::generate(seed);
        let g = OccupancyGrid::from_scene(&scene, &NavConfig::default());
        let mut rng = SimRng::new(seed + 100);
        for _ in 0..5 {
            let start = g.sample_navigable(&mut rng).unwrap();
            let goal = g.sample_navigable(&mut rng).unwrap();
            let field = g.distance_field(&[goal]);
            let d0 = field.distance(start).unwrap();
            if d0 < 1.0 {
                continue;
            }
            let mut pose = Pose {
                position: start,
                heading: rng.uniform(-std::f32::consts::PI, std::f32::consts::PI),
            };
            let mut travelled = 0.0;
            let mut stopped = false;
            for _ in 0..1000 {
                let a = oracle.next_action(&g, &field, pose);
                if a == zsel_msgs::vocab::Action::Stop {
                    stopped = true;
                    break;
                }
                let s = step(&g, pose, a, &motion, &mut rng);
                assert!(!s.collided, "seed {seed}: oracle collided at {:?}", pose);
                travelled += s.moved;
                pose = s.pose;
            }
            let d_end = field.distance(pose.position).unwrap();
            assert!(
                stopped && d_end <= 0.2 + 1e-3,
                "seed {seed}: stopped {stopped} at distance {d_end} (d0 {d0})"
            );
            // Success within 0.2 m: path length counted against d0 - 0.2.
            spl_sum += ((d0 - 0.2) / travelled.max(d0 - 0.2)) as f64;
            episodes += 1;
        }
    }
    let spl = spl_sum / episodes as f64;
    assert!(
        episodes >= 20 && spl >= 0.9,
        "mean SPL {spl} over {episodes}"
    );
}

/// Scene invariants over houses of every split (4,200 houses passed this check once; CI
/// runs a sample).
#[test]
fn houses_of_every_split_keep_rooms_and_goals_reachable() {
    use crate::scene::{scene_seeds, SceneSplit};
    let mut bad = Vec::new();
    for split in SceneSplit::ALL {
        for seed in scene_seeds(split).skip(20).take(20) {
            let scene = Scene::generate(seed);
            let g = OccupancyGrid::from_scene(&scene, &NavConfig::default());
            for room in scene.rooms() {
                if g.navigable_points_where(|p| room.rect.expanded(-0.06).contains(p))
                    .is_empty()
                {
                    bad.push(format!("seed {seed} room {}", room.id));
                }
            }
            for o in scene
                .objects()
                .iter()
                .filter(|o| o.kind.category().is_some())
            {
                let fp = Footprint::Box {
                    center: o.position,
                    half: o.size.truncate() * 0.5,
                    yaw: o.yaw,
                };
                if g.navigable_points_where(|p| fp.distance_to(p) <= 1.0)
                    .is_empty()
                {
                    bad.push(format!("seed {seed} object {} {}", o.id, o.kind.name()));
                }
            }
        }
    }
    assert!(bad.is_empty(), "{bad:?}");
}
