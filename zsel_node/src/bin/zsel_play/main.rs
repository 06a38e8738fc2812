//! zsel_play: look into a bag, repair a cut one, replay it onto DDS topics like
//! `ros2 bag play`, or run it offline through the agent, writing and printing its actions.
//!
//! ```text
//! zsel_play info   BAG                         topics, types, counts, QoS, duration
//! zsel_play repair BAG OUT                     recover a cut bag's complete messages into OUT
//! zsel_play agent  BAG (--model DIR | --init-seed N) [--out ACTIONS.mcap] [--rerun TARGET]
//!                  [--camera-topic T] [--sample SEED] [--resolution R] [--with-inputs]
//!                  [--goal-label TEXT | --goal-image FILE.png]
//! zsel_play publish BAG [--rate R] [--delay-ms MS] [--topics a,b]   (feature "ros")
//! ```
//! A bag without footer (its recorder was killed) is read through recovery with a warning.

mod args;
#[cfg(feature = "ros")]
mod dds;
mod offline;

use std::process::ExitCode;

use zsel_node::bag::{BagError, BagMessage, BagReader, BagWriter, Qos, TopicInfo};

fn main() -> ExitCode {
    zsel_kernels::prefer_rayon_threads();
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("zsel_play: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(argv: &[String]) -> anyhow::Result<()> {
    let command = args::Command::parse(argv)?;
    match command {
        args::Command::Help => {
            print!("{}", args::USAGE);
            Ok(())
        }
        args::Command::Info { bag } => info(&bag),
        args::Command::Repair { bag, out } => repair(&bag, &out),
        args::Command::Agent(options) => offline::run(&options),
        #[cfg(feature = "ros")]
        args::Command::Publish(options) => dds::run(&options),
        #[cfg(not(feature = "ros"))]
        args::Command::Publish(_) => {
            anyhow::bail!(
                "`publish` needs DDS: build zsel_node with the \"ros\" feature (on by default)"
            )
        }
    }
}

/// A bag's topics and messages: streamed from a finished bag, or recovered from a cut one.
pub(crate) struct Input {
    pub topics: Vec<TopicInfo>,
    pub messages: Box<dyn Iterator<Item = Result<BagMessage, BagError>>>,
}

/// Opens `path`, falling back to recovery (with a warning) when it has no footer.
pub(crate) fn open_input(path: &str) -> anyhow::Result<Input> {
    match BagReader::open(path) {
        Ok(reader) => {
            let messages = Box::new(reader.messages()?);
            Ok(Input {
                topics: reader.topics().to_vec(),
                messages,
            })
        }
        Err(e @ BagError::Unfinished { .. }) => {
            eprintln!("warning: {e}");
            let recovered = BagReader::recover(path)?;
            eprintln!(
                "warning: {path}: recovered {} complete messages from {} of {} bytes{}",
                recovered.messages.len(),
                recovered.complete_bytes,
                recovered.file_size,
                recovered
                    .stop_reason
                    .as_deref()
                    .map(|r| format!(" ({r})"))
                    .unwrap_or_default()
            );
            Ok(Input {
                topics: recovered.topics,
                messages: Box::new(recovered.messages.into_iter().map(Ok)),
            })
        }
        Err(e) => Err(e.into()),
    }
}

fn info(path: &str) -> anyhow::Result<()> {
    let (topics, count, range) = match BagReader::open(path) {
        Ok(reader) => (
            reader.topics().to_vec(),
            reader.message_count(),
            reader.time_range(),
        ),
        Err(e @ BagError::Unfinished { .. }) => {
            println!("{e}");
            let recovered = BagReader::recover(path)?;
            let range = recovered
                .messages
                .iter()
                .map(|m| m.log_time_ns)
                .fold(None, |r: Option<(u64, u64)>, t| {
                    Some(r.map_or((t, t), |(a, b)| (a.min(t), b.max(t))))
                });
            println!(
                "recoverable: {} complete messages",
                recovered.messages.len()
            );
            (recovered.topics, recovered.messages.len() as u64, range)
        }
        Err(e) => return Err(e.into()),
    };
    println!("bag:      {path}");
    println!("messages: {count}");
    if let Some((start, end)) = range {
        println!(
            "duration: {:.3} s (start {}.{:09} s since epoch)",
            (end - start) as f64 * 1e-9,
            start / 1_000_000_000,
            start % 1_000_000_000
        );
    }
    for t in &topics {
        let qos = t
            .offered_qos
            .first()
            .map(describe_qos)
            .unwrap_or_else(|| "no QoS recorded".into());
        println!(
            "topic:    {} | {} | {} messages | {} | {qos}",
            t.name, t.type_name, t.message_count, t.message_encoding
        );
    }
    Ok(())
}

fn describe_qos(q: &Qos) -> String {
    format!("{:?} {:?} {:?}", q.reliability, q.durability, q.history)
}

fn repair(path: &str, out: &str) -> anyhow::Result<()> {
    let recovered = BagReader::recover(path)?;
    let mut writer = BagWriter::create(out)?;
    for m in &recovered.messages {
        let topic = recovered
            .topics
            .iter()
            .find(|t| *t.name == *m.topic)
            .expect("recovered topics cover messages");
        let qos = topic.offered_qos.first().copied().unwrap_or(Qos::DEFAULT);
        writer.write_cdr(
            &m.topic,
            &m.type_name,
            &topic.definition,
            &m.data,
            m.log_time_ns,
            m.publish_time_ns,
            &qos,
        )?;
    }
    let summary = writer.finish()?;
    println!(
        "{out}: {} messages recovered from {path} ({} of {} bytes complete{})",
        summary.message_count,
        recovered.complete_bytes,
        recovered.file_size,
        if recovered.finished {
            ", the bag was finished"
        } else {
            ""
        }
    );
    Ok(())
}
