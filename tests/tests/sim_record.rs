//! The simulator node's `--record` and `--rerun` side channels, run against the navigation node
//! over loopback DDS: the bag holds every topic the simulator published and received with the
//! QoS it used and decodes with our reader; the .rrd is checked with the `rerun` CLI of the
//! PyPI rerun-sdk (needs ZSEL_PYTHON); SIGTERM mid-run still leaves a finished bag.

use std::path::PathBuf;
use std::time::Duration;

use zsel_e2e::{bin_path, check_rrd, fixture_model, scratch_dir, unique_domain, Proc};
use zsel_msgs::geometry_msgs::PoseStamped;
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::{std_msgs, EpisodeInfo, EpisodeResult, NavAction, NavStatus};
use zsel_node::bag::{BagReader, Durability, History, Qos, Reliability};

/// Starts the navigation node and the simulator (roomnav, label goals) with `extra` simulator
/// arguments; returns both processes and the scratch directory.
fn start(tag: &str, episodes: usize, extra: &[&str]) -> (Proc, Proc, PathBuf) {
    let dir = scratch_dir(tag);
    let model = fixture_model(&dir.join("model"), 64, 7).unwrap();
    let domain = unique_domain();
    let node = Proc::spawn(
        &bin_path("zsel_node"),
        &["--model", model.to_str().unwrap()],
        domain,
        &dir,
    )
    .unwrap();
    let n = episodes.to_string();
    let mut args = vec![
        "--task",
        "roomnav",
        "--split",
        "val",
        "--episodes",
        &n,
        "--max-steps",
        "15",
    ];
    args.extend_from_slice(extra);
    let sim = Proc::spawn(&bin_path("zsel_sim_bridge"), &args, domain, &dir).unwrap();
    (node, sim, dir)
}

#[test]
fn the_simulator_records_and_logs_what_it_published_and_received() {
    let dir = scratch_dir("sim_record_files");
    let bag = dir.join("sim.mcap");
    let rrd = dir.join("sim.rrd");
    let (b, r) = (bag.display().to_string(), rrd.display().to_string());
    let episodes = 2;
    let (_node, mut sim, _) = start("sim_record", episodes, &["--record", &b, "--rerun", &r]);
    let status = sim
        .wait(Duration::from_secs(240))
        .unwrap_or_else(|e| panic!("{e}\n{}", sim.output()));
    assert!(status.success(), "simulator failed\n{}", sim.output());

    let reader = BagReader::open(&bag).unwrap_or_else(|e| panic!("{e}\n{}", sim.output()));
    let topic = |t: &str| {
        reader
            .topic(t)
            .unwrap_or_else(|| panic!("topic {t} missing from the bag\n{}", sim.output()))
    };
    let result_qos = Qos {
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
        history: History::KeepLast(100),
    };
    for (name, qos) in [
        ("/camera/image_raw", Qos::SENSOR_DATA),
        ("/pose", Qos::DEFAULT),
        ("/goal/label", Qos::LATCHED),
        ("/episode/info", Qos::LATCHED),
        ("/episode/result", result_qos),
        ("/action", Qos::DEFAULT),
        ("/status", Qos::DEFAULT),
    ] {
        let t = topic(name);
        assert!(t.message_count > 0, "{name}: no messages");
        assert_eq!(t.offered_qos, vec![qos], "{name}: offered QoS");
    }
    assert_eq!(topic("/goal/label").message_count, episodes as u64);
    assert_eq!(topic("/episode/info").message_count, episodes as u64);
    assert_eq!(topic("/episode/result").message_count, episodes as u64);

    let (mut frames, mut actions, mut poses, mut results) = (0u64, 0u64, 0u64, Vec::new());
    for m in reader.messages().unwrap() {
        let m = m.unwrap();
        match &*m.topic {
            "/camera/image_raw" => {
                let img: Image = m.decode().unwrap();
                assert_eq!(img.data.len(), (img.step * img.height) as usize);
                frames += 1;
            }
            "/pose" => {
                let _: PoseStamped = m.decode().unwrap();
                poses += 1;
            }
            "/goal/label" => {
                let label: std_msgs::String = m.decode().unwrap();
                assert!(!label.data.is_empty(), "empty label goal");
            }
            "/episode/info" => {
                let _: EpisodeInfo = m.decode().unwrap();
            }
            "/episode/result" => results.push(m.decode::<EpisodeResult>().unwrap()),
            "/action" => {
                let _: NavAction = m.decode().unwrap();
                actions += 1;
            }
            "/status" => {
                let _: NavStatus = m.decode().unwrap();
            }
            other => panic!("unexpected topic {other} in the bag"),
        }
    }
    // Lockstep: each executed action moved the agent and was answered with a pose.
    let steps: u64 = results.iter().map(|r| r.steps as u64).sum();
    assert!(steps >= episodes as u64, "{results:?}");
    assert_eq!(poses, steps, "one pose per executed action");
    assert!(
        actions >= steps && frames >= steps,
        "{frames} frames, {actions} actions"
    );
    let indices: Vec<u32> = results.iter().map(|r| r.index).collect();
    assert_eq!(indices, vec![0, 1]);

    let (ok, out) = check_rrd(
        &rrd,
        &[
            "/camera",
            "/goal/label",
            "/world/topdown/map",
            "/world/topdown/trajectory",
            "/world/topdown/goal",
            "/world/topdown/agent",
            "/episode/metrics/success",
            "/episode/metrics/spl",
            "/episode/metrics/soft_spl",
            "/episode/metrics/distance_to_goal",
            "/episode/summary",
        ],
    );
    assert!(ok, "{out}");
    assert!(out.contains("1 file verified"), "{out}");
    assert!(
        out.contains("entity /world/topdown/map: Image:buffer Image:format"),
        "{out}"
    );
}

#[test]
fn sigterm_mid_run_leaves_a_finished_bag() {
    let dir = scratch_dir("sim_record_sigterm_files");
    let bag = dir.join("sim.mcap");
    let b = bag.display().to_string();
    let (_node, mut sim, _) = start("sim_record_sigterm", 200, &["--record", &b]);
    // Wait until the run is under way (the first episode's line is printed when it ends).
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    while !sim.stdout().contains("episode 1/") {
        assert!(
            sim.try_status().is_none(),
            "simulator exited\n{}",
            sim.output()
        );
        assert!(
            std::time::Instant::now() < deadline,
            "no episode finished\n{}",
            sim.output()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let status = sim
        .stop(Duration::from_secs(10))
        .expect("the simulator exits on SIGTERM");
    assert_eq!(status.code(), Some(130), "{}", sim.output());
    // Our reader refuses an unfinished bag: opening it proves the footer and summary are there.
    let reader = BagReader::open(&bag).unwrap_or_else(|e| panic!("{e}\n{}", sim.output()));
    let results = reader
        .topic("/episode/result")
        .map_or(0, |t| t.message_count);
    assert!(results >= 1, "{}", sim.output());
    assert!(
        reader
            .topic("/camera/image_raw")
            .map_or(0, |t| t.message_count)
            > 0
    );
    let decoded: Vec<EpisodeResult> = reader
        .messages()
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| &*m.topic == "/episode/result")
        .map(|m| m.decode::<EpisodeResult>().unwrap())
        .collect();
    assert_eq!(decoded.len() as u64, results);
}
