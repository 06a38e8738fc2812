//! Both nodes as separate processes over real DDS on loopback (a domain of their own): the
//! simulator runs episodes against the navigation node, lockstep and real time; a third
//! participant in the test listens to every frame and action on the wire.
//! The model is a seeded random one: these tests check plumbing, not navigation quality.

use std::collections::HashMap;
use std::time::{Duration, Instant};
use zsel_e2e::{bin_path, fixture_model, scratch_dir, unique_domain, Peer, Proc};
use zsel_msgs::builtin_interfaces::Time;
use zsel_msgs::ros::qos;
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::{EpisodeInfo, EpisodeResult, NavAction};

fn run_sim(mode_args: &[&str], episodes: usize, tag: &str) {
    let dir = scratch_dir(tag);
    let model = fixture_model(&dir.join("model"), 64, 7).unwrap();
    let domain = unique_domain();
    let mut peer = Peer::new(domain, "listener").unwrap();
    let frames = peer
        .subscription::<Image>("camera/image_raw", &qos::sensor_data())
        .unwrap();
    let actions = peer
        .subscription::<NavAction>("action", &qos::reliable_depth(1000))
        .unwrap();
    let results = peer
        .subscription::<EpisodeResult>("episode/result", &qos::reliable_depth(100))
        .unwrap();
    let infos = peer
        .subscription::<EpisodeInfo>("episode/info", &qos::goal())
        .unwrap();

    let _node = Proc::spawn(
        &bin_path("zsel_node"),
        &["--model", model.to_str().unwrap()],
        domain,
        &dir,
    )
    .unwrap();
    let results_file = dir.join("results.json");
    let n = episodes.to_string();
    let mut args = vec![
        "--task",
        "roomnav",
        "--split",
        "val",
        "--episodes",
        &n,
        "--max-steps",
        "60",
        "--results",
        results_file.to_str().unwrap(),
    ];
    args.extend_from_slice(mode_args);
    let mut sim = Proc::spawn(&bin_path("zsel_sim_bridge"), &args, domain, &dir).unwrap();

    // Listen while the run goes on.
    let mut frame_stamps: HashMap<Time, u32> = HashMap::new();
    let mut action_stamps: HashMap<Time, u32> = HashMap::new();
    let mut got_results = Vec::new();
    let mut got_infos = 0;
    let deadline = Instant::now() + Duration::from_secs(240);
    while sim.try_status().is_none() {
        assert!(
            Instant::now() < deadline,
            "the run did not finish\n{}",
            sim.output()
        );
        let mut idle = true;
        while let Ok(Some((f, _))) = frames.take() {
            *frame_stamps.entry(f.header.stamp).or_default() += 1;
            idle = false;
        }
        while let Ok(Some((a, _))) = actions.take() {
            *action_stamps.entry(a.header.stamp).or_default() += 1;
            idle = false;
        }
        while let Ok(Some((r, _))) = results.take() {
            got_results.push(r);
        }
        while let Ok(Some(_)) = infos.take() {
            got_infos += 1;
        }
        if idle {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    // The last messages may still be in flight when the simulator exits: drain for a while.
    let drain_until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < drain_until {
        while let Ok(Some((a, _))) = actions.take() {
            *action_stamps.entry(a.header.stamp).or_default() += 1;
        }
        while let Ok(Some((r, _))) = results.take() {
            got_results.push(r);
        }
        if got_results.len() >= episodes {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        sim.try_status().unwrap().success(),
        "simulator failed\n{}",
        sim.output()
    );

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&results_file).unwrap()).unwrap();
    let records = report["episodes"].as_array().unwrap();
    assert_eq!(records.len(), episodes, "{}", sim.output());
    let out = sim.stdout();
    assert!(
        out.contains("task") && out.contains("SPL") && out.contains("roomnav"),
        "aggregate table\n{out}"
    );
    for r in records {
        assert_eq!(r["aborted"], "", "episode aborted\n{}", sim.output());
        let steps = r["steps"].as_u64().unwrap();
        assert!(steps >= 1);
        assert_eq!(
            r["actions"].as_u64().unwrap(),
            steps,
            "every executed action is a step"
        );
    }
    assert_eq!(got_results.len(), episodes, "EpisodeResult messages");
    assert!(got_infos >= 1, "EpisodeInfo messages");
    let total_actions: u64 = records.iter().map(|r| r["actions"].as_u64().unwrap()).sum();
    // Every action on the wire answers a distinct frame, exactly once.
    assert!(
        action_stamps.values().all(|&c| c == 1),
        "an action was sent twice for one frame"
    );
    assert!(
        action_stamps.len() as u64 >= total_actions,
        "{} actions seen, {} executed",
        action_stamps.len(),
        total_actions
    );
    if mode_args.is_empty() {
        // Lockstep: every frame the simulator sent got exactly one action, and nothing was resent.
        for r in records {
            assert_eq!(r["frames"], r["actions"], "{r}");
            assert_eq!(r["resent"], 0, "{r}");
        }
        assert_eq!(action_stamps.len() as u64, total_actions);
        let answered = frame_stamps
            .keys()
            .filter(|s| action_stamps.contains_key(s))
            .count();
        assert!(
            answered as f64 >= 0.9 * frame_stamps.len() as f64,
            "frames the listener saw were answered"
        );
    }
}

#[test]
fn lockstep_episodes_complete_with_one_action_per_frame() {
    run_sim(&[], 3, "lockstep");
}

#[test]
fn realtime_episodes_complete() {
    run_sim(&["--mode", "realtime", "--rate", "20"], 2, "realtime");
}
