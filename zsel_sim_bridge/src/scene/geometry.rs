//! Plane geometry of the house: axis-aligned rectangles, prism footprints (oriented boxes and
//! circles) and the agent's pose. World frame: x, y on the floor plane, z up, metres; a heading
//! of 0 faces +x and positive headings turn left (counter-clockwise seen from above).

use glam::Vec2;
use serde::{Deserialize, Serialize};

/// An axis-aligned rectangle on the floor plane.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rect {
    /// Corner with the smallest x and y.
    pub min: Vec2,
    /// Corner with the largest x and y.
    pub max: Vec2,
}

impl Rect {
    /// The rectangle spanning two corners (in any order).
    pub fn new(a: Vec2, b: Vec2) -> Rect {
        Rect {
            min: a.min(b),
            max: a.max(b),
        }
    }

    /// Extent along x.
    pub fn width(&self) -> f32 {
        self.max.x - self.min.x
    }

    /// Extent along y.
    pub fn height(&self) -> f32 {
        self.max.y - self.min.y
    }

    /// Area in square metres.
    pub fn area(&self) -> f32 {
        self.width() * self.height()
    }

    /// The centre point.
    pub fn center(&self) -> Vec2 {
        (self.min + self.max) * 0.5
    }

    /// Whether `p` lies inside or on the border.
    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    /// The rectangle grown by `d` on every side (shrunk for negative `d`).
    pub fn expanded(&self, d: f32) -> Rect {
        Rect {
            min: self.min - Vec2::splat(d),
            max: self.max + Vec2::splat(d),
        }
    }

    /// Whether the two rectangles overlap with positive area.
    pub fn overlaps(&self, other: &Rect) -> bool {
        self.min.x < other.max.x
            && other.min.x < self.max.x
            && self.min.y < other.max.y
            && other.min.y < self.max.y
    }

    /// The smallest rectangle holding both.
    pub fn union(&self, other: &Rect) -> Rect {
        Rect {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// Euclidean distance from `p` to the rectangle (0 inside).
    pub fn distance_to(&self, p: Vec2) -> f32 {
        let d = (self.min - p).max(p - self.max).max(Vec2::ZERO);
        d.length()
    }
}

/// The outline of a vertical prism seen from above.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Footprint {
    /// A rectangle of half-extents `half` (along its own x and y) rotated by `yaw` radians.
    Box { center: Vec2, half: Vec2, yaw: f32 },
    /// A disc.
    Cylinder { center: Vec2, radius: f32 },
}

impl Footprint {
    /// An axis-aligned box footprint.
    pub fn aligned(rect: Rect) -> Footprint {
        Footprint::Box {
            center: rect.center(),
            half: (rect.max - rect.min) * 0.5,
            yaw: 0.0,
        }
    }

    /// The centre point.
    pub fn center(&self) -> Vec2 {
        match *self {
            Footprint::Box { center, .. } | Footprint::Cylinder { center, .. } => center,
        }
    }

    /// Axis-aligned bounding rectangle.
    pub fn bounds(&self) -> Rect {
        match *self {
            Footprint::Box { center, half, yaw } => {
                let (s, c) = yaw.sin_cos();
                let e = Vec2::new(
                    (c * half.x).abs() + (s * half.y).abs(),
                    (s * half.x).abs() + (c * half.y).abs(),
                );
                Rect {
                    min: center - e,
                    max: center + e,
                }
            }
            Footprint::Cylinder { center, radius } => Rect {
                min: center - Vec2::splat(radius),
                max: center + Vec2::splat(radius),
            },
        }
    }

    /// Euclidean distance from `p` to the footprint (0 inside).
    pub fn distance_to(&self, p: Vec2) -> f32 {
        match *self {
            Footprint::Box { center, half, yaw } => {
                let local = rotate(p - center, -yaw);
                let d = (local.abs() - half).max(Vec2::ZERO);
                d.length()
            }
            Footprint::Cylinder { center, radius } => ((p - center).length() - radius).max(0.0),
        }
    }

    /// The same footprint moved by `offset`.
    pub fn translated(&self, offset: Vec2) -> Footprint {
        match *self {
            Footprint::Box { center, half, yaw } => Footprint::Box {
                center: center + offset,
                half,
                yaw,
            },
            Footprint::Cylinder { center, radius } => Footprint::Cylinder {
                center: center + offset,
                radius,
            },
        }
    }
}

/// Rotates `v` counter-clockwise by `angle` radians.
pub fn rotate(v: Vec2, angle: f32) -> Vec2 {
    let (s, c) = angle.sin_cos();
    Vec2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    let mut r = a.rem_euclid(tau);
    if r > std::f32::consts::PI {
        r -= tau;
    }
    r
}

/// Where the agent stands and which way it faces.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position on the floor plane, metres.
    pub position: Vec2,
    /// Heading in radians; 0 faces +x, positive is counter-clockwise (left).
    pub heading: f32,
}

impl Pose {
    /// A pose from coordinates and heading.
    pub fn new(x: f32, y: f32, heading: f32) -> Pose {
        Pose {
            position: Vec2::new(x, y),
            heading,
        }
    }

    /// Unit vector the agent faces.
    pub fn forward(&self) -> Vec2 {
        let (s, c) = self.heading.sin_cos();
        Vec2::new(c, s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotated_box_distance_and_bounds() {
        let f = Footprint::Box {
            center: Vec2::new(1.0, 1.0),
            half: Vec2::new(1.0, 0.5),
            yaw: std::f32::consts::FRAC_PI_2,
        };
        // Rotated by 90°: extends 0.5 in x and 1.0 in y.
        let b = f.bounds();
        assert!(
            (b.min - Vec2::new(0.5, 0.0)).length() < 1e-5
                && (b.max - Vec2::new(1.5, 2.0)).length() < 1e-5
        );
        assert_eq!(f.distance_to(Vec2::new(1.2, 1.8)), 0.0);
        assert!((f.distance_to(Vec2::new(2.5, 1.0)) - 1.0).abs() < 1e-5);
    }

    #[test]
    fn wrap_angle_range() {
        for a in [-10.0f32, -3.2, 0.0, 3.2, 7.0] {
            let w = wrap_angle(a);
            assert!(w > -std::f32::consts::PI - 1e-6 && w <= std::f32::consts::PI + 1e-6);
            assert!(
                ((a - w) / std::f32::consts::TAU - ((a - w) / std::f32::consts::TAU).round()).abs()
                    < 1e-4
            );
        }
    }
}
