//! Furniture placement with room priors: toilets in bathrooms, beds in bedrooms, couch and tv
//! in living rooms, chairs at dining tables, desks and kitchen tables, plants anywhere, plus
//! distractors. Every placement keeps the room's doors connected and each goal object
//! reachable within reach of the agent (checked on a coarse grid with the agent's clearance).

use super::furniture::{ObjectKind, ObjectSpec};
use super::geometry::{Footprint, Rect};
use super::rng::SimRng;
use super::{DoorSpec, RoomSpec};
use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_PI_2, PI};
use zsel_msgs::vocab::RoomType;

/// Clearance the agent needs from furniture and walls on the coarse check grid (radius 0.1 m
/// plus a margin so the fine navigation grid agrees).
const CLEARANCE: f32 = 0.2;
/// Coarse check grid cell.
const CELL: f32 = 0.1;
/// A goal object must have a reachable point within this distance of its footprint.
const GOAL_REACH: f32 = 0.8;

/// Furnishes every room; instance ids are 1, 2, 3, ... in placement order.
pub(super) fn furnish(
    rng: &mut SimRng,
    rooms: &[RoomSpec],
    doors: &[DoorSpec],
    wall_t: f32,
) -> Vec<ObjectSpec> {
    let mut objects = Vec::new();
    for room in rooms {
        let mut furnisher = RoomFurnisher::new(
            rng.fork(room.id as u64),
            room,
            doors,
            wall_t,
            objects.len() as u16 + 1,
        );
        furnisher.furnish();
        objects.extend(furnisher.objects);
    }
    objects
}

/// Which wall of a room: its inward normal and yaw for an object backed against it.
#[derive(Clone, Copy, Debug)]
struct Side(usize);

impl Side {
    const ALL: [Side; 4] = [Side(0), Side(1), Side(2), Side(3)];
    fn normal(self) -> Vec2 {
        [Vec2::Y, Vec2::NEG_Y, Vec2::X, Vec2::NEG_X][self.0]
    }
    fn yaw(self) -> f32 {
        [FRAC_PI_2, -FRAC_PI_2, 0.0, PI][self.0]
    }
    fn opposite(self) -> Side {
        Side(self.0 ^ 1)
    }
    fn length(self, r: &Rect) -> f32 {
        if self.0 < 2 {
            r.width()
        } else {
            r.height()
        }
    }
    /// Point on this wall at distance `along` from its start, and the wall direction.
    fn point(self, r: &Rect, along: f32) -> Vec2 {
        match self.0 {
            0 => Vec2::new(r.min.x + along, r.min.y),
            1 => Vec2::new(r.min.x + along, r.max.y),
            2 => Vec2::new(r.min.x, r.min.y + along),
            _ => Vec2::new(r.max.x, r.min.y + along),
        }
    }
}

struct RoomFurnisher<'a> {
    rng: SimRng,
    room: &'a RoomSpec,
    interior: Rect,
    keep_clear: Vec<Rect>,
    entries: Vec<Vec2>,
    objects: Vec<ObjectSpec>,
    next_id: u16,
}

fn aabb(o: &ObjectSpec) -> Rect {
    Footprint::Box {
        center: o.position,
        half: Vec2::new(o.size.x, o.size.y) * 0.5,
        yaw: o.yaw,
    }
    .bounds()
}

fn colours(kind: ObjectKind, rng: &mut SimRng) -> ([u8; 3], [u8; 3]) {
    use super::appearance::jitter_colour as j;
    let wood = [
        [150, 100, 60],
        [110, 75, 45],
        [185, 145, 100],
        [70, 50, 35],
        [200, 170, 130],
    ];
    let fabric = [
        [110, 115, 125],
        [50, 70, 120],
        [70, 110, 80],
        [140, 60, 50],
        [190, 160, 90],
        [150, 140, 130],
        [90, 60, 45],
    ];
    let (a, b): ([u8; 3], [u8; 3]) = match kind {
        ObjectKind::Bed => (*rng.pick(&wood), *rng.pick(&fabric)),
        ObjectKind::Chair => {
            let frame = *rng.pick(&[
                [150, 100, 60],
                [70, 50, 35],
                [30, 30, 30],
                [230, 230, 225],
                [170, 40, 40],
            ]);
            (
                frame,
                if rng.chance(0.5) {
                    frame
                } else {
                    *rng.pick(&fabric)
                },
            )
        }
        ObjectKind::Couch => {
            let f = *rng.pick(&fabric);
            (f, f.map(|c| (c as f32 * 1.1).min(255.0) as u8))
        }
        ObjectKind::PottedPlant => (
            *rng.pick(&[[180, 90, 50], [235, 235, 230], [90, 90, 95], [60, 90, 140]]),
            *rng.pick(&[[60, 130, 50], [40, 100, 45], [90, 150, 60]]),
        ),
        ObjectKind::Toilet => (
            [242, 242, 240],
            *rng.pick(&[[242, 242, 240], [30, 30, 30], [150, 100, 60]]),
        ),
        ObjectKind::Tv => (
            *rng.pick(&[[70, 50, 35], [30, 30, 32], [225, 225, 220], [150, 100, 60]]),
            *rng.pick(&[[45, 60, 95], [30, 45, 70], [60, 75, 100]]),
        ),
        ObjectKind::Fridge => (
            *rng.pick(&[[235, 235, 235], [190, 195, 200], [60, 60, 65]]),
            [200, 200, 200],
        ),
        ObjectKind::Sink | ObjectKind::Bathtub => ([240, 240, 238], [150, 190, 215]),
        ObjectKind::Stove => (*rng.pick(&[[235, 235, 235], [190, 195, 200]]), [40, 40, 40]),
        ObjectKind::Counter => (
            *rng.pick(&[
                [235, 235, 230],
                [150, 100, 60],
                [80, 100, 120],
                [60, 60, 65],
            ]),
            *rng.pick(&[[60, 60, 60], [220, 215, 205], [150, 150, 140]]),
        ),
        ObjectKind::FloorLamp | ObjectKind::Nightstand => (
            *rng.pick(&wood),
            *rng.pick(&[[250, 235, 190], [245, 245, 235], [230, 200, 150]]),
        ),
        ObjectKind::Rug => (
            *rng.pick(&[[150, 50, 50], [50, 70, 120], [190, 170, 120], [90, 110, 90]]),
            *rng.pick(&[[220, 200, 160], [60, 40, 40], [200, 200, 210]]),
        ),
        ObjectKind::Desk
        | ObjectKind::Table
        | ObjectKind::CoffeeTable
        | ObjectKind::Shelf
        | ObjectKind::Cabinet
        | ObjectKind::Wardrobe => (
            *rng.pick(&wood),
            *rng.pick(&[[200, 200, 200], [40, 40, 40], [180, 150, 90]]),
        ),
    };
    (j(rng, a, 0.06), j(rng, b, 0.06))
}

impl<'a> RoomFurnisher<'a> {
    fn new(
        rng: SimRng,
        room: &'a RoomSpec,
        doors: &[DoorSpec],
        wall_t: f32,
        first_id: u16,
    ) -> Self {
        let interior = room.rect.expanded(-wall_t * 0.5);
        let mut keep_clear = Vec::new();
        let mut entries = Vec::new();
        for d in doors.iter().filter(|d| d.rooms.contains(&room.id)) {
            let c = d.center();
            let inward = (room.rect.center() - c).normalize_or_zero();
            let inward = if (d.a.x - d.b.x).abs() < 1e-4 {
                Vec2::new(inward.x.signum(), 0.0)
            } else {
                Vec2::new(0.0, inward.y.signum())
            };
            let along = (d.b - d.a).normalize_or_zero();
            let half_w = d.width() * 0.5 + 0.15;
            let zone = Rect::new(c - along * half_w, c + along * half_w + inward * 1.0);
            keep_clear.push(zone);
            entries.push(c + inward * (wall_t * 0.5 + CLEARANCE + 0.1));
        }
        RoomFurnisher {
            rng,
            room,
            interior,
            keep_clear,
            entries,
            objects: Vec::new(),
            next_id: first_id,
        }
    }

    fn size(&mut self, kind: ObjectKind) -> Vec3 {
        let t = kind.typical_size();
        let k = self.rng.uniform(0.92, 1.08);
        Vec3::new(
            t.x * k,
            t.y * self.rng.uniform(0.9, 1.1),
            t.z * self.rng.uniform(0.95, 1.05),
        )
    }

    fn spec(&mut self, kind: ObjectKind, position: Vec2, yaw: f32, size: Vec3) -> ObjectSpec {
        let (colour, accent) = colours(kind, &mut self.rng);
        ObjectSpec {
            id: self.next_id,
            kind,
            room: self.room.id,
            position,
            yaw,
            size,
            colour,
            accent,
        }
    }

    /// Adds the object if it fits: inside the room, clear of doors and other furniture, and
    /// the room stays connected with every goal object reachable.
    fn try_add(&mut self, o: ObjectSpec) -> bool {
        let b = aabb(&o);
        if b.min.x < self.interior.min.x - 1e-3
            || b.min.y < self.interior.min.y - 1e-3
            || b.max.x > self.interior.max.x + 1e-3
            || b.max.y > self.interior.max.y + 1e-3
        {
            return false;
        }
        let rug = o.kind == ObjectKind::Rug;
        for other in &self.objects {
            let other_rug = other.kind == ObjectKind::Rug;
            if rug == other_rug && b.overlaps(&aabb(other)) {
                return false;
            }
        }
        if !rug && self.keep_clear.iter().any(|z| z.overlaps(&b)) {
            return false;
        }
        self.objects.push(o);
        if !rug && !self.connected() {
            self.objects.pop();
            return false;
        }
        self.next_id += 1;
        true
    }

    fn connected(&self) -> bool {
        let r = self.interior;
        let nx = (r.width() / CELL).ceil() as usize;
        let ny = (r.height() / CELL).ceil() as usize;
        let boxes: Vec<Rect> = self
            .objects
            .iter()
            .filter(|o| o.kind != ObjectKind::Rug)
            .map(aabb)
            .collect();
        let center = |i: usize, j: usize| {
            Vec2::new(
                r.min.x + (i as f32 + 0.5) * CELL,
                r.min.y + (j as f32 + 0.5) * CELL,
            )
        };
        let free: Vec<bool> = (0..nx * ny)
            .map(|k| {
                let p = center(k % nx, k / nx);
                let inside = p.x - r.min.x >= CLEARANCE
                    && r.max.x - p.x >= CLEARANCE
                    && p.y - r.min.y >= CLEARANCE
                    && r.max.y - p.y >= CLEARANCE;
                inside && boxes.iter().all(|b| b.distance_to(p) >= CLEARANCE)
            })
            .collect();
        let cell_of = |p: Vec2| -> Option<usize> {
            let i = ((p.x - r.min.x) / CELL).floor();
            let j = ((p.y - r.min.y) / CELL).floor();
            (i >= 0.0 && j >= 0.0 && (i as usize) < nx && (j as usize) < ny)
                .then(|| j as usize * nx + i as usize)
        };
        let Some(&first) = self.entries.first() else {
            return true;
        };
        let Some(start) = cell_of(first).filter(|&c| free[c]) else {
            return false;
        };
        let mut seen = vec![false; nx * ny];
        let mut stack = vec![start];
        seen[start] = true;
        while let Some(c) = stack.pop() {
            let (i, j) = (c % nx, c / nx);
            let mut visit = |ii: usize, jj: usize| {
                let k = jj * nx + ii;
                if free[k] && !seen[k] {
                    seen[k] = true;
                    stack.push(k);
                }
            };
            if i > 0 {
                visit(i - 1, j);
            }
            if i + 1 < nx {
                visit(i + 1, j);
            }
            if j > 0 {
                visit(i, j - 1);
            }
            if j + 1 < ny {
                visit(i, j + 1);
            }
        }
        if !self
            .entries
            .iter()
            .all(|&e| cell_of(e).is_some_and(|c| seen[c]))
        {
            return false;
        }
        // No sizeable pockets of free floor cut off by furniture (at most 0.25 m² in all).
        let cut_off = (0..nx * ny).filter(|&k| free[k] && !seen[k]).count();
        if cut_off as f32 * CELL * CELL > 0.25 {
            return false;
        }
        // Every goal object needs a reachable cell near it.
        self.objects
            .iter()
            .filter(|o| o.kind.category().is_some())
            .all(|o| {
                let b = aabb(o);
                (0..nx * ny).any(|k| seen[k] && b.distance_to(center(k % nx, k / nx)) <= GOAL_REACH)
            })
    }

    /// Places `kind` with its back against a wall (`side` or any), at `along` metres from the
    /// wall's start (or anywhere); returns the placed object.
    fn on_wall(
        &mut self,
        kind: ObjectKind,
        size: Vec3,
        side: Option<Side>,
        along: Option<f32>,
    ) -> Option<ObjectSpec> {
        for attempt in 0..24 {
            let s = side.unwrap_or_else(|| *self.rng.pick(&Side::ALL));
            let len = s.length(&self.interior);
            let half = size.y * 0.5 + 0.02;
            if len < 2.0 * half {
                continue;
            }
            let a = match along {
                Some(a) if attempt < 8 => {
                    (a + self.rng.uniform(-0.15, 0.15) * attempt as f32).clamp(half, len - half)
                }
                _ => self.rng.uniform(half, len - half),
            };
            let p = s.point(&self.interior, a) + s.normal() * (size.x * 0.5 + 0.01);
            let o = self.spec(kind, p, s.yaw(), size);
            if self.try_add(o.clone()) {
                return Some(o);
            }
        }
        None
    }

    fn in_corner(&mut self, kind: ObjectKind) -> bool {
        let size = self.size(kind);
        let r = size.x.max(size.y) * 0.5 + 0.02;
        let mut corners = [0usize, 1, 2, 3];
        self.rng.shuffle(&mut corners);
        for c in corners {
            let x = if c & 1 == 0 {
                self.interior.min.x + r
            } else {
                self.interior.max.x - r
            };
            let y = if c & 2 == 0 {
                self.interior.min.y + r
            } else {
                self.interior.max.y - r
            };
            let yaw = self.rng.uniform(-PI, PI);
            let o = self.spec(kind, Vec2::new(x, y), yaw, size);
            if self.try_add(o) {
                return true;
            }
        }
        let size = self.size(kind);
        self.on_wall(kind, size, None, None).is_some()
    }

    fn in_middle(
        &mut self,
        kind: ObjectKind,
        size: Vec3,
        yaw: f32,
        jitter: f32,
    ) -> Option<ObjectSpec> {
        for _ in 0..12 {
            let p = self.interior.center()
                + Vec2::new(
                    self.rng.uniform(-jitter, jitter),
                    self.rng.uniform(-jitter, jitter),
                );
            let o = self.spec(kind, p, yaw, size);
            if self.try_add(o.clone()) {
                return Some(o);
            }
        }
        None
    }

    /// A table in the middle with chairs around it facing it.
    fn table_with_chairs(&mut self, kind: ObjectKind, max_chairs: usize) {
        let mut size = self.size(kind);
        let long_x = self.interior.width() >= self.interior.height();
        // The table's width (local y) runs along the room's long axis.
        let yaw = if long_x { FRAC_PI_2 } else { 0.0 };
        let avail = self.interior.width().min(self.interior.height());
        size.x = size.x.min(avail - 2.0);
        if size.x < 0.6 {
            return;
        }
        let Some(table) = self.in_middle(kind, size, yaw, 0.3) else {
            return;
        };
        let fwd = Vec2::new(yaw.cos(), yaw.sin());
        let side = Vec2::new(-yaw.sin(), yaw.cos());
        let mut slots = Vec::new();
        let per_side = ((table.size.y / 0.6).floor() as usize).clamp(1, 3);
        for s in [-1.0f32, 1.0] {
            for k in 0..per_side {
                let off = (k as f32 + 0.5) / per_side as f32 - 0.5;
                let p = table.position
                    + fwd * s * (table.size.x * 0.5 + 0.3)
                    + side * off * table.size.y;
                slots.push((p, yaw + if s > 0.0 { PI } else { 0.0 }));
            }
        }
        for s in [-1.0f32, 1.0] {
            let p = table.position + side * s * (table.size.y * 0.5 + 0.3);
            slots.push((p, yaw + if s > 0.0 { -FRAC_PI_2 } else { FRAC_PI_2 }));
        }
        self.rng.shuffle(&mut slots);
        let n = self.rng.range_inclusive(max_chairs.min(2), max_chairs);
        let mut placed = 0;
        for (p, chair_yaw) in slots {
            if placed >= n {
                break;
            }
            let size = self.size(ObjectKind::Chair);
            let o = self.spec(ObjectKind::Chair, p, chair_yaw, size);
            if self.try_add(o) {
                placed += 1;
            }
        }
    }

    fn maybe(&mut self, p: f32, kind: ObjectKind) {
        if self.rng.chance(p) {
            let size = self.size(kind);
            self.on_wall(kind, size, None, None);
        }
    }

    fn furnish(&mut self) {
        match self.room.room_type {
            RoomType::Bathroom => {
                let size = self.size(ObjectKind::Toilet);
                self.on_wall(ObjectKind::Toilet, size, None, None);
                if self.rng.chance(0.6) {
                    self.maybe(1.0, ObjectKind::Bathtub);
                }
                self.maybe(0.9, ObjectKind::Sink);
                self.maybe(0.3, ObjectKind::Cabinet);
                if self.rng.chance(0.25) {
                    self.in_corner(ObjectKind::PottedPlant);
                }
            }
            RoomType::Bedroom => {
                let mut size = self.size(ObjectKind::Bed);
                size.y = *self.rng.pick(&[1.0f32, 1.4, 1.6, 1.8]) * self.rng.uniform(0.97, 1.03);
                let mut sides = Side::ALL;
                self.rng.shuffle(&mut sides);
                let mut bed = None;
                for s in sides {
                    let len = s.length(&self.interior);
                    bed = self.on_wall(ObjectKind::Bed, size, Some(s), Some(len * 0.5));
                    if let Some(b) = &bed {
                        bed = Some(b.clone());
                        break;
                    }
                }
                if let Some(b) = bed {
                    let s = Side::ALL
                        .into_iter()
                        .find(|s| (s.yaw() - b.yaw).abs() < 1e-3)
                        .unwrap_or(Side(0));
                    let start = s.point(&self.interior, 0.0);
                    let along_dir = if s.0 < 2 { Vec2::X } else { Vec2::Y };
                    let a = (b.position - start).dot(along_dir);
                    for sign in [-1.0f32, 1.0] {
                        if self.rng.chance(0.75) {
                            let ns = self.size(ObjectKind::Nightstand);
                            let aa = a + sign * (b.size.y * 0.5 + 0.05 + ns.y * 0.5);
                            let p = s.point(&self.interior, aa) + s.normal() * (ns.x * 0.5 + 0.01);
                            let o = self.spec(ObjectKind::Nightstand, p, s.yaw(), ns);
                            self.try_add(o);
                        }
                    }
                }
                self.maybe(0.7, ObjectKind::Wardrobe);
                if self.rng.chance(0.3) {
                    self.desk_with_chair();
                }
                self.maybe(0.3, ObjectKind::Chair);
                self.maybe(0.25, ObjectKind::Shelf);
                self.maybe(0.15, ObjectKind::Tv);
                if self.rng.chance(0.35) {
                    self.in_corner(ObjectKind::PottedPlant);
                }
            }
            RoomType::LivingRoom => {
                if self.rng.chance(0.6) {
                    let size = self.size(ObjectKind::Rug);
                    let yaw = if self.interior.width() > self.interior.height() {
                        FRAC_PI_2
                    } else {
                        0.0
                    };
                    self.in_middle(ObjectKind::Rug, size, yaw, 0.3);
                }
                let mut size = self.size(ObjectKind::Couch);
                size.y = self.rng.uniform(1.6, 2.4);
                let mut sides = Side::ALL;
                sides.sort_by(|a, b| {
                    b.length(&self.interior)
                        .total_cmp(&a.length(&self.interior))
                });
                let mut couch = None;
                for s in sides {
                    let len = s.length(&self.interior);
                    let at = len * self.rng.uniform(0.35, 0.65);
                    if let Some(c) = self.on_wall(ObjectKind::Couch, size, Some(s), Some(at)) {
                        couch = Some((c, s));
                        break;
                    }
                }
                let mut tv_placed = false;
                if let Some((c, s)) = &couch {
                    let start = s.point(&self.interior, 0.0);
                    let along_dir = if s.0 < 2 { Vec2::X } else { Vec2::Y };
                    let a = (c.position - start).dot(along_dir);
                    let tv = self.size(ObjectKind::Tv);
                    tv_placed = self
                        .on_wall(ObjectKind::Tv, tv, Some(s.opposite()), Some(a))
                        .is_some();
                    if self.rng.chance(0.7) {
                        let ct = self.size(ObjectKind::CoffeeTable);
                        let p = c.position + s.normal() * (c.size.x * 0.5 + 0.45 + ct.x * 0.5);
                        let o = self.spec(ObjectKind::CoffeeTable, p, c.yaw, ct);
                        self.try_add(o);
                    }
                }
                if !tv_placed {
                    self.maybe(1.0, ObjectKind::Tv);
                }
                self.maybe(0.5, ObjectKind::Shelf);
                self.maybe(0.4, ObjectKind::Chair);
                self.maybe(0.4, ObjectKind::FloorLamp);
                self.maybe(0.3, ObjectKind::Cabinet);
                for p in [0.8, 0.4] {
                    if self.rng.chance(p) {
                        self.in_corner(ObjectKind::PottedPlant);
                    }
                }
            }
            RoomType::Kitchen => {
                let mut counter = self.size(ObjectKind::Counter);
                counter.y = self.rng.uniform(1.5, 3.0);
                let mut sides = Side::ALL;
                self.rng.shuffle(&mut sides);
                for s in sides {
                    let len = s.length(&self.interior);
                    let mut c = counter;
                    c.y = c.y.min(len - 1.0);
                    if c.y >= 1.0
                        && self
                            .on_wall(ObjectKind::Counter, c, Some(s), Some(len * 0.5))
                            .is_some()
                    {
                        break;
                    }
                }
                self.maybe(0.9, ObjectKind::Fridge);
                self.maybe(0.8, ObjectKind::Stove);
                if self.rng.chance(0.6) {
                    self.table_with_chairs(ObjectKind::Table, 3);
                } else {
                    self.maybe(0.5, ObjectKind::Chair);
                }
                self.maybe(0.3, ObjectKind::Cabinet);
                if self.rng.chance(0.3) {
                    self.in_corner(ObjectKind::PottedPlant);
                }
            }
            RoomType::DiningRoom => {
                self.table_with_chairs(ObjectKind::Table, 6);
                self.maybe(0.5, ObjectKind::Cabinet);
                self.maybe(0.3, ObjectKind::Shelf);
                self.maybe(0.3, ObjectKind::FloorLamp);
                if self.rng.chance(0.6) {
                    self.in_corner(ObjectKind::PottedPlant);
                }
            }
            RoomType::Office => {
                self.desk_with_chair();
                self.maybe(0.8, ObjectKind::Shelf);
                self.maybe(0.4, ObjectKind::Shelf);
                self.maybe(0.5, ObjectKind::Cabinet);
                self.maybe(0.3, ObjectKind::Chair);
                self.maybe(0.1, ObjectKind::Couch);
                self.maybe(0.3, ObjectKind::FloorLamp);
                if self.rng.chance(0.5) {
                    self.in_corner(ObjectKind::PottedPlant);
                }
            }
        }
    }

    fn desk_with_chair(&mut self) {
        let size = self.size(ObjectKind::Desk);
        if let Some(desk) = self.on_wall(ObjectKind::Desk, size, None, None) {
            let n = Vec2::new(desk.yaw.cos(), desk.yaw.sin());
            let chair = self.size(ObjectKind::Chair);
            let p = desk.position
                + n * (desk.size.x * 0.5 + chair.x * 0.5 + 0.03)
                + Vec2::new(-n.y, n.x) * self.rng.uniform(-0.1, 0.1);
            let o = self.spec(ObjectKind::Chair, p, desk.yaw + PI, chair);
            self.try_add(o);
        }
    }
}
