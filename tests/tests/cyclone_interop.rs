//! Interop with an independent DDS implementation: a Python peer on Eclipse Cyclone DDS (the
//! DDS of rmw_cyclonedds, from PyPI `cyclonedds`, tests/python/cyclone_peer.py) publishes a
//! label goal and camera frames with ROS 2 name mangling, as `ros2 topic pub` would, and reads
//! the node's NavAction. Needs ZSEL_PYTHON (scripts/test.sh sets it up; a missing venv fails).

use std::process::Command;
use std::time::Duration;
use zsel_e2e::{bin_path, fixture_model, python, scratch_dir, unique_domain, Proc};

#[test]
fn cyclone_dds_peer_sends_goal_and_frames_and_reads_actions() {
    let py = python();
    let dir = scratch_dir("cyclone");
    let model = fixture_model(&dir.join("model"), 64, 5).unwrap();
    let domain = unique_domain();
    let mut node = Proc::spawn(
        &bin_path("zsel_node"),
        &["--model", model.to_str().unwrap()],
        domain,
        &dir,
    )
    .unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/python/cyclone_peer.py");
    let out = Command::new(&py)
        .args([
            script,
            "--domain",
            &domain.to_string(),
            "--frames",
            "6",
            "--label",
            "sofa",
        ])
        .output()
        .expect("running the Cyclone DDS peer");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "cyclone peer failed\nstdout: {stdout}\nstderr: {stderr}\n{}",
        node.output()
    );
    let report: serde_json::Value =
        serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    let statuses = report["statuses"].as_array().unwrap();
    assert!(
        statuses
            .iter()
            .any(|s| s["goal_id"] == 1 && s["goal_modality"] == "label"),
        "{report}"
    );
    let actions = report["actions"].as_array().unwrap();
    assert!(!actions.is_empty(), "{report}");
    for (i, a) in actions.iter().enumerate() {
        assert_eq!(
            a["sec"],
            1001 + i as i64,
            "each action answers its frame: {a}"
        );
        assert_eq!(a["frame_id"], "camera");
        assert_eq!(a["step"], i as i64 + 1);
        assert_eq!(a["goal_modality"], "label");
        let id = a["action"].as_u64().unwrap();
        let name = ["STOP", "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT"][id as usize];
        assert_eq!(a["action_name"], name);
        let p: f64 = a["probabilities"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .sum();
        assert!((p - 1.0).abs() < 1e-4, "{a}");
    }
    assert!(
        actions.len() == 6 || actions.last().unwrap()["action"] == 0,
        "all frames answered or STOP: {report}"
    );
    assert!(node.try_status().is_none(), "node still running");
    node.stop(Duration::from_secs(5));
}
