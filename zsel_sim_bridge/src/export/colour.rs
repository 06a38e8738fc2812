//! Colour maps for depth and semantic buffers.

use crate::render::{SemanticPixel, NO_ROOM};
use crate::scene::{mix64, CLASS_CEILING, CLASS_FLOOR, CLASS_VOID, CLASS_WALL};

/// Which field of the semantic buffer to colour by.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SemanticColouring {
    /// A distinct colour per object instance; structure in greys.
    Instance,
    /// A colour per semantic class (the six goal categories in saturated colours).
    Class,
    /// A colour per room.
    Room,
}

/// Depth in metres to a turbo-like colour map (near = dark blue, far = red), `max_depth` red.
pub fn depth_to_rgb(depth: &[f32], max_depth: f32) -> Vec<u8> {
    let mut out = Vec::with_capacity(depth.len() * 3);
    for &d in depth {
        let t = (d / max_depth).clamp(0.0, 1.0);
        // Piecewise-linear approximation of turbo.
        let stops: [(f32, [f32; 3]); 6] = [
            (0.0, [48.0, 18.0, 59.0]),
            (0.2, [65.0, 130.0, 240.0]),
            (0.4, [30.0, 220.0, 170.0]),
            (0.6, [165.0, 250.0, 60.0]),
            (0.8, [250.0, 170.0, 40.0]),
            (1.0, [180.0, 20.0, 10.0]),
        ];
        let k = stops.iter().position(|s| s.0 >= t).unwrap_or(5).max(1);
        let (t0, c0) = stops[k - 1];
        let (t1, c1) = stops[k];
        let f = (t - t0) / (t1 - t0);
        for ch in 0..3 {
            out.push((c0[ch] + (c1[ch] - c0[ch]) * f) as u8);
        }
    }
    out
}

fn hashed_colour(key: u64) -> [u8; 3] {
    let h = mix64(key.wrapping_add(0x1234_5678));
    [
        64 + (h & 0xBF) as u8,
        64 + ((h >> 8) & 0xBF) as u8,
        64 + ((h >> 16) & 0xBF) as u8,
    ]
}

/// Colour of a semantic class code (goal categories fixed and saturated).
pub fn class_colour(class: u8) -> [u8; 3] {
    match class {
        CLASS_VOID => [0, 0, 0],
        CLASS_WALL => [150, 150, 150],
        CLASS_FLOOR => [90, 90, 90],
        CLASS_CEILING => [200, 200, 200],
        c => match crate::scene::ObjectKind::from_class_code(c).and_then(|k| k.category()) {
            Some(cat) => [
                [230, 25, 75],
                [60, 180, 75],
                [255, 225, 25],
                [0, 130, 200],
                [245, 130, 48],
                [145, 30, 180],
            ][cat.index()],
            None => hashed_colour(c as u64).map(|x| x / 2 + 40),
        },
    }
}

/// Semantic buffer to RGB bytes.
pub fn semantic_to_rgb(sem: &[SemanticPixel], by: SemanticColouring) -> Vec<u8> {
    let mut out = Vec::with_capacity(sem.len() * 3);
    for s in sem {
        let c = match by {
            SemanticColouring::Instance if s.instance != 0 => hashed_colour(s.instance as u64),
            SemanticColouring::Instance | SemanticColouring::Class => class_colour(s.class),
            SemanticColouring::Room if s.room == NO_ROOM => [0, 0, 0],
            SemanticColouring::Room => hashed_colour(1000 + s.room as u64),
        };
        out.extend_from_slice(&c);
    }
    out
}
