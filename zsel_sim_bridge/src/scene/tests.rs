//! Tests of scene generation and scene files.

use super::*;

#[test]
fn same_seed_gives_identical_scene_and_different_seeds_differ() {
    let a = Scene::generate(42);
    let b = Scene::generate(42);
    assert_eq!(a.spec(), b.spec());
    assert_eq!(a.to_json(), b.to_json());
    assert_eq!(a.walls(), b.walls());
    let c = Scene::generate(43);
    assert_ne!(a.spec(), c.spec());
}

#[test]
fn houses_have_3_to_10_typed_rooms_doors_and_furniture_with_priors() {
    let mut counts = std::collections::HashMap::new();
    let mut categories = std::collections::HashMap::new();
    for seed in 0..40 {
        let s = Scene::generate(seed);
        let n = s.rooms().len();
        assert!((3..=10).contains(&n), "seed {seed}: {n} rooms");
        assert!(s.doors().len() >= n - 1, "seed {seed}: too few doors");
        assert!(s
            .rooms()
            .iter()
            .any(|r| r.room_type == RoomType::LivingRoom));
        for o in s.objects() {
            let room = s.rooms()[o.room as usize].room_type;
            if o.kind == ObjectKind::Toilet {
                assert_eq!(
                    room,
                    RoomType::Bathroom,
                    "seed {seed}: toilet outside a bathroom"
                );
            }
            if o.kind == ObjectKind::Bed {
                assert_eq!(
                    room,
                    RoomType::Bedroom,
                    "seed {seed}: bed outside a bedroom"
                );
            }
            assert!(s.rooms()[o.room as usize].rect.contains(o.position));
            *counts.entry(o.kind).or_insert(0) += 1;
        }
        for c in s.categories_present() {
            *categories.entry(c).or_insert(0) += 1;
        }
    }
    // Every goal category appears in most houses.
    for c in ObjectCategory::ALL {
        let k = categories.get(&c).copied().unwrap_or(0);
        assert!(k >= 20, "{c} only in {k} of 40 houses");
    }
    assert!(
        counts.len() >= 14,
        "only {} object kinds used",
        counts.len()
    );
}

#[test]
fn scene_round_trips_through_json_and_yaml_files() {
    let dir = std::env::temp_dir().join(format!("zsel_scene_rt_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = Scene::generate(7);
    for name in ["s.json", "s.yaml"] {
        let path = dir.join(name);
        s.save(&path).unwrap();
        let back = Scene::load(&path).unwrap();
        assert_eq!(back.spec(), s.spec(), "{name}");
        assert_eq!(back.walls(), s.walls());
        assert_eq!(back.object_parts(), s.object_parts());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_scene_files_name_the_file_and_field() {
    let good: serde_json::Value = serde_json::from_str(&Scene::generate(3).to_json()).unwrap();
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(Edit, &str)> = vec![
        (
            Box::new(|v| v["objects"][2]["kind"] = "spaceship".into()),
            "objects[2]",
        ),
        (
            Box::new(|v| v["rooms"][1]["room_type"] = "garage".into()),
            "rooms[1]",
        ),
        (
            Box::new(|v| v["objects"][0]["room"] = 200.into()),
            "objects[0].room",
        ),
        (
            Box::new(|v| v["doors"][0]["rooms"] = serde_json::json!([0, 99])),
            "doors[0].rooms[1]",
        ),
        (
            Box::new(|v| v["ceiling_height"] = (-1.0).into()),
            "ceiling_height",
        ),
        (
            Box::new(|v| {
                v.as_object_mut()
                    .unwrap()
                    .remove("rooms")
                    .map(|_| ())
                    .unwrap()
            }),
            "rooms",
        ),
        (Box::new(|v| v["format"] = 99.into()), "format"),
    ];
    for (edit, field) in cases {
        let mut v = good.clone();
        edit(&mut v);
        let err = Scene::parse(&v.to_string(), "house.json")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("house.json") && err.contains(field),
            "expected {field} in: {err}"
        );
    }
    let err = Scene::parse("{ not json", "broken.json")
        .unwrap_err()
        .to_string();
    assert!(err.contains("broken.json"), "{err}");
    let err = Scene::load("/nonexistent/scene.yaml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("/nonexistent/scene.yaml"), "{err}");
}
