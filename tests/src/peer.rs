//! A ros2-client node inside the test process (its own DDS participant on the test's domain),
//! playing the robot or the user: it publishes frames and goals and reads actions and status.

use anyhow::{anyhow, Result};
use ros2_client::{Context, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription};
use std::time::{Duration, Instant};
use zsel_msgs::ros::{self as zros, TopicNames};
use zsel_msgs::RosMessage;

/// A test-side ROS 2 node with its spinner running.
pub struct Peer {
    /// The node (for parameter clients and graph queries).
    pub node: Node,
    /// The context, kept alive with the node.
    pub context: Context,
    names: TopicNames,
    spin: Option<std::thread::JoinHandle<()>>,
}

impl Peer {
    /// A peer called `name` in the root namespace of `domain`.
    pub fn new(domain: u16, name: &str) -> Result<Peer> {
        let context = zros::context_for_domain(domain)?;
        let mut node = context
            .new_node(
                NodeName::new("/", name).map_err(|e| anyhow!("{e:?}"))?,
                NodeOptions::new().enable_rosout(false),
            )
            .map_err(|e| anyhow!("{e:?}"))?;
        let spinner = node.spinner().map_err(|e| anyhow!("{e:?}"))?;
        let spin = std::thread::spawn(move || {
            let _ = smol::block_on(spinner.spin());
        });
        Ok(Peer {
            node,
            context,
            names: TopicNames::new("/", vec![]),
            spin: Some(spin),
        })
    }

    /// A publisher on `topic` (relative names are in the root namespace).
    pub fn publisher<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Publisher<M>> {
        zros::publisher(&mut self.node, &self.names, topic, qos)
    }

    /// A subscription to `topic`.
    pub fn subscription<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Subscription<M>> {
        zros::subscription(&mut self.node, &self.names, topic, qos)
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        self.node.stop_spinner();
        if let Some(h) = self.spin.take() {
            let _ = h.join();
        }
    }
}

/// The next message within `timeout`.
pub fn recv<M: RosMessage>(sub: &Subscription<M>, timeout: Duration) -> Option<M> {
    recv_until(sub, timeout, |_| true)
}

/// The first message within `timeout` that `want` accepts (others are dropped).
pub fn recv_until<M: RosMessage>(
    sub: &Subscription<M>,
    timeout: Duration,
    mut want: impl FnMut(&M) -> bool,
) -> Option<M> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        match sub.take() {
            Ok(Some((m, _))) => {
                if want(&m) {
                    return Some(m);
                }
            }
            Ok(None) | Err(_) => std::thread::sleep(Duration::from_millis(2)),
        }
    }
    None
}
