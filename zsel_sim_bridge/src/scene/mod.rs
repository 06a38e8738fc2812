//! Procedural houses: rooms of the six RoomNav types joined by doors, walls and floors with a
//! per-room-type look, and furniture (the six ObjectNav categories plus distractors) placed
//! with room priors. Same seed → bit-identical scene. A scene is a small readable spec (the
//! file format) from which walls and object prisms are derived.

mod appearance;
mod file;
mod furniture;
mod geometry;
mod layout;
mod placement;
mod rng;
mod split;

pub use appearance::{jitter_colour, room_materials, Material, Pattern, Shader, TexCoord};
pub use file::SceneError;
pub use furniture::{
    build_parts, ObjectKind, ObjectSpec, Part, CLASS_CEILING, CLASS_FLOOR, CLASS_VOID, CLASS_WALL,
    OBJECT_CLASS_BASE,
};
pub use geometry::{rotate, wrap_angle, Footprint, Pose, Rect};
pub use rng::{mix64, SimRng};
pub use split::{scene_seeds, SceneSplit};

use glam::Vec2;
use serde::{Deserialize, Serialize};
use zsel_msgs::vocab::{ObjectCategory, RoomType};

/// Version of the scene file format written by this code.
pub const SCENE_FORMAT: u32 = 1;

/// One room: its type, its rectangle (wall centre lines) and its look.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoomSpec {
    /// Index of the room in the scene (also its semantic room id).
    pub id: u8,
    /// RoomNav type.
    pub room_type: RoomType,
    /// Outline along the wall centre lines.
    pub rect: Rect,
    /// Floor material.
    pub floor: Material,
    /// Wall material (the side of each wall facing this room).
    pub wall: Material,
}

/// A doorway between two rooms: the gap from `a` to `b` along their shared wall, open up to
/// `height` (a lintel above it; a height at the ceiling makes a wide open-plan opening).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DoorSpec {
    /// The two rooms it joins.
    pub rooms: [u8; 2],
    /// One end of the gap, on the shared wall's centre line.
    pub a: Vec2,
    /// The other end.
    pub b: Vec2,
    /// Height of the opening.
    pub height: f32,
}

impl DoorSpec {
    /// Centre of the gap.
    pub fn center(&self) -> Vec2 {
        (self.a + self.b) * 0.5
    }

    /// Width of the gap.
    pub fn width(&self) -> f32 {
        (self.b - self.a).length()
    }
}

/// Everything a scene file holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneSpec {
    /// File format version ([`SCENE_FORMAT`]).
    pub format: u32,
    /// Seed it was generated from.
    pub seed: u64,
    /// Ceiling height, metres.
    pub ceiling_height: f32,
    /// Wall thickness, metres.
    pub wall_thickness: f32,
    /// Ceiling material.
    pub ceiling: Material,
    /// Door frame material.
    pub trim: Material,
    /// Rooms; `rooms[i].id == i`.
    pub rooms: Vec<RoomSpec>,
    /// Doorways.
    pub doors: Vec<DoorSpec>,
    /// Furniture.
    pub objects: Vec<ObjectSpec>,
}

/// A wall piece (or lintel, or door jamb) as a vertical prism.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wall {
    /// Axis-aligned outline.
    pub footprint: Footprint,
    /// Bottom height.
    pub z_min: f32,
    /// Top height.
    pub z_max: f32,
    /// Own material (door frames); `None` takes the wall material of the room on the viewed side.
    pub material: Option<Material>,
}

/// One prism of an object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectPart {
    /// Index into [`Scene::objects`].
    pub object: usize,
    /// The prism.
    pub part: Part,
}

/// A house ready to render and navigate: the spec plus the geometry derived from it.
#[derive(Clone, Debug)]
pub struct Scene {
    spec: SceneSpec,
    walls: Vec<Wall>,
    parts: Vec<ObjectPart>,
    bounds: Rect,
}

impl Scene {
    /// Generates the house for `seed` (deterministic: same seed, bit-identical scene).
    pub fn generate(seed: u64) -> Scene {
        let spec = generate_spec(seed);
        Scene::from_spec(spec).expect("generated scene spec is valid")
    }

    /// Builds the geometry of a spec after checking it; errors name the offending field.
    pub fn from_spec(spec: SceneSpec) -> Result<Scene, SceneError> {
        file::validate(&spec, "<scene spec>")?;
        Ok(Scene::build(spec))
    }

    fn build(spec: SceneSpec) -> Scene {
        let walls = build_walls(&spec);
        let parts = spec
            .objects
            .iter()
            .enumerate()
            .flat_map(|(i, o)| {
                build_parts(o)
                    .into_iter()
                    .map(move |part| ObjectPart { object: i, part })
            })
            .collect();
        let mut bounds = spec.rooms[0].rect;
        for r in &spec.rooms {
            bounds = bounds.union(&r.rect);
        }
        let bounds = bounds.expanded(spec.wall_thickness);
        Scene {
            spec,
            walls,
            parts,
            bounds,
        }
    }

    /// Reads a scene file (`.json`, `.yaml` or `.yml`); errors name the file and the field.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Scene, SceneError> {
        let path = path.as_ref();
        let spec = file::read_spec(path)?;
        Ok(Scene::build(spec))
    }

    /// Parses scene text (JSON or YAML, told apart by content); `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Scene, SceneError> {
        let spec = file::parse_spec(text, origin)?;
        Ok(Scene::build(spec))
    }

    /// Writes the scene file; the format follows the extension (`.yaml`/`.yml`, else JSON).
    pub fn save(&self, path: impl AsRef<std::path::Path>) -> Result<(), SceneError> {
        file::write_spec(&self.spec, path.as_ref())
    }

    /// The scene as pretty JSON text.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.spec).expect("scene spec serializes")
    }

    /// The spec this scene was built from.
    pub fn spec(&self) -> &SceneSpec {
        &self.spec
    }

    /// Seed it was generated from.
    pub fn seed(&self) -> u64 {
        self.spec.seed
    }

    /// Rooms, indexed by room id.
    pub fn rooms(&self) -> &[RoomSpec] {
        &self.spec.rooms
    }

    /// Doorways.
    pub fn doors(&self) -> &[DoorSpec] {
        &self.spec.doors
    }

    /// Objects (furniture).
    pub fn objects(&self) -> &[ObjectSpec] {
        &self.spec.objects
    }

    /// The object with this instance id.
    pub fn object(&self, id: u16) -> Option<&ObjectSpec> {
        self.spec.objects.iter().find(|o| o.id == id)
    }

    /// Objects of one goal category.
    pub fn objects_of(&self, category: ObjectCategory) -> impl Iterator<Item = &ObjectSpec> + '_ {
        self.spec
            .objects
            .iter()
            .filter(move |o| o.kind.category() == Some(category))
    }

    /// Rooms of one type.
    pub fn rooms_of(&self, room_type: RoomType) -> impl Iterator<Item = &RoomSpec> + '_ {
        self.spec
            .rooms
            .iter()
            .filter(move |r| r.room_type == room_type)
    }

    /// Goal categories present in the house.
    pub fn categories_present(&self) -> Vec<ObjectCategory> {
        ObjectCategory::ALL
            .into_iter()
            .filter(|&c| self.objects_of(c).next().is_some())
            .collect()
    }

    /// Room types present in the house.
    pub fn room_types_present(&self) -> Vec<RoomType> {
        RoomType::ALL
            .into_iter()
            .filter(|&t| self.rooms_of(t).next().is_some())
            .collect()
    }

    /// Wall, lintel and door-frame prisms.
    pub fn walls(&self) -> &[Wall] {
        &self.walls
    }

    /// All object prisms.
    pub fn object_parts(&self) -> &[ObjectPart] {
        &self.parts
    }

    /// Bounding rectangle of the house including its outer walls.
    pub fn bounds(&self) -> Rect {
        self.bounds
    }

    /// Ceiling height, metres.
    pub fn ceiling_height(&self) -> f32 {
        self.spec.ceiling_height
    }

    /// Id of the room containing `p` (on a wall line, the first room listed).
    pub fn room_at(&self, p: Vec2) -> Option<u8> {
        self.spec
            .rooms
            .iter()
            .find(|r| r.rect.contains(p))
            .map(|r| r.id)
    }
}

fn generate_spec(seed: u64) -> SceneSpec {
    let mut rng = SimRng::new(seed);
    let ceiling_height = ((rng.uniform(2.5, 2.9) * 20.0).round()) / 20.0;
    let wall_thickness = 0.1;
    let (rooms, doors) = layout::generate_layout(&mut rng.fork(1), ceiling_height);
    let mut look = rng.fork(2);
    let ceiling = Material::plain(jitter_colour(&mut look, [238, 236, 230], 0.03));
    let trim = Material::plain(*look.pick(&[
        [245, 245, 240],
        [120, 85, 55],
        [70, 50, 35],
        [200, 200, 200],
    ]));
    let objects = placement::furnish(&mut rng.fork(3), &rooms, &doors, wall_thickness);
    SceneSpec {
        format: SCENE_FORMAT,
        seed,
        ceiling_height,
        wall_thickness,
        ceiling,
        trim,
        rooms,
        doors,
        objects,
    }
}

/// Wall lines: (vertical, line position in mm) → (position, intervals along the line).
type WallLines = std::collections::BTreeMap<(bool, i64), (f32, Vec<(f32, f32)>)>;

/// Wall pieces along every room edge (shared edges once), cut at doors, with lintels over
/// doors and door jambs in the trim material.
fn build_walls(spec: &SceneSpec) -> Vec<Wall> {
    let t = spec.wall_thickness;
    let ceiling = spec.ceiling_height;
    let key = |x: f32| (x * 1000.0).round() as i64;
    // (vertical, line) -> intervals along the line.
    let mut lines: WallLines = Default::default();
    for r in &spec.rooms {
        let (a, b) = (r.rect.min, r.rect.max);
        for (vertical, line, lo, hi) in [
            (false, a.y, a.x, b.x),
            (false, b.y, a.x, b.x),
            (true, a.x, a.y, b.y),
            (true, b.x, a.y, b.y),
        ] {
            lines
                .entry((vertical, key(line)))
                .or_insert((line, Vec::new()))
                .1
                .push((lo, hi));
        }
    }
    let mut house = spec.rooms[0].rect;
    for r in &spec.rooms {
        house = house.union(&r.rect);
    }
    let window = Material::new(Pattern::Window, [180, 208, 235], spec.trim.base, 1.0);
    let mut walls = Vec::new();
    let mut push_box = |vertical: bool,
                        line: f32,
                        lo: f32,
                        hi: f32,
                        thick: f32,
                        z: (f32, f32),
                        material: Option<Material>| {
        if hi - lo <= 1e-4 {
            return;
        }
        let rect = if vertical {
            Rect::new(
                Vec2::new(line - thick * 0.5, lo),
                Vec2::new(line + thick * 0.5, hi),
            )
        } else {
            Rect::new(
                Vec2::new(lo, line - thick * 0.5),
                Vec2::new(hi, line + thick * 0.5),
            )
        };
        walls.push(Wall {
            footprint: Footprint::aligned(rect),
            z_min: z.0,
            z_max: z.1,
            material,
        });
    };
    for (&(vertical, _), (line, intervals)) in &lines {
        let mut iv = intervals.clone();
        iv.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut merged: Vec<(f32, f32)> = Vec::new();
        for (lo, hi) in iv {
            match merged.last_mut() {
                Some(last) if lo <= last.1 + 1e-4 => last.1 = last.1.max(hi),
                _ => merged.push((lo, hi)),
            }
        }
        // Doors on this line.
        let mut gaps: Vec<(f32, f32, f32)> = spec
            .doors
            .iter()
            .filter(|d| {
                if vertical {
                    key(d.a.x) == key(*line) && key(d.b.x) == key(*line)
                } else {
                    key(d.a.y) == key(*line) && key(d.b.y) == key(*line)
                }
            })
            .map(|d| {
                let (p, q) = if vertical {
                    (d.a.y, d.b.y)
                } else {
                    (d.a.x, d.b.x)
                };
                (p.min(q), p.max(q), d.height)
            })
            .collect();
        gaps.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut pieces: Vec<(f32, f32)> = Vec::new();
        for (lo, hi) in merged {
            let mut start = lo - t * 0.5;
            let end = hi + t * 0.5;
            for &(g0, g1, gh) in &gaps {
                if g1 <= start || g0 >= end {
                    continue;
                }
                push_box(vertical, *line, start, g0, t, (0.0, ceiling), None);
                pieces.push((start, g0));
                if gh < ceiling - 1e-3 {
                    push_box(vertical, *line, g0, g1, t, (gh, ceiling), None);
                    push_box(
                        vertical,
                        *line,
                        g0 - 0.02,
                        g1 + 0.02,
                        t + 0.04,
                        (gh, gh + 0.07),
                        Some(spec.trim),
                    );
                }
                push_box(
                    vertical,
                    *line,
                    g0 - 0.02,
                    g0 + 0.04,
                    t + 0.04,
                    (0.0, gh.min(ceiling)),
                    Some(spec.trim),
                );
                push_box(
                    vertical,
                    *line,
                    g1 - 0.04,
                    g1 + 0.02,
                    t + 0.04,
                    (0.0, gh.min(ceiling)),
                    Some(spec.trim),
                );
                start = g1;
            }
            push_box(vertical, *line, start, end, t, (0.0, ceiling), None);
            pieces.push((start, end));
        }
        // Windows on outer walls, placed from the spec alone (no file field needed).
        let outer = if vertical {
            key(*line) == key(house.min.x) || key(*line) == key(house.max.x)
        } else {
            key(*line) == key(house.min.y) || key(*line) == key(house.max.y)
        };
        if outer {
            for (a, b) in pieces {
                let h = mix64(
                    spec.seed
                        ^ (key(*line) as u64).wrapping_mul(31)
                        ^ (key(a) as u64).wrapping_mul(1_000_003),
                );
                let len = b - a;
                if len < 2.0 || h.is_multiple_of(4) {
                    continue;
                }
                let f = ((h >> 8) & 0xFFFF) as f32 / 65535.0;
                let width = (0.8 + 0.7 * f).min(len - 1.0);
                let c = (a + b) * 0.5;
                let sill = 0.85 + 0.15 * (((h >> 24) & 0xFF) as f32 / 255.0);
                let top = (sill + 1.1).min(ceiling - 0.3);
                push_box(
                    vertical,
                    *line,
                    c - width * 0.5,
                    c + width * 0.5,
                    t + 0.03,
                    (sill, top),
                    Some(window),
                );
            }
        }
    }
    walls
}

#[cfg(test)]
mod tests;
