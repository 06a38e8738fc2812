//! The rerun recording of a run, checked with the `rerun` CLI of the PyPI rerun-sdk of the
//! crate's version (`rrd verify` must verify one file; `rrd print` lists the entity paths).
//! Needs ZSEL_PYTHON (scripts/test.sh sets it).

use zsel_e2e::check_rrd;
use zsel_msgs::Action;
use zsel_node::viz::{Viz, VizGoal, VizImage, VizStep, VizTopDown};

#[test]
fn a_run_recording_verifies_and_lists_its_entities() {
    let dir = std::env::temp_dir().join(format!("zsel_rrd_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rrd = dir.join("run.rrd");
    let viz = Viz::save(&rrd).unwrap();
    let rgb: Vec<u8> = (0..32 * 24 * 3).map(|i| i as u8).collect();
    let mono: Vec<u8> = (0..32 * 24).map(|i| (i * 3) as u8).collect();
    viz.set_step(0, 0);
    viz.log_goal(&VizGoal::Image(VizImage::rgb8(32, 24, &rgb)))
        .unwrap();
    viz.log_goal(&VizGoal::Sketch(VizImage {
        width: 32,
        height: 24,
        encoding: "mono8",
        step: 32,
        data: &mono,
    }))
    .unwrap();
    viz.log_goal(&VizGoal::Edgemap(VizImage {
        width: 32,
        height: 24,
        encoding: "mono8",
        step: 32,
        data: &mono,
    }))
    .unwrap();
    viz.log_goal(&VizGoal::Label("potted plant")).unwrap();
    let samples: Vec<f32> = (0..8000).map(|i| (i as f32 * 0.3).sin()).collect();
    viz.log_goal(&VizGoal::Audio {
        samples: &samples,
        sample_rate: 16_000,
        channels: 1,
    })
    .unwrap();
    let mut trajectory = Vec::new();
    for step in 0..10u64 {
        viz.set_step(0, step);
        viz.log_frame(&VizImage {
            width: 32,
            height: 24,
            encoding: "bgr8",
            step: 96,
            data: &rgb,
        })
        .unwrap();
        let action = Action::ALL[(step % 4) as usize];
        viz.log_step(&VizStep {
            probabilities: [0.1, 0.5, 0.2, 0.2],
            value: step as f32 * 0.1,
            action,
        })
        .unwrap();
        trajectory.push([10.0 + step as f32, 12.0]);
        viz.log_topdown(&VizTopDown {
            map: VizImage::rgb8(32, 24, &rgb),
            trajectory: &trajectory,
            goals: &[[30.0, 5.0]],
        })
        .unwrap();
    }
    viz.log_episode_metrics(
        0,
        &[
            ("success", 1.0),
            ("spl", 0.62),
            ("soft_spl", 0.7),
            ("steps", 10.0),
        ],
    )
    .unwrap();
    viz.finish().unwrap();

    let entities = [
        "/camera",
        "/goal/image",
        "/goal/sketch",
        "/goal/edgemap",
        "/goal/label",
        "/goal/audio/waveform",
        "/goal/audio/spectrogram",
        "/policy/probs/STOP",
        "/policy/probs/MOVE_FORWARD",
        "/policy/probs/TURN_LEFT",
        "/policy/probs/TURN_RIGHT",
        "/policy/value",
        "/policy/distribution",
        "/policy/action",
        "/world/topdown/map",
        "/world/topdown/trajectory",
        "/world/topdown/goal",
        "/world/topdown/agent",
        "/episode/metrics/spl",
        "/episode/metrics/success",
        "/episode/summary",
    ];
    let (ok, out) = check_rrd(&rrd, &entities);
    assert!(ok, "{out}");
    assert!(out.contains("1 file verified"), "{out}");
    assert!(
        out.contains("entity /camera: Image:buffer Image:format"),
        "{out}"
    );
}

#[test]
fn the_check_refuses_a_file_that_is_not_an_rrd() {
    // `rerun rrd verify` exits 0 on such input ("0 files verified"); the check must not pass.
    let path = std::env::temp_dir().join(format!("zsel_not_rrd_{}.rrd", std::process::id()));
    std::fs::write(&path, b"this is not a rerun recording").unwrap();
    let (ok, out) = check_rrd(&path, &[]);
    assert!(!ok, "{out}");
}
