//! Tests of the renderer on a hand-built room and on generated houses.

use super::*;
use crate::scene::{
    DoorSpec, ObjectKind, ObjectSpec, Pattern, RoomSpec, SceneSpec, CLASS_CEILING, CLASS_FLOOR,
    SCENE_FORMAT,
};
use glam::{Vec2, Vec3};
use zsel_msgs::vocab::RoomType;

/// Two 4 m x 4 m rooms side by side (x 0..4 and 4..8), a door between them, one couch.
pub(crate) fn two_rooms() -> Scene {
    let m = Material::plain([200, 200, 200]);
    let room = |id: u8, x0: f32, t: RoomType| RoomSpec {
        id,
        room_type: t,
        rect: crate::scene::Rect::new(Vec2::new(x0, 0.0), Vec2::new(x0 + 4.0, 4.0)),
        floor: Material::new(Pattern::Checker, [180, 180, 180], [90, 90, 90], 0.5),
        wall: m,
    };
    let spec = SceneSpec {
        format: SCENE_FORMAT,
        seed: 0,
        ceiling_height: 2.6,
        wall_thickness: 0.1,
        ceiling: Material::plain([240, 240, 240]),
        trim: Material::plain([100, 70, 50]),
        rooms: vec![
            room(0, 0.0, RoomType::LivingRoom),
            room(1, 4.0, RoomType::Bedroom),
        ],
        doors: vec![DoorSpec {
            rooms: [0, 1],
            a: Vec2::new(4.0, 1.5),
            b: Vec2::new(4.0, 2.5),
            height: 2.1,
        }],
        objects: vec![ObjectSpec {
            id: 1,
            kind: ObjectKind::Couch,
            room: 0,
            position: Vec2::new(0.6, 2.0),
            yaw: 0.0,
            size: Vec3::new(0.9, 2.0, 0.85),
            colour: [150, 40, 40],
            accent: [170, 50, 50],
        }],
    };
    Scene::from_spec(spec).unwrap()
}

#[test]
fn depth_to_a_wall_ahead_is_the_planar_distance() {
    let scene = two_rooms();
    let r = Renderer::new(&scene);
    let cam = Camera::new(CameraConfig::default()).unwrap();
    // Stand at (2, 3) facing -y: the wall's face is at y = 0.05.
    let f = r.render_frame(&cam, &Pose::new(2.0, 3.0, -std::f32::consts::FRAC_PI_2));
    let mid = 64 * 128 + 64;
    assert!((f.depth[mid] - 2.95).abs() < 0.01, "depth {}", f.depth[mid]);
    assert_eq!(f.semantic[mid].class, CLASS_WALL);
    assert_eq!(f.semantic[mid].room, 0);
    // Planar depth: the same wall at the image edge column is at the same depth.
    let edge = 64 * 128 + 40;
    assert!(
        (f.depth[edge] - 2.95).abs() < 0.02,
        "edge depth {}",
        f.depth[edge]
    );
    assert_eq!(f.semantic[0].class, CLASS_CEILING);
    assert_eq!(f.semantic[127 * 128 + 64].class, CLASS_FLOOR);
    // Floor depth at the bottom row is eye height / tan(angle below horizon).
    let v = (1.0 - 2.0 * 127.5 / 128.0) * 1.0f32;
    assert!((f.depth[127 * 128 + 64] - 1.25 / -v).abs() < 0.01);
}

#[test]
fn object_ahead_shows_in_semantics_with_its_category() {
    let scene = two_rooms();
    let r = Renderer::new(&scene);
    let cam = Camera::new(CameraConfig::default()).unwrap();
    let f = r.render_frame(&cam, &Pose::new(3.0, 2.0, std::f32::consts::PI));
    let frac = f.instance_fraction(1);
    assert!(frac > 0.1, "couch covers {frac}");
    let px = f.semantic.iter().find(|s| s.instance == 1).unwrap();
    assert_eq!(px.category(), Some(zsel_msgs::vocab::ObjectCategory::Couch));
    assert_eq!(px.room, 0);
    // Below the horizon the ray passes over the seat and meets the backrest (x 0.15..0.39),
    // nearer than the wall behind it (x = 0.05).
    let mid = 80 * 128 + 64;
    assert_eq!(f.semantic[mid].instance, 1);
    assert!(
        f.depth[mid] > 2.55 && f.depth[mid] < 2.65,
        "{}",
        f.depth[mid]
    );
    // Lower down the ray meets the seat's front.
    let low = 100 * 128 + 64;
    assert_eq!(f.semantic[low].instance, 1);
    assert!(f.depth[low] > 1.9 && f.depth[low] < 2.0, "{}", f.depth[low]);
}

#[test]
fn door_lets_the_view_into_the_next_room() {
    let scene = two_rooms();
    let r = Renderer::new(&scene);
    let cam = Camera::new(CameraConfig::default()).unwrap();
    let f = r.render_frame(&cam, &Pose::new(2.0, 2.0, 0.0));
    let mid = 64 * 128 + 64;
    assert!(
        f.depth[mid] > 5.5,
        "looking through the door: {}",
        f.depth[mid]
    );
    assert_eq!(f.semantic[mid].room, 1);
}

#[test]
fn same_seed_same_image_bytes_and_rgb_only_matches() {
    let cam = Camera::new(CameraConfig::default()).unwrap();
    let pose = |s: &Scene| {
        let r = s.rooms()[0].rect;
        Pose::new(r.center().x, r.center().y, 0.7)
    };
    let a = Scene::generate(11);
    let b = Scene::generate(11);
    let fa = Renderer::new(&a).render_frame(&cam, &pose(&a));
    let fb = Renderer::new(&b).render_frame(&cam, &pose(&b));
    assert_eq!(fa, fb);
    let mut rgb = vec![0u8; cam.pixels() * 3];
    Renderer::new(&a)
        .render_rgb_only(&cam, &pose(&a), &mut rgb)
        .unwrap();
    assert_eq!(rgb, fa.rgb);
    // Not a blank image: many distinct colours.
    let distinct: std::collections::HashSet<&[u8]> = fa.rgb.chunks(3).collect();
    assert!(distinct.len() > 200, "{} colours", distinct.len());
}

#[test]
fn portable_and_cpu_specific_builds_give_the_same_bytes() {
    // Generated houses (every pattern, windows, objects), at the default size and a ragged
    // one (partial column blocks, row counts not a multiple of 4).
    for (seed, (w, h)) in [(11u64, (128, 128)), (12, (97, 61)), (13, (128, 128))] {
        let scene = Scene::generate(seed);
        let r = Renderer::new(&scene);
        let cam = Camera::new(CameraConfig::with_size(w, h)).unwrap();
        for (k, room) in scene.rooms().iter().enumerate() {
            let c = room.rect.center();
            let pose = Pose::new(c.x, c.y, k as f32 * 1.3);
            let want = r.render_frame(&cam, &pose);
            let mut got = Frame::new(w, h);
            super::column::render_columns_portable(
                &r,
                &cam,
                &pose,
                &mut got.rgb,
                &mut got.depth,
                &mut got.semantic,
            );
            assert!(got == want, "seed {seed} room {k} at {w}x{h}");
        }
    }
}

#[test]
fn any_resolution_and_wrong_buffers_are_errors() {
    let scene = two_rooms();
    let r = Renderer::new(&scene);
    for (w, h) in [(64, 64), (160, 120), (33, 17)] {
        let cam = Camera::new(CameraConfig::with_size(w, h)).unwrap();
        let f = r.render_frame(&cam, &Pose::new(2.0, 2.0, 0.3));
        assert_eq!(f.rgb.len(), w * h * 3);
        assert!(f.depth.iter().all(|d| d.is_finite() && *d > 0.0));
    }
    let cam = Camera::new(CameraConfig::default()).unwrap();
    let mut small = vec![0u8; 10];
    let err = r
        .render_rgb_only(&cam, &Pose::new(2.0, 2.0, 0.0), &mut small)
        .unwrap_err();
    assert!(err.to_string().contains("rgb buffer has 10"), "{err}");
    assert!(Camera::new(CameraConfig::with_size(0, 10)).is_err());
    let mut f = Frame::new(128, 128);
    let err = r
        .render(&cam, &Pose::new(f32::NAN, 1.0, 0.0), f.as_mut())
        .unwrap_err();
    assert!(matches!(err, RenderError::Pose(_)), "{err}");
    // A pose outside the house renders (floor and ceiling only) instead of failing.
    r.render(&cam, &Pose::new(-50.0, -50.0, 0.3), f.as_mut())
        .unwrap();
}

/// FNV-1a over bytes (a fixed, dependency-free hash for the golden frames below).
fn fnv1a(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Hash of every frame's RGB bytes, depth bits and semantic bytes over poses in the rooms of
/// generated houses (random spots and headings, some inside furniture, one outside) at
/// `w`x`h`; also checks that the depth-only, semantic-only and RGB-only renders write the
/// same bytes as the full one.
fn golden_hash(seed: u64, w: usize, h: usize) -> u64 {
    let scene = Scene::generate(seed);
    let r = Renderer::new(&scene);
    let cam = Camera::new(CameraConfig::with_size(w, h)).unwrap();
    let mut rng = crate::scene::SimRng::new(seed ^ 0x5eed);
    let mut poses = Vec::new();
    for room in scene.rooms() {
        for _ in 0..6 {
            let x = rng.uniform(room.rect.min.x + 0.1, room.rect.max.x - 0.1);
            let y = rng.uniform(room.rect.min.y + 0.1, room.rect.max.y - 0.1);
            poses.push(Pose::new(x, y, rng.uniform(-3.2, 3.2)));
        }
    }
    for o in scene.objects().iter().take(6) {
        poses.push(Pose::new(
            o.position.x,
            o.position.y,
            rng.uniform(-3.2, 3.2),
        ));
    }
    poses.push(Pose::new(-2.0, -2.0, 0.8));
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let mut f = Frame::new(w, h);
    let (mut d_only, mut s_only, mut rgb_only) =
        (Frame::new(w, h), Frame::new(w, h), vec![0u8; w * h * 3]);
    for pose in &poses {
        r.render(&cam, pose, f.as_mut()).unwrap();
        hash = fnv1a(hash, &f.rgb);
        for d in &f.depth {
            hash = fnv1a(hash, &d.to_bits().to_le_bytes());
        }
        for s in &f.semantic {
            hash = fnv1a(hash, &s.to_bits().to_le_bytes());
        }
        let out = FrameMut {
            rgb: &mut d_only.rgb,
            depth: Some(&mut d_only.depth),
            semantic: None,
        };
        r.render(&cam, pose, out).unwrap();
        let out = FrameMut {
            rgb: &mut s_only.rgb,
            depth: None,
            semantic: Some(&mut s_only.semantic),
        };
        r.render(&cam, pose, out).unwrap();
        r.render_rgb_only(&cam, pose, &mut rgb_only).unwrap();
        assert!(
            d_only.rgb == f.rgb && d_only.depth == f.depth,
            "depth-only render, seed {seed} {pose:?}"
        );
        assert!(
            s_only.rgb == f.rgb && s_only.semantic == f.semantic,
            "semantic-only render, seed {seed} {pose:?}"
        );
        assert!(rgb_only == f.rgb, "rgb-only render, seed {seed} {pose:?}");
        let mut portable = Frame::new(w, h);
        super::column::render_columns_portable(
            &r,
            &cam,
            pose,
            &mut portable.rgb,
            &mut portable.depth,
            &mut portable.semantic,
        );
        assert!(portable == f, "portable build, seed {seed} {pose:?}");
    }
    hash
}

/// The renderer's exact output is part of the shipped model (its weights were trained on
/// these pixels): frames of seeded houses must hash to the values recorded from the renderer
/// the weights were trained with. A speed-up that changes one byte fails here. (Changing
/// scene generation also changes these hashes.)
#[test]
fn frames_are_bit_identical_to_the_recorded_renderer_output() {
    // Recorded at commit e40b66e (the renderer of the shipped weights).
    let want: [(u64, usize, usize, u64); 19] = [
        (7, 128, 128, 11488638735507614666),
        (7, 64, 64, 1049102801586995623),
        (7, 97, 61, 799862212966864467),
        (1000001, 128, 128, 13037449296679740090),
        (1000001, 64, 64, 14845496222773173543),
        (1000001, 97, 61, 17760210455763666149),
        (2000002, 128, 128, 1409849208170586052),
        (2000002, 64, 64, 14832252809241388667),
        (2000002, 97, 61, 6994801673519231047),
        // The benchmark's validation houses, and a wider camera.
        (1000000, 128, 128, 741987981904457875),
        (1000002, 128, 128, 2170815563027671773),
        (1000003, 128, 128, 6357511443500789691),
        (1000004, 128, 128, 279416747980977435),
        (1000005, 128, 128, 12325594279196201804),
        (1000006, 128, 128, 9575486021124042629),
        (1000007, 128, 128, 1365723391529588520),
        (5, 160, 120, 15995398476194117646),
        (17, 160, 120, 13385952796572516238),
        (2000050, 160, 120, 5878058383972320393),
    ];
    for (seed, w, h, hash) in want {
        assert_eq!(
            golden_hash(seed, w, h),
            hash,
            "frames of house {seed} at {w}x{h} changed"
        );
    }
}
