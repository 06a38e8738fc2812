//! Scene files: JSON or YAML text of a [`SceneSpec`], read section by section so that an error
//! names the file and the field (`objects[3].kind: unknown variant ...`), then checked for
//! consistency (rooms numbered in order, doors on shared walls, objects inside their rooms).

use super::{DoorSpec, ObjectSpec, RoomSpec, SceneSpec, SCENE_FORMAT};
use serde::de::DeserializeOwned;
use std::path::Path;

/// Why a scene could not be read, written or accepted.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read or written.
    #[error("scene file {file}: {source}")]
    Io {
        file: String,
        source: std::io::Error,
    },
    /// The text is not valid JSON/YAML, or a field has the wrong shape or value.
    #[error("scene file {file}: field {field}: {message}")]
    Field {
        file: String,
        field: String,
        message: String,
    },
}

fn field_err(file: &str, field: impl Into<String>, message: impl Into<String>) -> SceneError {
    SceneError::Field {
        file: file.to_string(),
        field: field.into(),
        message: message.into(),
    }
}

/// Reads and checks a scene file.
pub(super) fn read_spec(path: &Path) -> Result<SceneSpec, SceneError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
        file: name.clone(),
        source,
    })?;
    parse_spec(&text, &name)
}

/// Parses and checks scene text; JSON if it starts with `{`, YAML otherwise.
pub(super) fn parse_spec(text: &str, origin: &str) -> Result<SceneSpec, SceneError> {
    let value: serde_json::Value = if text.trim_start().starts_with('{') {
        serde_json::from_str(text).map_err(|e| field_err(origin, "(document)", e.to_string()))?
    } else {
        serde_yaml::from_str(text).map_err(|e| field_err(origin, "(document)", e.to_string()))?
    };
    let obj = value
        .as_object()
        .ok_or_else(|| field_err(origin, "(document)", "expected a mapping at the top level"))?;
    fn take<T: DeserializeOwned>(
        obj: &serde_json::Map<String, serde_json::Value>,
        origin: &str,
        key: &str,
    ) -> Result<T, SceneError> {
        let v = obj
            .get(key)
            .ok_or_else(|| field_err(origin, key, "missing"))?;
        serde_json::from_value(v.clone()).map_err(|e| field_err(origin, key, e.to_string()))
    }
    fn take_list<T: DeserializeOwned>(
        obj: &serde_json::Map<String, serde_json::Value>,
        origin: &str,
        key: &str,
    ) -> Result<Vec<T>, SceneError> {
        let v = obj
            .get(key)
            .ok_or_else(|| field_err(origin, key, "missing"))?;
        let items = v
            .as_array()
            .ok_or_else(|| field_err(origin, key, "expected a list"))?;
        items
            .iter()
            .enumerate()
            .map(|(i, item)| {
                serde_json::from_value(item.clone())
                    .map_err(|e| field_err(origin, format!("{key}[{i}]"), e.to_string()))
            })
            .collect()
    }
    let spec = SceneSpec {
        format: take(obj, origin, "format")?,
        seed: take(obj, origin, "seed")?,
        ceiling_height: take(obj, origin, "ceiling_height")?,
        wall_thickness: take(obj, origin, "wall_thickness")?,
        ceiling: take(obj, origin, "ceiling")?,
        trim: take(obj, origin, "trim")?,
        rooms: take_list::<RoomSpec>(obj, origin, "rooms")?,
        doors: take_list::<DoorSpec>(obj, origin, "doors")?,
        objects: take_list::<ObjectSpec>(obj, origin, "objects")?,
    };
    validate(&spec, origin)?;
    Ok(spec)
}

/// Writes a spec as YAML (`.yaml`/`.yml`) or pretty JSON (anything else).
pub(super) fn write_spec(spec: &SceneSpec, path: &Path) -> Result<(), SceneError> {
    let name = path.display().to_string();
    let yaml = matches!(
        path.extension().and_then(|e| e.to_str()),
        Some("yaml" | "yml")
    );
    let text = if yaml {
        serde_yaml::to_string(spec).map_err(|e| field_err(&name, "(document)", e.to_string()))?
    } else {
        serde_json::to_string_pretty(spec)
            .map_err(|e| field_err(&name, "(document)", e.to_string()))?
    };
    std::fs::write(path, text).map_err(|source| SceneError::Io { file: name, source })
}

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Checks a spec's internal consistency; the error names the first offending field.
pub(super) fn validate(spec: &SceneSpec, origin: &str) -> Result<(), SceneError> {
    if spec.format != SCENE_FORMAT {
        return Err(field_err(
            origin,
            "format",
            format!(
                "version {} is not supported (expected {SCENE_FORMAT})",
                spec.format
            ),
        ));
    }
    if !(spec.ceiling_height.is_finite() && (1.5..=6.0).contains(&spec.ceiling_height)) {
        return Err(field_err(
            origin,
            "ceiling_height",
            format!("{} is outside 1.5..=6 m", spec.ceiling_height),
        ));
    }
    if !(spec.wall_thickness.is_finite() && (0.01..=0.5).contains(&spec.wall_thickness)) {
        return Err(field_err(
            origin,
            "wall_thickness",
            format!("{} is outside 0.01..=0.5 m", spec.wall_thickness),
        ));
    }
    if spec.rooms.is_empty() || spec.rooms.len() > 250 {
        return Err(field_err(
            origin,
            "rooms",
            format!("{} rooms; expected 1..=250", spec.rooms.len()),
        ));
    }
    for (i, r) in spec.rooms.iter().enumerate() {
        if r.id as usize != i {
            return Err(field_err(
                origin,
                format!("rooms[{i}].id"),
                format!("is {}; rooms must be numbered 0, 1, 2, ... in order", r.id),
            ));
        }
        let (a, b) = (r.rect.min, r.rect.max);
        if !finite(&[a.x, a.y, b.x, b.y]) || b.x - a.x < 0.5 || b.y - a.y < 0.5 {
            return Err(field_err(
                origin,
                format!("rooms[{i}].rect"),
                format!(
                    "{:?} must have min < max and sides of at least 0.5 m",
                    r.rect
                ),
            ));
        }
        for (j, o) in spec.rooms.iter().enumerate().take(i) {
            if r.rect.overlaps(&o.rect) {
                return Err(field_err(
                    origin,
                    format!("rooms[{i}].rect"),
                    format!("overlaps rooms[{j}]"),
                ));
            }
        }
        for (what, m) in [("floor", &r.floor), ("wall", &r.wall)] {
            if !(m.scale.is_finite() && m.scale > 0.0) {
                return Err(field_err(
                    origin,
                    format!("rooms[{i}].{what}.scale"),
                    format!("{} must be positive", m.scale),
                ));
            }
        }
    }
    let n_rooms = spec.rooms.len();
    for (i, d) in spec.doors.iter().enumerate() {
        for (k, &r) in d.rooms.iter().enumerate() {
            if r as usize >= n_rooms {
                return Err(field_err(
                    origin,
                    format!("doors[{i}].rooms[{k}]"),
                    format!("room {r} does not exist ({n_rooms} rooms)"),
                ));
            }
        }
        if d.rooms[0] == d.rooms[1] {
            return Err(field_err(
                origin,
                format!("doors[{i}].rooms"),
                "a door must join two different rooms",
            ));
        }
        if !finite(&[d.a.x, d.a.y, d.b.x, d.b.y, d.height]) || d.width() < 0.4 || d.height <= 0.5 {
            return Err(field_err(
                origin,
                format!("doors[{i}]"),
                "needs finite ends at least 0.4 m apart and a height above 0.5 m",
            ));
        }
        let vertical = (d.a.x - d.b.x).abs() < 1e-4;
        let horizontal = (d.a.y - d.b.y).abs() < 1e-4;
        if !vertical && !horizontal {
            return Err(field_err(
                origin,
                format!("doors[{i}]"),
                "ends a and b must lie on an axis-aligned wall",
            ));
        }
        let (ra, rb) = (
            &spec.rooms[d.rooms[0] as usize].rect,
            &spec.rooms[d.rooms[1] as usize].rect,
        );
        let c = d.center();
        if ra.distance_to(c) > 1e-3 || rb.distance_to(c) > 1e-3 {
            return Err(field_err(
                origin,
                format!("doors[{i}]"),
                format!(
                    "centre {c} is not on the wall shared by rooms {} and {}",
                    d.rooms[0], d.rooms[1]
                ),
            ));
        }
    }
    let mut seen = std::collections::HashSet::new();
    for (i, o) in spec.objects.iter().enumerate() {
        if o.id == 0 || !seen.insert(o.id) {
            return Err(field_err(
                origin,
                format!("objects[{i}].id"),
                format!("{} must be ≥ 1 and unique", o.id),
            ));
        }
        if o.room as usize >= n_rooms {
            return Err(field_err(
                origin,
                format!("objects[{i}].room"),
                format!("room {} does not exist ({n_rooms} rooms)", o.room),
            ));
        }
        if !finite(&[o.position.x, o.position.y, o.yaw]) {
            return Err(field_err(
                origin,
                format!("objects[{i}].position"),
                "must be finite",
            ));
        }
        if !finite(&[o.size.x, o.size.y, o.size.z])
            || o.size.min_element() <= 0.0
            || o.size.max_element() > 10.0
        {
            return Err(field_err(
                origin,
                format!("objects[{i}].size"),
                format!("{} must be positive and at most 10 m", o.size),
            ));
        }
        if spec.rooms[o.room as usize].rect.distance_to(o.position) > 1e-3 {
            return Err(field_err(
                origin,
                format!("objects[{i}].position"),
                format!("{} is outside its room {}", o.position, o.room),
            ));
        }
    }
    Ok(())
}
