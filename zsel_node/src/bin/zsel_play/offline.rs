//! Offline playback through the agent (no DDS): goals from the bag's goal topics start
//! episodes, each camera frame gives one action; actions are printed and written as
//! NavAction into a new bag (and optionally shown in rerun). How a user checks a policy on
//! recorded robot data.

use anyhow::{Context, Result};
use candle_core::Device;
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::std_msgs::String as RosString;
use zsel_msgs::{Action, AudioClip, GoalModality, NavAction};
use zsel_node::agent::{ActionSelection, Agent};
use zsel_node::bag::{BagMessage, BagWriter, Qos};
use zsel_node::frame::{Frame, PixelEncoding};
use zsel_node::goal::{AudioClip as GoalAudio, Goal};
use zsel_node::model_files::{Manifest, Model};
use zsel_node::nn::Kernels;

use crate::args::AgentOptions;

/// The goal modality a topic carries (`.../goal/<modality>`), if it is a goal topic.
fn goal_modality(topic: &str) -> Option<GoalModality> {
    let name = topic.rsplit_once("goal/").map(|(_, m)| m)?;
    GoalModality::ALL.into_iter().find(|m| m.name() == name)
}

/// Whether `topic` is the camera topic (`camera/image_raw` also matches `/ns/camera/image_raw`).
fn is_camera(topic: &str, camera: &str) -> bool {
    let camera = camera.trim_start_matches('/');
    topic.trim_start_matches('/') == camera || topic.ends_with(&format!("/{camera}"))
}

/// A goal message as decoded from the bag (images kept whole so frames can borrow them).
enum GoalMessage {
    Label(String),
    Audio(GoalAudio),
    Picture(GoalModality, Image),
}

/// Decodes a goal-topic message.
fn decode_goal(m: &BagMessage, modality: GoalModality) -> Result<GoalMessage> {
    Ok(match modality {
        GoalModality::Label => GoalMessage::Label(m.decode::<RosString>()?.data),
        GoalModality::Audio => {
            let clip: AudioClip = m.decode()?;
            let c = clip.channels.max(1) as usize;
            if !clip.samples.len().is_multiple_of(c) {
                anyhow::bail!(
                    "{} samples do not split into {} channels",
                    clip.samples.len(),
                    clip.channels
                );
            }
            let samples = clip
                .samples
                .chunks(c)
                .map(|f| f.iter().sum::<f32>() / c as f32)
                .collect();
            GoalMessage::Audio(GoalAudio {
                samples,
                sample_rate: clip.sample_rate,
            })
        }
        _ => GoalMessage::Picture(modality, m.decode::<Image>()?),
    })
}

impl GoalMessage {
    /// The agent's goal, borrowing the message's pixels.
    fn goal(&self) -> Result<Goal<'_>> {
        Ok(match self {
            GoalMessage::Label(label) => Goal::Label(label.clone()),
            GoalMessage::Audio(clip) => Goal::Audio(clip.clone()),
            GoalMessage::Picture(modality, img) => {
                let frame =
                    Frame::from_ros(img.width, img.height, img.step, &img.encoding, &img.data)?;
                match modality {
                    GoalModality::Image => Goal::Image(frame),
                    GoalModality::Sketch => Goal::Sketch(frame),
                    _ => Goal::Edgemap(frame),
                }
            }
        })
    }

    /// Shows the goal in rerun.
    #[cfg(feature = "rerun")]
    fn show(&self, viz: &zsel_node::viz::Viz) -> Result<()> {
        use zsel_node::viz::{VizGoal, VizImage};
        let shown = match self {
            GoalMessage::Label(label) => VizGoal::Label(label),
            GoalMessage::Audio(clip) => VizGoal::Audio {
                samples: &clip.samples,
                sample_rate: clip.sample_rate,
                channels: 1,
            },
            GoalMessage::Picture(GoalModality::Image, img) => VizGoal::Image(VizImage::from(img)),
            GoalMessage::Picture(GoalModality::Sketch, img) => VizGoal::Sketch(VizImage::from(img)),
            GoalMessage::Picture(_, img) => VizGoal::Edgemap(VizImage::from(img)),
        };
        viz.log_goal(&shown)?;
        Ok(())
    }
}

/// Runs the bag through the agent.
pub fn run(o: &AgentOptions) -> Result<()> {
    let mut agent = match (&o.model, o.init_seed) {
        (Some(dir), _) => Agent::load(std::path::Path::new(dir), Kernels::default())?,
        (None, Some(seed)) => {
            eprintln!("warning: --init-seed {seed}: untrained weights (checks the pipeline, not a policy)");
            let model = Model::init(
                Manifest::reference(o.resolution),
                seed,
                Kernels::default(),
                &Device::Cpu,
            )?;
            Agent::from_model(model)?
        }
        (None, None) => unreachable!("args checks one is given"),
    };
    agent.set_selection(match o.sample_seed {
        Some(seed) => ActionSelection::Sample { seed },
        None => ActionSelection::Greedy,
    });
    let input = crate::open_input(&o.bag)?;
    let mut out = match &o.out {
        Some(path) => Some(BagWriter::create(path).with_context(|| format!("creating {path}"))?),
        None => None,
    };
    #[cfg(feature = "rerun")]
    let viz = o
        .rerun
        .as_deref()
        .map(zsel_node::viz::Viz::from_arg)
        .transpose()?;
    #[cfg(not(feature = "rerun"))]
    if o.rerun.is_some() {
        anyhow::bail!("--rerun needs the \"rerun\" feature of zsel_node (on by default)");
    }

    let (mut episode, mut total_steps, mut active) = (0u64, 0u64, None::<GoalModality>);
    let mut start_time = None;
    // A goal from the command line starts the first episode before any frame.
    if let Some(label) = &o.goal_label {
        agent
            .reset(&Goal::Label(label.clone()))
            .with_context(|| format!("--goal-label {label:?}"))?;
        (active, episode) = (Some(GoalModality::Label), 1);
        println!("goal label {label:?} from the command line (episode 1)");
    }
    if let Some(path) = &o.goal_image {
        let img = image::open(path)
            .with_context(|| format!("--goal-image {path}"))?
            .to_rgb8();
        let (w, h) = img.dimensions();
        let frame = Frame::packed(w, h, PixelEncoding::Rgb8, img.into_raw())?;
        agent
            .reset(&Goal::Image(frame))
            .with_context(|| format!("--goal-image {path}"))?;
        (active, episode) = (Some(GoalModality::Image), 1);
        println!("goal image {path} ({w}x{h}) from the command line (episode 1)");
    }
    for message in input.messages {
        let m = message?;
        let t0 = *start_time.get_or_insert(m.log_time_ns);
        let t = (m.log_time_ns.saturating_sub(t0)) as f64 * 1e-9;
        if o.with_inputs {
            if let (Some(out), Some(topic)) = (
                out.as_mut(),
                input.topics.iter().find(|tp| *tp.name == *m.topic),
            ) {
                let qos = topic.offered_qos.first().copied().unwrap_or(Qos::DEFAULT);
                out.write_cdr(
                    &m.topic,
                    &m.type_name,
                    &topic.definition,
                    &m.data,
                    m.log_time_ns,
                    m.publish_time_ns,
                    &qos,
                )?;
            }
        }
        if let Some(modality) = goal_modality(&m.topic) {
            let reset = decode_goal(&m, modality).and_then(|msg| {
                agent.reset(&msg.goal()?)?;
                #[cfg(feature = "rerun")]
                if let Some(viz) = &viz {
                    viz.set_step(episode, total_steps);
                    msg.show(viz)?;
                }
                Ok(())
            });
            match reset {
                Ok(()) => {
                    active = Some(modality);
                    episode += 1;
                    println!(
                        "t={t:9.3}s goal {} on {} (episode {episode})",
                        modality.name(),
                        m.topic
                    );
                }
                Err(e) => eprintln!("t={t:9.3}s {}: goal rejected: {e:#}", m.topic),
            }
            continue;
        }
        if !is_camera(&m.topic, &o.camera_topic) {
            continue;
        }
        let Some(modality) = active else { continue };
        let image: Image = match m.decode() {
            Ok(img) => img,
            Err(e) => {
                eprintln!("t={t:9.3}s {}: {e}", m.topic);
                continue;
            }
        };
        let step = Frame::from_ros(
            image.width,
            image.height,
            image.step,
            &image.encoding,
            &image.data,
        )
        .and_then(|frame| agent.step(&frame));
        let step = match step {
            Ok(s) => s,
            Err(e) => {
                eprintln!("t={t:9.3}s {}: frame rejected: {e:#}", m.topic);
                continue;
            }
        };
        total_steps += 1;
        let steps = agent.episode_steps() as u32;
        let nav = NavAction::new(
            image.header.clone(),
            step.action,
            step.probabilities,
            step.value,
            steps,
            modality,
        );
        let p = step.probabilities;
        println!(
            "t={t:9.3}s step {steps:4} {:<12} p=[{:.3} {:.3} {:.3} {:.3}] v={:.3}",
            step.action.name(),
            p[0],
            p[1],
            p[2],
            p[3],
            step.value
        );
        if let Some(out) = out.as_mut() {
            let topic = match m.topic.rsplit_once("camera/") {
                Some((ns, _)) => format!("{ns}action"),
                None => "action".to_string(),
            };
            out.write(&topic, &nav, m.log_time_ns, &Qos::DEFAULT)?;
        }
        #[cfg(feature = "rerun")]
        if let Some(viz) = &viz {
            use zsel_node::viz::{VizImage, VizStep};
            viz.set_step(episode, total_steps);
            if let Err(e) = viz.log_frame(&VizImage::from(&image)) {
                eprintln!("rerun: {e}");
            }
            viz.log_step(&VizStep {
                probabilities: step.probabilities,
                value: step.value,
                action: step.action,
            })?;
        }
        if step.action == Action::Stop {
            println!("t={t:9.3}s STOP after {steps} steps: idle until the next goal");
            active = None;
        }
    }
    if let Some(out) = out {
        let summary = out.finish()?;
        println!(
            "{}: {} NavAction messages ({} messages in all)",
            summary.path.display(),
            total_steps,
            summary.message_count
        );
    }
    #[cfg(feature = "rerun")]
    if let Some(viz) = viz {
        viz.finish()?;
    }
    println!("{total_steps} actions over {episode} goals");
    Ok(())
}
