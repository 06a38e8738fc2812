//! The navigation node on DDS, top to bottom: context (ROS_DOMAIN_ID) → node with declared
//! parameters → topics with ROS 2 QoS → one loop over the message streams and a timer →
//! clean shutdown on Ctrl-C/SIGTERM. All behaviour is in [`Navigator`].

use super::config::{declarations, names, selection, NavConfig};
use super::navigator::{GoalMsg, Navigator, Output};
use super::taps::{GoalView, Taps};
use crate::agent::Agent;
use crate::bag::{Qos, Shutdown};
use anyhow::{anyhow, bail, Context as _, Result};
use futures::{pin_mut, select, FutureExt, StreamExt};
use ros2_client::{NodeName, NodeOptions, Publisher};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use zsel_msgs::geometry_msgs::Twist;
use zsel_msgs::ros::{self as zros, qos, Params, Remap, TopicNames};
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::std_msgs;
use zsel_msgs::{AudioClip, GoalModality, NavAction, NavStatus, RosMessage};

/// Topic names, relative so a namespace or remap places them.
pub mod topics {
    /// Camera frames in (sensor_msgs/Image).
    pub const CAMERA: &str = "camera/image_raw";
    /// Image goal in.
    pub const GOAL_IMAGE: &str = "goal/image";
    /// Sketch goal in.
    pub const GOAL_SKETCH: &str = "goal/sketch";
    /// Edgemap goal in.
    pub const GOAL_EDGEMAP: &str = "goal/edgemap";
    /// Label goal in (std_msgs/String).
    pub const GOAL_LABEL: &str = "goal/label";
    /// Audio goal in (zsel_msgs/AudioClip).
    pub const GOAL_AUDIO: &str = "goal/audio";
    /// Actions out (zsel_msgs/NavAction).
    pub const ACTION: &str = "action";
    /// Status out (zsel_msgs/NavStatus).
    pub const STATUS: &str = "status";
    /// Base velocity out (geometry_msgs/Twist), with `cmd_vel.enabled`.
    pub const CMD_VEL: &str = "cmd_vel";
}

/// Everything the node is started with.
#[derive(Clone, Debug)]
pub struct NodeSetup {
    /// Node name (default `zsel_node`).
    pub name: String,
    /// Namespace (default `/`).
    pub namespace: String,
    /// Topic remaps.
    pub remaps: Vec<Remap>,
    /// Checked parameters.
    pub params: Params,
    /// `--record FILE.mcap`.
    pub record: Option<PathBuf>,
    /// `--rerun FILE.rrd | connect | URL`.
    pub rerun: Option<String>,
}

impl NodeSetup {
    /// Defaults: `/zsel_node` with every parameter at its default.
    pub fn new() -> NodeSetup {
        NodeSetup {
            name: "zsel_node".into(),
            namespace: "/".into(),
            remaps: Vec::new(),
            params: Params::new(declarations()),
            record: None,
            rerun: None,
        }
    }

    /// `/namespace/name`.
    pub fn fully_qualified_name(&self) -> String {
        format!("{}/{}", self.namespace.trim_end_matches('/'), self.name)
    }
}

impl Default for NodeSetup {
    fn default() -> Self {
        NodeSetup::new()
    }
}

/// Loads the model the parameters name; a missing directory says where weights come from.
pub fn load_agent(config: &NavConfig) -> Result<Agent> {
    let dir = &config.model_dir;
    if !dir.is_dir() {
        bail!(
            "model directory {} does not exist: the shipped weights live in models/zsel-default; \
             pass --model DIR (or the model_dir parameter) to use others",
            dir.display()
        );
    }
    zsel_kernels::set_inference_precision(config.precision);
    Agent::load(dir, config.kernels)
}

struct Outputs<'a> {
    action: Publisher<NavAction>,
    status: Publisher<NavStatus>,
    cmd_vel: Option<Publisher<Twist>>,
    names: &'a TopicNames,
}

impl Outputs<'_> {
    fn send(&self, out: Output, taps: &mut Taps) {
        if let Some(a) = out.action {
            taps.record(&self.names.absolute(topics::ACTION), &a, &Qos::DEFAULT);
            publish(&self.action, a, topics::ACTION);
        }
        if let (Some(t), Some(p)) = (out.cmd_vel, &self.cmd_vel) {
            taps.record(&self.names.absolute(topics::CMD_VEL), &t, &Qos::DEFAULT);
            publish(p, t, topics::CMD_VEL);
        }
        if let Some(s) = out.status {
            taps.record(&self.names.absolute(topics::STATUS), &s, &Qos::DEFAULT);
            publish(&self.status, s, topics::STATUS);
        }
    }
}

fn publish<M: RosMessage>(p: &Publisher<M>, msg: M, topic: &str) {
    if let Err(e) = p.publish(msg) {
        eprintln!("zsel_node: publishing on {topic} failed: {e}");
    }
}

/// Runs the navigation node until Ctrl-C/SIGTERM.
pub fn run(setup: NodeSetup) -> Result<()> {
    let config = NavConfig::from_params(&setup.params)?;
    let agent = load_agent(&config)?;
    eprintln!(
        "zsel_node: model {} ({}x{} frames, goal modalities: {})",
        config.model_dir.display(),
        agent.resolution(),
        agent.resolution(),
        agent
            .modalities()
            .iter()
            .map(|m| m.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let shutdown = Shutdown::install().map_err(|e| anyhow!(e))?;
    let mut taps = Taps::open(setup.record.as_deref(), setup.rerun.as_deref(), &shutdown)?;

    let domain = zros::domain_id_from_env()?;
    let context = zros::context_for_domain(domain)?;
    let node_name = NodeName::new(&setup.namespace, &setup.name).map_err(|e| {
        anyhow!(
            "bad node name {:?} in namespace {:?}: {e:?}",
            setup.name,
            setup.namespace
        )
    })?;
    let mut options = NodeOptions::new()
        .enable_rosout(true)
        .parameter_validator(setup.params.validator());
    for (name, value) in setup.params.to_ros() {
        options = options.declare_parameter(&name, value);
    }
    let mut node = context
        .new_node(node_name, options)
        .map_err(|e| anyhow!("creating the ROS 2 node: {e:?}"))?;
    let names = TopicNames::new(setup.namespace.clone(), setup.remaps.clone());

    let outputs = Outputs {
        action: zros::publisher(&mut node, &names, topics::ACTION, &qos::reliable())?,
        status: zros::publisher(&mut node, &names, topics::STATUS, &qos::reliable())?,
        cmd_vel: match config.cmd_vel {
            Some(_) => Some(zros::publisher(
                &mut node,
                &names,
                topics::CMD_VEL,
                &qos::reliable(),
            )?),
            None => None,
        },
        names: &names,
    };
    let camera =
        zros::subscription::<Image>(&mut node, &names, topics::CAMERA, &qos::sensor_data())?;
    let goal_image =
        zros::subscription::<Image>(&mut node, &names, topics::GOAL_IMAGE, &qos::goal())?;
    let goal_sketch =
        zros::subscription::<Image>(&mut node, &names, topics::GOAL_SKETCH, &qos::goal())?;
    let goal_edgemap =
        zros::subscription::<Image>(&mut node, &names, topics::GOAL_EDGEMAP, &qos::goal())?;
    let goal_label = zros::subscription::<std_msgs::String>(
        &mut node,
        &names,
        topics::GOAL_LABEL,
        &qos::goal(),
    )?;
    let goal_audio =
        zros::subscription::<AudioClip>(&mut node, &names, topics::GOAL_AUDIO, &qos::goal())?;

    let spinner = node
        .spinner()
        .map_err(|e| anyhow!("starting the ROS 2 spinner: {e:?}"))?;
    let spin_thread = std::thread::Builder::new()
        .name("ros2-spinner".into())
        .spawn(move || {
            if let Err(e) = smol::block_on(spinner.spin()) {
                eprintln!("zsel_node: spinner stopped: {e:?}");
            }
        })
        .context("starting the spinner thread")?;
    eprintln!(
        "zsel_node: {} on ROS_DOMAIN_ID {domain}: {} → {}",
        node.fully_qualified_name(),
        [
            topics::CAMERA,
            topics::GOAL_IMAGE,
            topics::GOAL_LABEL,
            topics::GOAL_SKETCH,
            topics::GOAL_AUDIO,
            topics::GOAL_EDGEMAP
        ]
        .map(|t| names.resolve(t))
        .join(", "),
        [topics::ACTION, topics::STATUS]
            .map(|t| names.resolve(t))
            .join(", "),
    );

    let mut nav = Navigator::new(agent, config.clone(), Instant::now());
    let seed = setup.params.integer(names::SAMPLE_SEED) as u64;
    outputs.send(nav.on_tick(Instant::now()), &mut taps);

    let camera_s = camera.async_stream().fuse();
    let image_s = goal_image.async_stream().fuse();
    let sketch_s = goal_sketch.async_stream().fuse();
    let edgemap_s = goal_edgemap.async_stream().fuse();
    let label_s = goal_label.async_stream().fuse();
    let audio_s = goal_audio.async_stream().fuse();
    pin_mut!(camera_s, image_s, sketch_s, edgemap_s, label_s, audio_s);
    let tick_period = Duration::from_millis(50);

    smol::block_on(async {
        loop {
            if shutdown.requested() {
                break;
            }
            let tick = FutureExt::fuse(smol::Timer::after(tick_period));
            pin_mut!(tick);
            let now = || Instant::now();
            select! {
                m = camera_s.next() => if let Some(Ok((mut frame, _))) = m {
                    // Real-time cameras outrun a slow agent: answer the newest frame queued.
                    while let Ok(Some((newer, _))) = camera.take() {
                        frame = newer;
                    }
                    taps.record(&names.absolute(topics::CAMERA), &frame, &Qos::SENSOR_DATA);
                    let out = nav.on_frame(&frame, now());
                    if let Some(a) = &out.action {
                        taps.step(&frame, a);
                    }
                    outputs.send(out, &mut taps);
                },
                m = image_s.next() => if let Some(Ok((g, _))) = m {
                    handle_goal(&mut nav, &mut taps, &outputs, topics::GOAL_IMAGE, GoalMsg::Image(GoalModality::Image, &g), GoalView::Image(GoalModality::Image, &g), &g);
                },
                m = sketch_s.next() => if let Some(Ok((g, _))) = m {
                    handle_goal(&mut nav, &mut taps, &outputs, topics::GOAL_SKETCH, GoalMsg::Image(GoalModality::Sketch, &g), GoalView::Image(GoalModality::Sketch, &g), &g);
                },
                m = edgemap_s.next() => if let Some(Ok((g, _))) = m {
                    handle_goal(&mut nav, &mut taps, &outputs, topics::GOAL_EDGEMAP, GoalMsg::Image(GoalModality::Edgemap, &g), GoalView::Image(GoalModality::Edgemap, &g), &g);
                },
                m = label_s.next() => if let Some(Ok((g, _))) = m {
                    handle_goal(&mut nav, &mut taps, &outputs, topics::GOAL_LABEL, GoalMsg::Label(&g.data), GoalView::Label(&g.data), &g);
                },
                m = audio_s.next() => if let Some(Ok((g, _))) = m {
                    handle_goal(&mut nav, &mut taps, &outputs, topics::GOAL_AUDIO, GoalMsg::Audio(&g), GoalView::Audio(&g), &g);
                },
                _ = tick => {
                    // Run-time parameters (`ros2 param set`).
                    let enabled = setup.params.current(names::ENABLED, node.get_parameter(names::ENABLED));
                    if let zros::ParamValue::Bool(e) = enabled {
                        outputs.send(nav.set_enabled(e, now()), &mut taps);
                    }
                    if let zros::ParamValue::String(s) = setup.params.current(names::ACTION_SELECTION, node.get_parameter(names::ACTION_SELECTION)) {
                        nav.set_selection(selection(&s, seed));
                    }
                    outputs.send(nav.on_tick(now()), &mut taps);
                },
            }
        }
    });
    eprintln!("zsel_node: shutting down after {} goals", nav.goal_id());
    if let Some(p) = &outputs.cmd_vel {
        publish(p, Twist::default(), topics::CMD_VEL);
    }
    taps.finish();
    drop(outputs);
    drop(node);
    let _ = spin_thread.join();
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn handle_goal<M: RosMessage>(
    nav: &mut Navigator,
    taps: &mut Taps,
    outputs: &Outputs,
    topic: &str,
    goal: GoalMsg,
    view: GoalView,
    msg: &M,
) {
    taps.record(&outputs.names.absolute(topic), msg, &Qos::LATCHED);
    let before = nav.goal_id();
    let out = nav.on_goal(goal, Instant::now());
    if nav.goal_id() != before {
        taps.goal(view);
    }
    if let Some(s) = &out.status {
        eprintln!("zsel_node: {}", s.message);
    }
    outputs.send(out, taps);
}
