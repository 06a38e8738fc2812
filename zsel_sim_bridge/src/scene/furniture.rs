//! Furniture: what kinds exist and how each is built from several vertical prisms, so that the
//! six goal categories differ in shape and silhouette (a chair has legs, a seat and a backrest;
//! a toilet a tank, a bowl and a seat; ...) and not in colour alone.

use super::appearance::{Material, Pattern};
use super::geometry::{rotate, Footprint};
use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};
use zsel_msgs::vocab::ObjectCategory;

/// Every kind of object a house can hold: the six goal categories first, then distractors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum ObjectKind {
    Bed,
    Chair,
    Couch,
    PottedPlant,
    Toilet,
    Tv,
    Table,
    CoffeeTable,
    Desk,
    Cabinet,
    Sink,
    Fridge,
    Shelf,
    Bathtub,
    Counter,
    Stove,
    Nightstand,
    Wardrobe,
    FloorLamp,
    Rug,
}

/// Semantic class of pixels that show no surface (outside the house).
pub const CLASS_VOID: u8 = 0;
/// Semantic class of wall (and door lintel) pixels.
pub const CLASS_WALL: u8 = 1;
/// Semantic class of floor pixels.
pub const CLASS_FLOOR: u8 = 2;
/// Semantic class of ceiling pixels.
pub const CLASS_CEILING: u8 = 3;
/// Object classes are `OBJECT_CLASS_BASE + ObjectKind as u8`.
pub const OBJECT_CLASS_BASE: u8 = 16;

impl ObjectKind {
    /// All kinds, in class-code order.
    pub const ALL: [ObjectKind; 20] = [
        ObjectKind::Bed,
        ObjectKind::Chair,
        ObjectKind::Couch,
        ObjectKind::PottedPlant,
        ObjectKind::Toilet,
        ObjectKind::Tv,
        ObjectKind::Table,
        ObjectKind::CoffeeTable,
        ObjectKind::Desk,
        ObjectKind::Cabinet,
        ObjectKind::Sink,
        ObjectKind::Fridge,
        ObjectKind::Shelf,
        ObjectKind::Bathtub,
        ObjectKind::Counter,
        ObjectKind::Stove,
        ObjectKind::Nightstand,
        ObjectKind::Wardrobe,
        ObjectKind::FloorLamp,
        ObjectKind::Rug,
    ];

    /// The goal category this kind is, if it is one of the six.
    pub fn category(self) -> Option<ObjectCategory> {
        match self {
            ObjectKind::Bed => Some(ObjectCategory::Bed),
            ObjectKind::Chair => Some(ObjectCategory::Chair),
            ObjectKind::Couch => Some(ObjectCategory::Couch),
            ObjectKind::PottedPlant => Some(ObjectCategory::PottedPlant),
            ObjectKind::Toilet => Some(ObjectCategory::Toilet),
            ObjectKind::Tv => Some(ObjectCategory::Tv),
            _ => None,
        }
    }

    /// The kind that is this goal category.
    pub fn from_category(c: ObjectCategory) -> ObjectKind {
        match c {
            ObjectCategory::Bed => ObjectKind::Bed,
            ObjectCategory::Chair => ObjectKind::Chair,
            ObjectCategory::Couch => ObjectKind::Couch,
            ObjectCategory::PottedPlant => ObjectKind::PottedPlant,
            ObjectCategory::Toilet => ObjectKind::Toilet,
            ObjectCategory::Tv => ObjectKind::Tv,
        }
    }

    /// The semantic class code of this kind's pixels.
    pub fn class_code(self) -> u8 {
        OBJECT_CLASS_BASE + self as u8
    }

    /// The kind with this semantic class code, if any.
    pub fn from_class_code(code: u8) -> Option<ObjectKind> {
        code.checked_sub(OBJECT_CLASS_BASE)
            .and_then(|i| ObjectKind::ALL.get(i as usize).copied())
    }

    /// Snake-case name, as in scene files.
    pub fn name(self) -> &'static str {
        match self {
            ObjectKind::Bed => "bed",
            ObjectKind::Chair => "chair",
            ObjectKind::Couch => "couch",
            ObjectKind::PottedPlant => "potted_plant",
            ObjectKind::Toilet => "toilet",
            ObjectKind::Tv => "tv",
            ObjectKind::Table => "table",
            ObjectKind::CoffeeTable => "coffee_table",
            ObjectKind::Desk => "desk",
            ObjectKind::Cabinet => "cabinet",
            ObjectKind::Sink => "sink",
            ObjectKind::Fridge => "fridge",
            ObjectKind::Shelf => "shelf",
            ObjectKind::Bathtub => "bathtub",
            ObjectKind::Counter => "counter",
            ObjectKind::Stove => "stove",
            ObjectKind::Nightstand => "nightstand",
            ObjectKind::Wardrobe => "wardrobe",
            ObjectKind::FloorLamp => "floor_lamp",
            ObjectKind::Rug => "rug",
        }
    }

    /// Typical overall size (depth along the object's facing direction, width, height), metres.
    pub fn typical_size(self) -> Vec3 {
        match self {
            ObjectKind::Bed => Vec3::new(2.05, 1.5, 1.05),
            ObjectKind::Chair => Vec3::new(0.5, 0.46, 0.95),
            ObjectKind::Couch => Vec3::new(0.9, 2.0, 0.85),
            ObjectKind::PottedPlant => Vec3::new(0.6, 0.6, 1.15),
            ObjectKind::Toilet => Vec3::new(0.68, 0.42, 0.82),
            ObjectKind::Tv => Vec3::new(0.45, 1.5, 1.4),
            ObjectKind::Table => Vec3::new(0.9, 1.6, 0.76),
            ObjectKind::CoffeeTable => Vec3::new(0.6, 1.1, 0.42),
            ObjectKind::Desk => Vec3::new(0.7, 1.3, 0.76),
            ObjectKind::Cabinet => Vec3::new(0.5, 0.9, 0.9),
            ObjectKind::Sink => Vec3::new(0.5, 0.7, 0.88),
            ObjectKind::Fridge => Vec3::new(0.7, 0.75, 1.85),
            ObjectKind::Shelf => Vec3::new(0.35, 0.9, 1.8),
            ObjectKind::Bathtub => Vec3::new(0.75, 1.65, 0.55),
            ObjectKind::Counter => Vec3::new(0.6, 1.8, 0.91),
            ObjectKind::Stove => Vec3::new(0.6, 0.6, 0.9),
            ObjectKind::Nightstand => Vec3::new(0.4, 0.45, 0.95),
            ObjectKind::Wardrobe => Vec3::new(0.6, 1.2, 2.0),
            ObjectKind::FloorLamp => Vec3::new(0.36, 0.36, 1.6),
            ObjectKind::Rug => Vec3::new(1.6, 2.2, 0.01),
        }
    }
}

/// One object as a scene file records it; its prisms are derived from these fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectSpec {
    /// Instance id, unique in the scene, ≥ 1 (0 marks walls, floor and ceiling in semantics).
    pub id: u16,
    /// What it is.
    pub kind: ObjectKind,
    /// Index of the room holding it.
    pub room: u8,
    /// Centre of its footprint on the floor plane.
    pub position: Vec2,
    /// Direction its front faces, radians (0 = +x).
    pub yaw: f32,
    /// Depth (along its front direction), width and height, metres.
    pub size: Vec3,
    /// Main colour.
    pub colour: [u8; 3],
    /// Secondary colour (cushions, blanket, seat, shade, screen glow).
    pub accent: [u8; 3],
}

/// One vertical prism of an object, in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Part {
    /// Outline seen from above.
    pub footprint: Footprint,
    /// Bottom height.
    pub z_min: f32,
    /// Top height.
    pub z_max: f32,
    /// Surface appearance.
    pub material: Material,
}

struct Builder<'a> {
    spec: &'a ObjectSpec,
    parts: Vec<Part>,
}

impl Builder<'_> {
    /// A box given in the object's local frame by x and y ranges (x = front direction).
    fn boxed(&mut self, x: (f32, f32), y: (f32, f32), z: (f32, f32), material: Material) {
        let c = Vec2::new((x.0 + x.1) * 0.5, (y.0 + y.1) * 0.5);
        let half = Vec2::new((x.1 - x.0).abs() * 0.5, (y.1 - y.0).abs() * 0.5);
        let center = self.spec.position + rotate(c, self.spec.yaw);
        self.parts.push(Part {
            footprint: Footprint::Box {
                center,
                half,
                yaw: self.spec.yaw,
            },
            z_min: z.0,
            z_max: z.1,
            material,
        });
    }

    fn cylinder(&mut self, at: Vec2, radius: f32, z: (f32, f32), material: Material) {
        let center = self.spec.position + rotate(at, self.spec.yaw);
        self.parts.push(Part {
            footprint: Footprint::Cylinder { center, radius },
            z_min: z.0,
            z_max: z.1,
            material,
        });
    }

    fn legs(&mut self, d: f32, w: f32, inset: f32, thick: f32, z: (f32, f32), material: Material) {
        for sx in [-1.0f32, 1.0] {
            for sy in [-1.0f32, 1.0] {
                let cx = sx * (d * 0.5 - inset);
                let cy = sy * (w * 0.5 - inset);
                self.boxed(
                    (cx - thick * 0.5, cx + thick * 0.5),
                    (cy - thick * 0.5, cy + thick * 0.5),
                    z,
                    material,
                );
            }
        }
    }
}

fn shade(c: [u8; 3], k: f32) -> [u8; 3] {
    c.map(|x| (x as f32 * k).clamp(0.0, 255.0) as u8)
}

/// The prisms making up an object, derived deterministically from its spec.
pub fn build_parts(spec: &ObjectSpec) -> Vec<Part> {
    let mut b = Builder {
        spec,
        parts: Vec::with_capacity(12),
    };
    let (d, w, h) = (spec.size.x, spec.size.y, spec.size.z);
    let (x0, x1, y0, y1) = (-d * 0.5, d * 0.5, -w * 0.5, w * 0.5);
    let main = spec.colour;
    let accent = spec.accent;
    let plain = Material::plain(main);
    let dark = Material::plain(shade(main, 0.6));
    use Pattern::*;
    match spec.kind {
        ObjectKind::Bed => {
            let wood = Material::new(Planks, main, shade(main, 0.8), 0.09);
            b.legs(d, w, 0.05, 0.07, (0.0, 0.14), dark);
            b.boxed((x0, x1), (y0, y1), (0.14, 0.4), wood);
            b.boxed(
                (x0 + 0.06, x1 - 0.04),
                (y0 + 0.04, y1 - 0.04),
                (0.4, 0.6),
                Material::new(Speckle, [235, 232, 225], [0, 0, 0], 1.0),
            );
            b.boxed(
                (x0 + 0.62, x1 + 0.01),
                (y0 - 0.015, y1 + 0.015),
                (0.36, 0.66),
                Material::new(Speckle, accent, accent, 1.0),
            );
            let pw = w * 0.5 - 0.1;
            for s in [-1.0f32, 1.0] {
                let cy = s * w * 0.25;
                b.boxed(
                    (x0 + 0.12, x0 + 0.46),
                    (cy - pw * 0.5, cy + pw * 0.5),
                    (0.6, 0.74),
                    Material::new(Speckle, [245, 245, 240], [0, 0, 0], 1.0),
                );
            }
            b.boxed(
                (x0, x0 + 0.08),
                (y0 - 0.02, y1 + 0.02),
                (0.0, h),
                Material::new(Panels, shade(main, 0.85), shade(main, 0.5), 1.0),
            );
            b.boxed((x1 - 0.05, x1), (y0, y1), (0.0, 0.55), wood);
        }
        ObjectKind::Chair => {
            let seat_z = 0.44;
            b.legs(d, w, 0.04, 0.04, (0.0, seat_z), dark);
            b.boxed(
                (x0, x1),
                (y0, y1),
                (seat_z, seat_z + 0.05),
                Material::plain(accent),
            );
            for s in [-1.0f32, 1.0] {
                let cy = s * (w * 0.5 - 0.03);
                b.boxed(
                    (x0, x0 + 0.05),
                    (cy - 0.025, cy + 0.025),
                    (seat_z + 0.05, h),
                    plain,
                );
            }
            b.boxed((x0, x0 + 0.05), (y0, y1), (h - 0.2, h), plain);
            b.boxed(
                (x0 + 0.01, x0 + 0.04),
                (y0 + 0.1, y1 - 0.1),
                (seat_z + 0.2, seat_z + 0.26),
                plain,
            );
        }
        ObjectKind::Couch => {
            let fabric = Material::new(Speckle, main, main, 1.0);
            let arm = 0.2;
            b.legs(d, w, 0.06, 0.06, (0.0, 0.1), Material::plain([40, 30, 25]));
            b.boxed((x0, x1 - 0.02), (y0 + arm, y1 - arm), (0.1, 0.4), fabric);
            b.boxed(
                (x0, x0 + 0.24),
                (y0, y1),
                (0.1, h),
                Material::new(Speckle, shade(main, 0.92), main, 1.0),
            );
            for s in [-1.0f32, 1.0] {
                let (a, c) = if s < 0.0 {
                    (y0, y0 + arm)
                } else {
                    (y1 - arm, y1)
                };
                b.boxed((x0, x1), (a, c), (0.1, 0.64), fabric);
                let _ = s;
            }
            let n = if w > 1.7 { 3 } else { 2 };
            let inner = w - 2.0 * arm;
            let cw = inner / n as f32;
            for i in 0..n {
                let a = y0 + arm + cw * i as f32 + 0.015;
                b.boxed(
                    (x0 + 0.24, x1 - 0.01),
                    (a, a + cw - 0.03),
                    (0.4, 0.5),
                    Material::new(Speckle, accent, accent, 1.0),
                );
            }
        }
        ObjectKind::PottedPlant => {
            let r = (w * 0.5).min(d * 0.5);
            let pot = Material::new(Speckle, main, main, 1.0);
            let leaves = Material::new(Leaves, accent, shade(accent, 0.55), 0.07);
            let pot_r = r * 0.5;
            let pot_h = h * 0.3;
            b.cylinder(Vec2::ZERO, pot_r, (0.0, pot_h), pot);
            b.cylinder(
                Vec2::ZERO,
                pot_r + 0.02,
                (pot_h - 0.04, pot_h),
                Material::plain(shade(main, 0.8)),
            );
            b.cylinder(Vec2::ZERO, r * 0.55, (pot_h, pot_h + 0.12), leaves);
            b.cylinder(Vec2::ZERO, r * 0.95, (pot_h + 0.1, h * 0.62), leaves);
            b.cylinder(Vec2::ZERO, r * 0.75, (h * 0.6, h * 0.82), leaves);
            b.cylinder(Vec2::ZERO, r * 0.4, (h * 0.8, h), leaves);
            for k in 0..3 {
                let a = k as f32 * 2.1 + 0.4;
                b.cylinder(
                    Vec2::new(a.cos(), a.sin()) * r * 0.55,
                    r * 0.42,
                    (h * 0.45, h * 0.75 + 0.05 * k as f32),
                    leaves,
                );
            }
        }
        ObjectKind::Toilet => {
            let ceramic = Material::plain(main);
            b.boxed((x0, x0 + 0.2), (-0.2, 0.2), (0.4, 0.78), ceramic);
            b.boxed(
                (x0 - 0.005, x0 + 0.22),
                (-0.215, 0.215),
                (0.78, 0.82),
                Material::plain(shade(main, 0.95)),
            );
            b.boxed((x0 + 0.18, x0 + 0.36), (-0.11, 0.11), (0.0, 0.4), ceramic);
            let bowl_x = x1 - 0.21;
            b.cylinder(Vec2::new(bowl_x, 0.0), 0.13, (0.0, 0.28), ceramic);
            b.cylinder(Vec2::new(bowl_x, 0.0), 0.2, (0.28, 0.4), ceramic);
            b.cylinder(
                Vec2::new(bowl_x, 0.0),
                0.205,
                (0.4, 0.43),
                Material::plain(accent),
            );
            b.cylinder(
                Vec2::new(bowl_x - 0.01, 0.0),
                0.12,
                (0.4, 0.435),
                Material::plain(shade(main, 0.55)),
            );
        }
        ObjectKind::Tv => {
            b.boxed(
                (x0, x1),
                (y0, y1),
                (0.0, 0.5),
                Material::new(Panels, main, shade(main, 0.5), 1.0),
            );
            b.boxed(
                (x0 + 0.08, x0 + 0.16),
                (-0.08, 0.08),
                (0.5, 0.62),
                Material::plain([30, 30, 32]),
            );
            b.boxed(
                (x0 + 0.04, x0 + 0.36),
                (-0.2, 0.2),
                (0.5, 0.52),
                Material::plain([30, 30, 32]),
            );
            let sw = w * 0.46;
            b.boxed(
                (x0 + 0.08, x0 + 0.14),
                (-sw, sw),
                (0.62, h),
                Material::new(Screen, accent, shade(accent, 0.3), 1.0),
            );
        }
        ObjectKind::Table | ObjectKind::CoffeeTable => {
            let top = 0.045;
            let wood = Material::new(Planks, main, shade(main, 0.8), 0.12);
            b.legs(d, w, 0.07, 0.06, (0.0, h - top), dark);
            b.boxed((x0, x1), (y0, y1), (h - top, h), wood);
            if spec.kind == ObjectKind::CoffeeTable {
                b.boxed(
                    (x0 + 0.05, x1 - 0.05),
                    (y0 + 0.05, y1 - 0.05),
                    (0.08, 0.11),
                    wood,
                );
            }
        }
        ObjectKind::Desk => {
            let wood = Material::new(Planks, main, shade(main, 0.8), 0.12);
            b.boxed((x0, x1), (y0, y1), (h - 0.04, h), wood);
            b.boxed(
                (x0 + 0.02, x1 - 0.02),
                (y0, y0 + 0.42),
                (0.0, h - 0.04),
                Material::new(Panels, shade(main, 0.9), [200, 200, 200], 1.0),
            );
            b.boxed(
                (x0 + 0.05, x0 + 0.1),
                (y1 - 0.08, y1 - 0.02),
                (0.0, h - 0.04),
                dark,
            );
            b.boxed(
                (x1 - 0.1, x1 - 0.05),
                (y1 - 0.08, y1 - 0.02),
                (0.0, h - 0.04),
                dark,
            );
            b.boxed(
                (x0 + 0.05, x0 + 0.08),
                (y0 + 0.42, y1 - 0.02),
                (0.3, h - 0.04),
                dark,
            );
            b.boxed(
                (x0 + 0.15, x0 + 0.45),
                (0.0, 0.35),
                (h, h + 0.02),
                Material::plain(accent),
            );
        }
        ObjectKind::Cabinet | ObjectKind::Wardrobe => {
            b.boxed(
                (x0, x1),
                (y0, y1),
                (0.0, h - 0.03),
                Material::new(Panels, main, accent, 1.0),
            );
            b.boxed(
                (x0 - 0.01, x1 + 0.02),
                (y0 - 0.02, y1 + 0.02),
                (h - 0.03, h),
                Material::plain(shade(main, 0.8)),
            );
        }
        ObjectKind::Sink => {
            b.boxed(
                (x0, x1),
                (y0, y1),
                (0.0, h - 0.06),
                Material::new(Panels, main, [200, 200, 200], 1.0),
            );
            b.boxed(
                (x0, x1),
                (y0, y1),
                (h - 0.06, h - 0.03),
                Material::plain([225, 225, 220]),
            );
            b.cylinder(
                Vec2::new(0.03, 0.0),
                0.17,
                (h - 0.03, h),
                Material::plain([245, 245, 245]),
            );
            b.cylinder(
                Vec2::new(0.03, 0.0),
                0.13,
                (h - 0.03, h + 0.005),
                Material::plain([185, 190, 195]),
            );
            b.boxed(
                (x0 + 0.03, x0 + 0.07),
                (-0.02, 0.02),
                (h, h + 0.18),
                Material::plain([190, 190, 200]),
            );
            b.boxed(
                (x0, x0 + 0.02),
                (y0 + 0.05, y1 - 0.05),
                (1.2, 1.8),
                Material::new(Panels, [175, 195, 210], [175, 195, 210], 1.0),
            );
        }
        ObjectKind::Fridge => {
            let body = Material::new(Panels, main, shade(main, 0.6), 1.0);
            b.boxed((x0, x1), (y0, y1), (0.0, h * 0.64), body);
            b.boxed((x0, x1), (y0, y1), (h * 0.64, h), body);
        }
        ObjectKind::Shelf => {
            b.boxed(
                (x0, x1),
                (y0, y1),
                (0.0, h),
                Material::new(Books, main, main, 0.36),
            );
        }
        ObjectKind::Bathtub => {
            let ceramic = Material::plain(main);
            let rim = 0.08;
            b.boxed((x0, x1), (y0, y1), (0.0, h * 0.55), ceramic);
            b.boxed((x0, x1), (y0, y0 + rim), (h * 0.55, h), ceramic);
            b.boxed((x0, x1), (y1 - rim, y1), (h * 0.55, h), ceramic);
            b.boxed((x0, x0 + rim), (y0 + rim, y1 - rim), (h * 0.55, h), ceramic);
            b.boxed((x1 - rim, x1), (y0 + rim, y1 - rim), (h * 0.55, h), ceramic);
            b.boxed(
                (x0 + rim, x1 - rim),
                (y0 + rim, y1 - rim),
                (h * 0.55 - 0.01, h * 0.55 + 0.005),
                Material::plain(accent),
            );
        }
        ObjectKind::Counter => {
            b.boxed(
                (x0 + 0.03, x1 - 0.03),
                (y0, y1),
                (0.0, h - 0.05),
                Material::new(Panels, main, [210, 210, 210], 1.0),
            );
            b.boxed(
                (x0, x1),
                (y0, y1),
                (h - 0.05, h),
                Material::new(Speckle, accent, accent, 1.0),
            );
            b.boxed(
                (x0, x0 + 0.35),
                (y0, y1),
                (1.5, 2.15),
                Material::new(Panels, main, [210, 210, 210], 1.0),
            );
        }
        ObjectKind::Stove => {
            b.boxed(
                (x0, x1),
                (y0, y1),
                (0.0, h - 0.04),
                Material::new(Panels, main, [40, 40, 40], 1.0),
            );
            b.boxed(
                (x0, x1),
                (y0, y1),
                (h - 0.04, h),
                Material::plain([35, 35, 38]),
            );
            for (cx, cy) in [(-0.13, -0.13), (-0.13, 0.13), (0.13, -0.13), (0.13, 0.13)] {
                b.cylinder(
                    Vec2::new(cx, cy),
                    0.08,
                    (h, h + 0.015),
                    Material::plain([80, 80, 85]),
                );
            }
            b.boxed(
                (x0, x0 + 0.06),
                (y0, y1),
                (h, h + 0.12),
                Material::plain(shade(main, 0.8)),
            );
        }
        ObjectKind::Nightstand => {
            let body_h = 0.55;
            b.boxed(
                (x0, x1),
                (y0, y1),
                (0.0, body_h),
                Material::new(Panels, main, [200, 190, 150], 1.0),
            );
            b.cylinder(
                Vec2::ZERO,
                0.05,
                (body_h, body_h + 0.2),
                Material::plain([60, 55, 50]),
            );
            b.cylinder(Vec2::ZERO, 0.12, (body_h + 0.2, h), Material::plain(accent));
        }
        ObjectKind::FloorLamp => {
            b.cylinder(Vec2::ZERO, 0.15, (0.0, 0.04), Material::plain([50, 50, 50]));
            b.cylinder(
                Vec2::ZERO,
                0.02,
                (0.04, h - 0.28),
                Material::plain([60, 60, 60]),
            );
            b.cylinder(Vec2::ZERO, d * 0.5, (h - 0.3, h), Material::plain(accent));
        }
        ObjectKind::Rug => {
            b.boxed(
                (x0, x1),
                (y0, y1),
                (0.0, h),
                Material::new(Stripes, main, accent, 0.2),
            );
        }
    }
    b.parts
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: ObjectKind) -> ObjectSpec {
        ObjectSpec {
            id: 1,
            kind,
            room: 0,
            position: Vec2::new(1.0, 2.0),
            yaw: 0.3,
            size: kind.typical_size(),
            colour: [120, 80, 60],
            accent: [60, 120, 60],
        }
    }

    #[test]
    fn goal_categories_are_several_prisms_within_their_size() {
        for c in ObjectCategory::ALL {
            let kind = ObjectKind::from_category(c);
            assert_eq!(kind.category(), Some(c));
            let s = spec(kind);
            let parts = build_parts(&s);
            assert!(parts.len() >= 3, "{kind:?} has {} parts", parts.len());
            let reach = s.size.truncate().length() * 0.5 + 0.05;
            for p in &parts {
                assert!(
                    p.z_min < p.z_max && p.z_max <= s.size.z + 0.02,
                    "{kind:?} {p:?}"
                );
                assert!(
                    (p.footprint.center() - s.position).length() <= reach,
                    "{kind:?} part outside"
                );
            }
        }
    }

    #[test]
    fn class_codes_round_trip() {
        for k in ObjectKind::ALL {
            assert_eq!(ObjectKind::from_class_code(k.class_code()), Some(k));
        }
        assert_eq!(ObjectKind::from_class_code(CLASS_WALL), None);
    }
}
