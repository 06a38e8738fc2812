//! A ros2-client node inside the test process (its own DDS participant on the test's domain),
//! playing the robot or the user: it publishes frames and goals and reads actions and status.

use anyhow::{anyhow, bail, Result};
use ros2_client::{
    Context, Message, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, ServiceMapping,
    ServiceTypeName, Subscription,
};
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

    /// Calls the `kind` service (`package/srv/kind`) at `node/service` and returns its response
    /// within `timeout`, resending the request every [`SERVICE_RETRY`] until one is answered.
    ///
    /// Resending is what makes the call reliable: `wait_for_service` only sees this side's
    /// matches, so the server's response writer may not yet have matched our response reader
    /// when the first request arrives, and its (volatile) response is then lost. Only for
    /// idempotent requests (a get, or a set to a fixed value).
    pub fn call_service<Req, Resp>(
        &mut self,
        node: &str,
        service: &str,
        (package, kind): (&str, &str),
        request: Req,
        timeout: Duration,
    ) -> Result<Resp>
    where
        Req: Message + Clone + 'static,
        Resp: Message + 'static,
    {
        let what = format!("service {node}/{service} ({package}/srv/{kind})");
        // The QoS of ros2-client's own servers (parameter services): reliable, keep last 1.
        let q = QosProfile::publisher_default()
            .history(ros2_client::qos::History::KeepLast { depth: 1 });
        let name = Name::new(node, service).map_err(|e| anyhow!("{what}: {e:?}"))?;
        let client = self
            .node
            .create_client::<Req, Resp>(
                ServiceMapping::Enhanced,
                &name,
                &ServiceTypeName::new(package, kind),
                q.clone(),
                q,
            )
            .map_err(|e| anyhow!("{what}: {e:?}"))?;
        let deadline = Instant::now() + timeout;
        let found = smol::block_on(smol::future::or(
            async {
                client.wait_for_service(&self.node).await;
                true
            },
            async {
                smol::Timer::at(deadline).await;
                false
            },
        ));
        if !found {
            bail!("{what}: no server within {timeout:?}");
        }
        // A late answer to an earlier attempt is as good as one to the latest.
        let mut sent = Vec::new();
        while Instant::now() < deadline {
            sent.push(
                client
                    .send_request(request.clone())
                    .map_err(|e| anyhow!("{what}: sending the request: {e:?}"))?,
            );
            let attempt_end = (Instant::now() + SERVICE_RETRY).min(deadline);
            while Instant::now() < attempt_end {
                match client.receive_response() {
                    Ok(Some((id, response))) if sent.contains(&id) => return Ok(response),
                    Ok(Some(_)) => {} // another client's response
                    Ok(None) => std::thread::sleep(Duration::from_millis(2)),
                    Err(e) => bail!("{what}: reading the response: {e:?}"),
                }
            }
        }
        bail!(
            "{what}: no response within {timeout:?} ({} requests sent)",
            sent.len()
        )
    }
}

/// How long [`Peer::call_service`] waits for a response before it sends the request again.
pub const SERVICE_RETRY: Duration = Duration::from_secs(2);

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::unique_domain;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;

    /// A server on its own peer answering `/server/length` (`zsel_test/srv/Length`: a string's
    /// length) from the `answer_from`-th request on (1-based; 0 answers none); counts requests.
    fn length_server(domain: u16, answer_from: usize) -> (Peer, Arc<AtomicUsize>) {
        let mut peer = Peer::new(domain, "server").unwrap();
        let q = QosProfile::publisher_default()
            .history(ros2_client::qos::History::KeepLast { depth: 1 });
        let server = peer
            .node
            .create_server::<String, u64>(
                ServiceMapping::Enhanced,
                &Name::new("/server", "length").unwrap(),
                &ServiceTypeName::new("zsel_test", "Length"),
                q.clone(),
                q,
            )
            .unwrap();
        let seen = Arc::new(AtomicUsize::new(0));
        let count = seen.clone();
        std::thread::spawn(move || loop {
            match server.receive_request() {
                Ok(Some((id, text))) => {
                    let n = count.fetch_add(1, Ordering::SeqCst) + 1;
                    if answer_from != 0 && n >= answer_from {
                        let _ = server.send_response(id, text.len() as u64);
                    }
                }
                _ => std::thread::sleep(Duration::from_millis(2)),
            }
        });
        (peer, seen)
    }

    #[test]
    fn an_unanswered_request_is_sent_again_until_a_response_comes() {
        // Dropping the first request is what a server does whose response writer has not yet
        // matched the client's reader.
        let domain = unique_domain();
        let (_server, _) = length_server(domain, 2);
        let mut client = Peer::new(domain, "client").unwrap();
        let n: u64 = client
            .call_service(
                "/server",
                "length",
                ("zsel_test", "Length"),
                "four".to_string(),
                Duration::from_secs(20),
            )
            .unwrap();
        assert_eq!(n, 4, "the second request's answer");
    }

    #[test]
    fn a_server_that_never_answers_is_an_error_naming_the_service() {
        let domain = unique_domain();
        let (_server, seen) = length_server(domain, 0);
        let mut client = Peer::new(domain, "client").unwrap();
        let err = client
            .call_service::<String, u64>(
                "/server",
                "length",
                ("zsel_test", "Length"),
                "x".to_string(),
                SERVICE_RETRY * 2 + Duration::from_millis(500),
            )
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("/server/length") && err.contains("no response"),
            "{err}"
        );
        assert!(seen.load(Ordering::SeqCst) >= 2, "{err}");
    }
}
