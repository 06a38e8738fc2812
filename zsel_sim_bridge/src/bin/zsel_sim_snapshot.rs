//! zsel_sim_snapshot: writes PNGs for people to look at — for one house, a camera frame facing
//! each of the six goal categories (RGB, and an RGB | depth | semantics panel) and a top-down
//! map with an oracle path to a goal, a view across each room, and the house's scene file
//! (`scene.yaml`). No ROS needed.
//!
//! Usage: zsel_sim_snapshot [--out DIR] [--seed N] [--size PIXELS] [--maps K]

use anyhow::{bail, Context};
use glam::Vec2;
use std::path::PathBuf;
use zsel_msgs::vocab::{Action, ObjectCategory};
use zsel_sim_bridge::export::{
    depth_to_rgb, semantic_to_rgb, side_by_side, write_rgb_png, SemanticColouring, TopDownMap,
};
use zsel_sim_bridge::motion::{step, MotionConfig};
use zsel_sim_bridge::nav::{NavConfig, OccupancyGrid, OracleFollower};
use zsel_sim_bridge::render::{Camera, CameraConfig, Renderer};
use zsel_sim_bridge::scene::{Footprint, ObjectSpec, Pose, Scene, SimRng};

struct Args {
    out: PathBuf,
    seed: u64,
    size: usize,
    maps: usize,
}

fn parse_args() -> anyhow::Result<Args> {
    let mut args = Args {
        out: PathBuf::from("sim_snapshot"),
        seed: 0,
        size: 256,
        maps: 0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--out" => args.out = PathBuf::from(value()?),
            "--seed" => args.seed = value()?.parse().context("--seed must be an integer")?,
            "--size" => args.size = value()?.parse().context("--size must be an integer")?,
            "--maps" => args.maps = value()?.parse().context("--maps must be an integer")?,
            "-h" | "--help" => {
                println!(
                    "usage: zsel_sim_snapshot [--out DIR] [--seed N] [--size PIXELS] [--maps K]"
                );
                std::process::exit(0);
            }
            other => bail!("unknown argument {other:?} (see --help)"),
        }
    }
    Ok(args)
}

fn footprint(o: &ObjectSpec) -> Footprint {
    Footprint::Box {
        center: o.position,
        half: o.size.truncate() * 0.5,
        yaw: o.yaw,
    }
}

/// The pose 1–2.6 m from the object, facing it, where it fills most of a small view while
/// staying whole in frame (it covers little of the image border).
fn best_view(
    scene: &Scene,
    grid: &OccupancyGrid,
    renderer: &Renderer,
    o: &ObjectSpec,
    rng: &mut SimRng,
) -> Option<(Pose, f32)> {
    let cam = Camera::new(CameraConfig::with_size(64, 64)).ok()?;
    let fp = footprint(o);
    let candidates = grid.navigable_points_where(|p| {
        let d = fp.distance_to(p);
        (0.9..=2.6).contains(&d)
    });
    let _ = scene;
    let mut best: Option<(Pose, f32)> = None;
    for _ in 0..80.min(candidates.len() * 2) {
        let p = candidates[rng.below(candidates.len())];
        let to = o.position - p;
        let pose = Pose {
            position: p,
            heading: to.y.atan2(to.x) + rng.uniform(-0.15, 0.15),
        };
        let f = renderer.render_frame(&cam, &pose);
        let frac = f.instance_fraction(o.id);
        // Pixels of the object on the image border (left, right, bottom): it is cut off.
        let border = (0..64)
            .filter(|&i| {
                let id = o.id;
                f.semantic[i * 64].instance == id
                    || f.semantic[i * 64 + 63].instance == id
                    || f.semantic[63 * 64 + i].instance == id
            })
            .count() as f32
            / 64.0;
        let score = frac - 1.0 * border;
        if best.is_none_or(|(_, s)| score > s) {
            best = Some((pose, score));
        }
    }
    best
}

fn main() -> anyhow::Result<()> {
    let args = parse_args()?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let cam = Camera::new(CameraConfig::with_size(args.size, args.size))?;
    let cam128 = Camera::new(CameraConfig::default())?;
    let nav = NavConfig::default();
    let mut rng = SimRng::new(args.seed ^ 0xC0FFEE);
    for category in ObjectCategory::ALL {
        // Look in this house first, then the following seeds.
        let mut done = false;
        for seed in args.seed..args.seed + 20 {
            let scene = Scene::generate(seed);
            let Some(o) = scene.objects_of(category).next().cloned() else {
                continue;
            };
            let grid = OccupancyGrid::from_scene(&scene, &nav);
            let renderer = Renderer::new(&scene);
            let Some((pose, _)) = best_view(&scene, &grid, &renderer, &o, &mut rng) else {
                continue;
            };
            let name = category.name().replace(' ', "_");
            let f = renderer.render_frame(&cam, &pose);
            let path = args.out.join(format!("frame_{name}.png"));
            write_rgb_png(&path, f.width, f.height, &f.rgb)?;
            let small = renderer.render_frame(&cam128, &pose);
            let depth = depth_to_rgb(&small.depth, 8.0);
            let sem = semantic_to_rgb(&small.semantic, SemanticColouring::Class);
            let (panel, w) = side_by_side(&[(&small.rgb, 128), (&depth, 128), (&sem, 128)], 128, 4);
            write_rgb_png(args.out.join(format!("panel_{name}.png")), w, 128, &panel)?;
            println!(
                "{}: seed {seed}, instance {} in {}, pose ({:.2}, {:.2}, {:.0}°)",
                path.display(),
                o.id,
                scene.rooms()[o.room as usize].room_type,
                pose.position.x,
                pose.position.y,
                pose.heading.to_degrees()
            );
            done = true;
            break;
        }
        if !done {
            bail!(
                "no house among seeds {}..{} shows a {category}",
                args.seed,
                args.seed + 20
            );
        }
    }

    // Top-down map of the house with an oracle path to its first goal object.
    let scene = Scene::generate(args.seed);
    let grid = OccupancyGrid::from_scene(&scene, &nav);
    let goal = scene
        .objects()
        .iter()
        .filter(|o| o.kind.category().is_some())
        .max_by_key(|o| o.id)
        .context("house has no goal object")?
        .clone();
    let fp = footprint(&goal);
    let field = grid.distance_field_where(|p| fp.distance_to(p) <= 1.0);
    let motion = MotionConfig::default();
    let oracle = OracleFollower::new(motion, 0.0);
    // Start far from the goal.
    let start = (0..200)
        .filter_map(|_| grid.sample_navigable(&mut rng))
        .max_by(|a, b| {
            field
                .distance(*a)
                .unwrap_or(0.0)
                .total_cmp(&field.distance(*b).unwrap_or(0.0))
        })
        .context("no navigable point")?;
    let mut pose = Pose {
        position: start,
        heading: 0.0,
    };
    let start_pose = pose;
    let mut path = vec![pose.position];
    let mut steps = 0;
    while steps < 1000 {
        let a = oracle.next_action(&grid, &field, pose);
        if a == Action::Stop {
            break;
        }
        pose = step(&grid, pose, a, &motion, &mut rng).pose;
        path.push(pose.position);
        steps += 1;
    }
    // One view per room, from the navigable point nearest a corner, looking across the room.
    let renderer = Renderer::new(&scene);
    for room in scene.rooms() {
        let r = room.rect.expanded(-0.3);
        let corners = [
            r.min,
            r.max,
            Vec2::new(r.min.x, r.max.y),
            Vec2::new(r.max.x, r.min.y),
        ];
        let Some(p) = corners.iter().find_map(|&c| {
            grid.snap_to_navigable(c, 1.0)
                .filter(|p| room.rect.contains(*p))
        }) else {
            continue;
        };
        let to = room.rect.center() - p;
        let pose = Pose {
            position: p,
            heading: to.y.atan2(to.x),
        };
        let f = renderer.render_frame(&cam, &pose);
        let path = args.out.join(format!(
            "room_{}_{}.png",
            room.id,
            room.room_type.name().replace(' ', "_")
        ));
        write_rgb_png(&path, f.width, f.height, &f.rgb)?;
        println!("{}", path.display());
    }
    let mut map = TopDownMap::new(&scene, Some(&grid), 40.0);
    if let Some(geo) = grid
        .shortest_path(start, goal.position)
        .or_else(|| field.path_from(&grid, start))
    {
        map.draw_path(&geo, 0.03, [120, 120, 255]);
    }
    map.draw_path(&path, 0.06, [20, 90, 230]);
    map.draw_disc(goal.position, 0.15, [230, 30, 30]);
    map.draw_agent(&start_pose, [20, 160, 40]);
    map.draw_agent(&pose, [20, 90, 230]);
    let scene_path = args.out.join("scene.yaml");
    scene.save(&scene_path)?;
    println!("{}", scene_path.display());
    let map_path = args.out.join("topdown.png");
    map.save_png(&map_path)?;
    println!(
        "{}: seed {}, oracle to {} {} in {steps} steps, {} rooms",
        map_path.display(),
        args.seed,
        goal.kind.name(),
        goal.id,
        scene.rooms().len()
    );
    for k in 0..args.maps {
        let seed = args.seed + 1 + k as u64;
        let s = Scene::generate(seed);
        let g = OccupancyGrid::from_scene(&s, &nav);
        let p = args.out.join(format!("map_{seed}.png"));
        TopDownMap::new(&s, Some(&g), 30.0).save_png(&p)?;
        println!("{}", p.display());
    }
    Ok(())
}
