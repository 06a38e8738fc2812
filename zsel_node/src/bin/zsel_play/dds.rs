//! Replay onto DDS topics, like `ros2 bag play`: one publisher per recorded topic with its
//! recorded type and offered QoS, each message sent as its recorded CDR bytes at its recorded
//! time (scaled by the rate). Works for any type, ours or a robot's.

use std::collections::HashMap;
use std::time::Duration;

use anyhow::{anyhow, Context as _, Result};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, Publisher, QosProfile,
};
use serde::ser::{Serialize, SerializeTuple, Serializer};
use zsel_node::bag::{Durability, History, PlaybackClock, Qos, Reliability};

use crate::args::PublishOptions;

/// A recorded message (CDR with its 4-byte encapsulation header) whose payload is
/// re-serialized byte for byte: a tuple of u8 is written without length or padding, so the wire
/// bytes equal the recorded ones (CDR alignment counts from the payload start, which stays put).
#[derive(Debug)]
struct RawCdr(Vec<u8>);

impl Serialize for RawCdr {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let payload = &self.0[4..];
        let mut tuple = serializer.serialize_tuple(payload.len())?;
        for b in payload {
            tuple.serialize_element(b)?;
        }
        tuple.end()
    }
}

/// `ROS_DOMAIN_ID`, which ros2-client does not read by itself (0 when unset).
fn domain_id() -> Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) if !v.trim().is_empty() => v
            .trim()
            .parse()
            .map_err(|_| anyhow!("ROS_DOMAIN_ID={v:?} is not a domain id (0..232)")),
        _ => Ok(0),
    }
}

/// A ROS topic name (`camera/image_raw`, `/robot/goal/label`) as ros2-client's Name.
fn topic_name(topic: &str) -> Result<Name> {
    let (absolute, rel) = match topic.strip_prefix('/') {
        Some(rel) => (true, rel),
        None => (false, topic),
    };
    let (ns, base) = match rel.rsplit_once('/') {
        Some((ns, base)) => (
            if absolute {
                format!("/{ns}")
            } else {
                ns.to_string()
            },
            base,
        ),
        None => ((if absolute { "/" } else { "" }).to_string(), rel),
    };
    Name::new(&ns, base).map_err(|e| anyhow!("topic {topic:?} is not a valid ROS name: {e:?}"))
}

/// The recorded QoS as ros2-client's profile.
fn profile(qos: &Qos) -> QosProfile {
    let p = QosProfile::publisher_default();
    let p = match qos.reliability {
        Reliability::Reliable => p.reliability_reliable(ros2_client::qos::WhenFull::DEFAULT),
        Reliability::BestEffort => p.reliability_best_effort(),
    };
    let p = p.durability(match qos.durability {
        Durability::Volatile => ros2_client::qos::Durability::Volatile,
        Durability::TransientLocal => ros2_client::qos::Durability::TransientLocal,
    });
    p.history(match qos.history {
        History::KeepLast(depth) => ros2_client::qos::History::KeepLast {
            depth: depth.max(1) as usize,
        },
        History::KeepAll => ros2_client::qos::History::KeepAll,
    })
}

/// Replays the bag.
pub fn run(o: &PublishOptions) -> Result<()> {
    let input = crate::open_input(&o.bag)?;
    let context = Context::with_options(ContextOptions::new().domain_id(domain_id()?))
        .context("creating the DDS context")?;
    let mut node = context
        .new_node(
            NodeName::new("/", "zsel_play").map_err(|e| anyhow!("{e:?}"))?,
            NodeOptions::new(),
        )
        .map_err(|e| anyhow!("creating node zsel_play: {e:?}"))?;
    let mut publishers: HashMap<String, Publisher<RawCdr>> = HashMap::new();
    for t in &input.topics {
        if o.topics
            .as_ref()
            .is_some_and(|only| !only.iter().any(|n| n == &t.name))
        {
            continue;
        }
        if t.message_encoding != "cdr" {
            eprintln!(
                "skipping {}: message encoding {:?} is not cdr",
                t.name, t.message_encoding
            );
            continue;
        }
        let mut parts = t.type_name.split('/');
        let (Some(pkg), Some(_), Some(name)) = (parts.next(), parts.next(), parts.next()) else {
            eprintln!(
                "skipping {}: type {:?} is not package/msg/Name",
                t.name, t.type_name
            );
            continue;
        };
        let qos = profile(t.offered_qos.first().unwrap_or(&Qos::DEFAULT));
        let topic = node
            .create_topic(&topic_name(&t.name)?, MessageTypeName::new(pkg, name), &qos)
            .map_err(|e| anyhow!("creating topic {}: {e:?}", t.name))?;
        let publisher = node
            .create_publisher(&topic, None)
            .map_err(|e| anyhow!("publisher on {}: {e:?}", t.name))?;
        println!("publishing {} ({})", t.name, t.type_name);
        publishers.insert(t.name.clone(), publisher);
    }
    // Give subscribers time to discover the publishers before the first message.
    std::thread::sleep(Duration::from_millis(o.delay_ms));
    let mut clock = PlaybackClock::new(o.rate).map_err(|e| anyhow!(e))?;
    let mut sent = 0u64;
    for message in input.messages {
        let m = message?;
        let Some(publisher) = publishers.get(&*m.topic) else {
            continue;
        };
        if m.data.len() < 4 {
            eprintln!(
                "{}: {} bytes is too short for CDR, skipped",
                m.topic,
                m.data.len()
            );
            continue;
        }
        clock.wait_for(m.log_time_ns);
        publisher
            .publish(RawCdr(m.data))
            .map_err(|e| anyhow!("publishing on {}: {e:?}", m.topic))?;
        sent += 1;
    }
    println!("{sent} messages published at rate {}", o.rate);
    // Let reliable samples drain before the participant goes away.
    std::thread::sleep(Duration::from_millis(500));
    Ok(())
}
