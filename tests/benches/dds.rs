//! Camera → action latency over DDS: a test-side participant publishes camera frames at 10
//! and 30 Hz (128×128 and 640×480 rgb8, best effort as cameras do) to a zsel_node process and
//! times each NavAction's arrival against its frame's send time. Frames that get no action
//! (the node answers the newest frame when it falls behind) are counted as dropped. A pure
//! DDS echo (a second in-process participant answering each frame at once) separates the
//! transport's share. The model is the reference architecture at 128×128 with seeded random
//! weights (latency does not depend on the weights).
//!
//! Needs the zsel_node binary built in release (scripts/test.sh, or
//! `cargo build --release -p zsel_node --bin zsel_node`). Prints `BENCH <name> <value> <unit>`.

use anyhow::{bail, Result};
use ros2_client::{Publisher, Subscription};
use std::collections::HashMap;
use std::time::{Duration, Instant};
use zsel_e2e::{bin_path, fixture_model, recv_until, scratch_dir, unique_domain, Peer, Proc};
use zsel_msgs::builtin_interfaces::Time;
use zsel_msgs::ros::qos;
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::std_msgs::{self, Header};
use zsel_msgs::{NavAction, NavStatus};

struct Run {
    latencies_ms: Vec<f64>,
    sent: usize,
    dropped: usize,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

fn frame(w: u32, h: u32, seq: u32) -> Image {
    let data = (0..w * h * 3)
        .map(|i| ((i + seq * 31) % 251) as u8)
        .collect();
    Image::rgb8(
        Header::new(
            Time {
                sec: 1_000_000 + seq as i32,
                nanosec: 0,
            },
            "camera",
        ),
        w,
        h,
        data,
    )
}

/// Publishes `count` frames at `rate` Hz and collects the answers (until 3 s after the last).
fn run(
    frames: &Publisher<Image>,
    actions: &Subscription<NavAction>,
    regoal: &mut dyn FnMut(),
    (w, h): (u32, u32),
    rate: f64,
    count: usize,
    first_seq: u32,
) -> Run {
    let period = Duration::from_secs_f64(1.0 / rate);
    let mut sent_at: HashMap<i32, Instant> = HashMap::new();
    let mut latencies_ms = Vec::new();
    let start = Instant::now();
    let mut next = start;
    let mut k = 0;
    let mut last_answer = Instant::now();
    // Frames are built ahead so building them is not timed.
    let prepared: Vec<Image> = (0..count)
        .map(|i| frame(w, h, first_seq + i as u32))
        .collect();
    loop {
        let now = Instant::now();
        if k < count && now >= next {
            let f = prepared[k].clone();
            sent_at.insert(f.header.stamp.sec, Instant::now());
            let _ = frames.publish(f);
            k += 1;
            next += period;
        }
        while let Ok(Some((a, _))) = actions.take() {
            if let Some(t) = sent_at.get(&a.header.stamp.sec) {
                latencies_ms.push(t.elapsed().as_secs_f64() * 1e3);
                last_answer = Instant::now();
            }
            if a.action == NavAction::STOP {
                regoal(); // the node idles after STOP; a new goal keeps it acting
            }
        }
        if k >= count
            && (now.duration_since(last_answer) > Duration::from_secs(3)
                || latencies_ms.len() >= count)
        {
            break;
        }
        std::thread::sleep(Duration::from_micros(300));
    }
    latencies_ms.sort_by(|a, b| a.partial_cmp(b).unwrap());
    Run {
        dropped: count - latencies_ms.len(),
        sent: count,
        latencies_ms,
    }
}

fn report(name: &str, r: &Run) {
    println!(
        "BENCH {name}.p50 {:.2} ms",
        percentile(&r.latencies_ms, 0.5)
    );
    println!(
        "BENCH {name}.p99 {:.2} ms",
        percentile(&r.latencies_ms, 0.99)
    );
    println!("BENCH {name}.dropped {} frames", r.dropped);
    println!("BENCH {name}.sent {} frames", r.sent);
}

fn main() -> Result<()> {
    let dir = scratch_dir("bench_dds");
    let model = fixture_model(&dir.join("model"), 128, 1)?;
    let domain = unique_domain();
    let node_bin = bin_path("zsel_node");

    // 1. The transport alone: an in-process echo answers every frame with a NavAction.
    let mut bench = Peer::new(domain, "bench")?;
    let mut echo = Peer::new(domain, "echo")?;
    let echo_frames = echo.subscription::<Image>("/echo/camera", &qos::sensor_data())?;
    let echo_actions = echo.publisher::<NavAction>("/echo/action", &qos::reliable())?;
    let frames_to_echo = bench.publisher::<Image>("/echo/camera", &qos::sensor_data())?;
    let from_echo = bench.subscription::<NavAction>("/echo/action", &qos::reliable_depth(100))?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stop2 = stop.clone();
    let echo_thread = std::thread::spawn(move || {
        while !stop2.load(std::sync::atomic::Ordering::SeqCst) {
            match echo_frames.take() {
                Ok(Some((f, _))) => {
                    let _ = echo_actions.publish(NavAction {
                        header: f.header,
                        ..NavAction::default()
                    });
                }
                _ => std::thread::sleep(Duration::from_micros(200)),
            }
        }
    });
    std::thread::sleep(Duration::from_secs(2)); // discovery
    let mut no_regoal = || {};
    for (w, h, tag) in [(128, 128, "128"), (640, 480, "640x480")] {
        let r = run(
            &frames_to_echo,
            &from_echo,
            &mut no_regoal,
            (w, h),
            30.0,
            150,
            0,
        );
        report(&format!("dds.echo.{tag}.30hz"), &r);
    }
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let _ = echo_thread.join();
    drop(echo);

    // 2. Camera → zsel_node → action.
    let mut node = Proc::spawn(
        &node_bin,
        &["--model", model.to_str().unwrap()],
        domain,
        &dir,
    )?;
    let frames = bench.publisher::<Image>("camera/image_raw", &qos::sensor_data())?;
    let actions = bench.subscription::<NavAction>("action", &qos::reliable_depth(100))?;
    let status = bench.subscription::<NavStatus>("status", &qos::reliable_depth(100))?;
    let goal = bench.publisher::<std_msgs::String>("goal/label", &qos::goal())?;
    if recv_until(&status, Duration::from_secs(60), |_| true).is_none() {
        bail!("zsel_node did not come up\n{}", node.output());
    }
    goal.publish(std_msgs::String::new("chair")).ok();
    if recv_until(&status, Duration::from_secs(30), |s| s.goal_id >= 1).is_none() {
        bail!("zsel_node did not take the goal\n{}", node.output());
    }
    let mut regoal = || {
        let _ = goal.publish(std_msgs::String::new("chair"));
    };
    // Warm-up: the first steps allocate.
    run(&frames, &actions, &mut regoal, (128, 128), 5.0, 10, 500_000);
    let mut seq = 0;
    for (w, h, tag) in [(128, 128, "128"), (640, 480, "640x480")] {
        for (rate, count) in [(10.0, 100), (30.0, 150)] {
            let r = run(&frames, &actions, &mut regoal, (w, h), rate, count, seq);
            seq += count as u32 + 10;
            report(&format!("dds.cam2action.{tag}.{}hz", rate as u32), &r);
        }
    }
    node.stop(Duration::from_secs(5));
    Ok(())
}
