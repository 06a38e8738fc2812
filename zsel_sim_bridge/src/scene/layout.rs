//! House layouts: a seeded binary space partition of a rectangular footprint into 3–10 rooms,
//! room types assigned by size (bathrooms small, the living room largest), and doors along a
//! random spanning tree of the room adjacency graph (so every room is reachable) plus a few
//! extra doors and wide open-plan openings between living, dining and kitchen.

use super::appearance::room_materials;
use super::geometry::Rect;
use super::rng::SimRng;
use super::{DoorSpec, RoomSpec};
use glam::Vec2;
use zsel_msgs::vocab::RoomType;

/// Smallest side a room may have, metres.
const MIN_SIDE: f32 = 2.4;
/// Shortest shared wall that can hold a door.
const MIN_SHARED: f32 = 1.2;
/// Layout grid; all coordinates are multiples of it, so shared walls match exactly.
const GRID: f32 = 0.1;

fn quantize(x: f32) -> f32 {
    (x / GRID).round() * GRID
}

/// A wall that two rooms share: `vertical` walls lie on x = `line`, spanning `lo..hi` in y.
#[derive(Clone, Copy, Debug)]
struct SharedWall {
    a: usize,
    b: usize,
    vertical: bool,
    line: f32,
    lo: f32,
    hi: f32,
}

fn split_rooms(rng: &mut SimRng, footprint: Rect, n: usize) -> Vec<Rect> {
    let mut rects = vec![footprint];
    while rects.len() < n {
        let candidates: Vec<usize> = (0..rects.len())
            .filter(|&i| rects[i].width().max(rects[i].height()) >= 2.0 * MIN_SIDE + GRID)
            .collect();
        if candidates.is_empty() {
            break;
        }
        // Split a large room, preferring the largest (weighted by area squared).
        let weights: Vec<f32> = candidates
            .iter()
            .map(|&i| rects[i].area().powi(2))
            .collect();
        let total: f32 = weights.iter().sum();
        let mut pick = rng.next_f32() * total;
        let mut chosen = candidates[candidates.len() - 1];
        for (k, &i) in candidates.iter().enumerate() {
            if pick < weights[k] {
                chosen = i;
                break;
            }
            pick -= weights[k];
        }
        let r = rects[chosen];
        let can_x = r.width() >= 2.0 * MIN_SIDE + GRID;
        let can_y = r.height() >= 2.0 * MIN_SIDE + GRID;
        let split_x = match (can_x, can_y) {
            (true, false) => true,
            (false, true) => false,
            _ => {
                if (r.width() / r.height() - 1.0).abs() < 0.25 {
                    rng.chance(0.5)
                } else {
                    r.width() > r.height()
                }
            }
        };
        let (lo, len) = if split_x {
            (r.min.x, r.width())
        } else {
            (r.min.y, r.height())
        };
        // Both parts keep at least MIN_SIDE; quantizing can make the bounds cross on a room
        // just long enough to split, then it is split in the middle.
        let (t_lo, t_hi) = (
            quantize(lo + MIN_SIDE + 0.05),
            quantize(lo + len - MIN_SIDE - 0.05),
        );
        let draw = quantize(lo + len * rng.uniform(0.32, 0.68));
        let t = if t_lo <= t_hi {
            draw.clamp(t_lo, t_hi)
        } else {
            quantize(lo + len * 0.5)
        };
        let (a, b) = if split_x {
            (
                Rect::new(r.min, Vec2::new(t, r.max.y)),
                Rect::new(Vec2::new(t, r.min.y), r.max),
            )
        } else {
            (
                Rect::new(r.min, Vec2::new(r.max.x, t)),
                Rect::new(Vec2::new(r.min.x, t), r.max),
            )
        };
        rects[chosen] = a;
        rects.push(b);
    }
    rects
}

fn room_types(rng: &mut SimRng, n: usize) -> Vec<RoomType> {
    let mut tier2 = [RoomType::Kitchen, RoomType::DiningRoom, RoomType::Office];
    rng.shuffle(&mut tier2);
    // Kitchens are common: put them first among tier 2 most of the time.
    if rng.chance(0.6) {
        let k = tier2
            .iter()
            .position(|&t| t == RoomType::Kitchen)
            .unwrap_or(0);
        tier2.swap(0, k);
    }
    let mut tier3 = [
        RoomType::Bedroom,
        RoomType::Bathroom,
        RoomType::Office,
        RoomType::Bedroom,
    ];
    rng.shuffle(&mut tier3);
    let mut types = vec![RoomType::LivingRoom, RoomType::Bedroom, RoomType::Bathroom];
    types.extend(tier2);
    types.extend(tier3);
    types.truncate(n);
    types
}

fn shared_walls(rects: &[Rect]) -> Vec<SharedWall> {
    let eps = 1e-3;
    let mut out = Vec::new();
    for a in 0..rects.len() {
        for b in a + 1..rects.len() {
            let (ra, rb) = (rects[a], rects[b]);
            for (line_a, line_b) in [(ra.max.x, rb.min.x), (rb.max.x, ra.min.x)] {
                if (line_a - line_b).abs() < eps {
                    let lo = ra.min.y.max(rb.min.y);
                    let hi = ra.max.y.min(rb.max.y);
                    if hi - lo >= MIN_SHARED {
                        out.push(SharedWall {
                            a,
                            b,
                            vertical: true,
                            line: line_a,
                            lo,
                            hi,
                        });
                    }
                }
            }
            for (line_a, line_b) in [(ra.max.y, rb.min.y), (rb.max.y, ra.min.y)] {
                if (line_a - line_b).abs() < eps {
                    let lo = ra.min.x.max(rb.min.x);
                    let hi = ra.max.x.min(rb.max.x);
                    if hi - lo >= MIN_SHARED {
                        out.push(SharedWall {
                            a,
                            b,
                            vertical: false,
                            line: line_a,
                            lo,
                            hi,
                        });
                    }
                }
            }
        }
    }
    out
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

fn is_open_plan(t: RoomType) -> bool {
    matches!(
        t,
        RoomType::LivingRoom | RoomType::DiningRoom | RoomType::Kitchen
    )
}

fn make_door(rng: &mut SimRng, w: &SharedWall, types: &[RoomType], ceiling: f32) -> DoorSpec {
    let span = w.hi - w.lo;
    let open =
        is_open_plan(types[w.a]) && is_open_plan(types[w.b]) && span >= 2.6 && rng.chance(0.6);
    let (width, height) = if open {
        (quantize(rng.uniform(1.6, (span - 0.6).min(3.2))), ceiling)
    } else {
        (
            quantize(rng.uniform(0.9, 1.15).min(span - 0.3)),
            quantize(rng.uniform(2.0, 2.2)),
        )
    };
    let margin = (0.3f32).min((span - width) * 0.5) + width * 0.5;
    let c = quantize(rng.uniform(w.lo + margin, (w.hi - margin).max(w.lo + margin)));
    let (a, b) = if w.vertical {
        (
            Vec2::new(w.line, c - width * 0.5),
            Vec2::new(w.line, c + width * 0.5),
        )
    } else {
        (
            Vec2::new(c - width * 0.5, w.line),
            Vec2::new(c + width * 0.5, w.line),
        )
    };
    DoorSpec {
        rooms: [w.a as u8, w.b as u8],
        a,
        b,
        height,
    }
}

/// Rooms (with materials) and doors of a new house; `ceiling` is the ceiling height.
pub(super) fn generate_layout(rng: &mut SimRng, ceiling: f32) -> (Vec<RoomSpec>, Vec<DoorSpec>) {
    // A partition whose rooms meet only along walls too short for a door is redrawn.
    let mut attempt = 0u64;
    loop {
        let mut sub = rng.fork(attempt);
        if let Some(layout) = try_layout(&mut sub, ceiling) {
            return layout;
        }
        attempt += 1;
    }
}

fn try_layout(rng: &mut SimRng, ceiling: f32) -> Option<(Vec<RoomSpec>, Vec<DoorSpec>)> {
    let n = rng.range_inclusive(3, 10);
    let area = n as f32 * rng.uniform(11.0, 17.0);
    let aspect = rng.uniform(1.0, 1.7);
    let w = quantize((area * aspect).sqrt()).max(MIN_SIDE * 2.0);
    let h = quantize(area / w).max(MIN_SIDE + 0.6);
    let rects = split_rooms(rng, Rect::new(Vec2::ZERO, Vec2::new(w, h)), n);
    if rects.len() < 3 {
        return None;
    }

    // Types by size: bathrooms take the smallest rooms, the living room the largest.
    let types_wanted = room_types(rng, rects.len());
    let mut order: Vec<usize> = (0..rects.len()).collect();
    order.sort_by(|&i, &j| rects[i].area().total_cmp(&rects[j].area()).then(i.cmp(&j)));
    let mut types = vec![RoomType::LivingRoom; rects.len()];
    let mut others: Vec<RoomType> = Vec::new();
    let mut small = order.iter();
    for &t in &types_wanted {
        if t == RoomType::Bathroom {
            types[*small.next().unwrap()] = t;
        } else if t != RoomType::LivingRoom {
            others.push(t);
        }
    }
    rng.shuffle(&mut others);
    let mut rest: Vec<usize> = small.copied().collect();
    let largest = rest.pop();
    if let Some(l) = largest {
        types[l] = RoomType::LivingRoom;
    }
    for (i, t) in rest.into_iter().zip(others) {
        types[i] = t;
    }

    let rooms: Vec<RoomSpec> = rects
        .iter()
        .enumerate()
        .map(|(i, &rect)| {
            let (floor, wall) = room_materials(types[i], &mut rng.fork(1000 + i as u64));
            RoomSpec {
                id: i as u8,
                room_type: types[i],
                rect,
                floor,
                wall,
            }
        })
        .collect();

    // Doors: a random spanning tree first, then some extras (none into bathrooms).
    let mut walls = shared_walls(&rects);
    rng.shuffle(&mut walls);
    let mut parent: Vec<usize> = (0..rects.len()).collect();
    let mut doors = Vec::new();
    let mut used = vec![false; walls.len()];
    for (k, wall) in walls.iter().enumerate() {
        let (ra, rb) = (find(&mut parent, wall.a), find(&mut parent, wall.b));
        if ra != rb {
            parent[ra] = rb;
            used[k] = true;
            doors.push(make_door(rng, wall, &types, ceiling));
        }
    }
    let root = find(&mut parent, 0);
    if (0..rects.len()).any(|i| find(&mut parent, i) != root) {
        return None;
    }
    for (k, wall) in walls.iter().enumerate() {
        if used[k] || types[wall.a] == RoomType::Bathroom || types[wall.b] == RoomType::Bathroom {
            continue;
        }
        if doors.iter().any(|d: &DoorSpec| {
            d.rooms.contains(&(wall.a as u8)) && d.rooms.contains(&(wall.b as u8))
        }) {
            continue;
        }
        let p = if is_open_plan(types[wall.a]) && is_open_plan(types[wall.b]) {
            0.6
        } else {
            0.2
        };
        if rng.chance(p) {
            doors.push(make_door(rng, wall, &types, ceiling));
        }
    }
    Some((rooms, doors))
}
