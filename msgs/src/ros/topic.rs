//! Typed topics: a `RosMessage`'s DDS type name, and publishers/subscriptions on relative
//! names after `--ros-args -r from:=to` remapping (the node's namespace is prepended by
//! ros2-client, so `camera/image_raw` in namespace `/robot1` is `rt/robot1/camera/image_raw`).

use super::args::Remap;
use crate::RosMessage;
use anyhow::{anyhow, Context as _, Result};
use ros2_client::{MessageTypeName, Name, Node, Publisher, QosProfile, Subscription};

/// ros2-client's name for `M`'s type (`package`, `Name` from `package/msg/Name`).
pub fn message_type_name<M: RosMessage>() -> MessageTypeName {
    let mut parts = M::TYPE_NAME.split('/');
    let package = parts.next().unwrap_or_default();
    let name = parts.next_back().unwrap_or_default();
    MessageTypeName::new(package, name)
}

/// How a node's topic names resolve: its namespace and the remapping rules it was started with.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TopicNames {
    /// The node's namespace (`/` or `/a/b`).
    pub namespace: String,
    /// `from:=to` rules, first match wins.
    pub remaps: Vec<Remap>,
}

impl TopicNames {
    /// Names in `namespace` with these remaps.
    pub fn new(namespace: impl Into<String>, remaps: Vec<Remap>) -> TopicNames {
        TopicNames {
            namespace: namespace.into(),
            remaps,
        }
    }

    /// The name a topic is created under: the first rule whose `from` equals `name` (or its
    /// namespace-resolved absolute form) gives its `to`; otherwise `name` itself.
    pub fn resolve(&self, name: &str) -> String {
        let absolute = self.absolute(name);
        for r in &self.remaps {
            if r.from == name || self.absolute(&r.from) == absolute {
                return r.to.clone();
            }
        }
        name.to_string()
    }

    /// `name` resolved against the namespace (absolute names unchanged).
    pub fn absolute(&self, name: &str) -> String {
        if name.starts_with('/') {
            name.to_string()
        } else if self.namespace == "/" || self.namespace.is_empty() {
            format!("/{name}")
        } else {
            format!("{}/{name}", self.namespace.trim_end_matches('/'))
        }
    }

    /// The fully resolved name handed to ros2-client. Always absolute: ros2-client prefixes a
    /// relative name with the namespace and a `/`, which in the root namespace gives the
    /// DDS topic `rt//name` that no ROS 2 peer uses.
    pub fn ros_name(&self, name: &str) -> Result<Name> {
        let resolved = self.absolute(&self.resolve(name));
        Name::parse(&resolved)
            .map_err(|e| anyhow!("bad topic name {resolved:?} (from {name:?}): {e:?}"))
    }
}

/// A publisher of `M` on topic `name` (relative names land in the node's namespace).
pub fn publisher<M: RosMessage>(
    node: &mut Node,
    names: &TopicNames,
    name: &str,
    qos: &QosProfile,
) -> Result<Publisher<M>> {
    let topic_name = names.ros_name(name)?;
    let topic = node
        .create_topic(&topic_name, message_type_name::<M>(), qos)
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("creating topic {topic_name} ({})", M::TYPE_NAME))?;
    node.create_publisher(&topic, Some(qos.clone()))
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("creating a publisher on {topic_name}"))
}

/// A subscription to `M` on topic `name`.
pub fn subscription<M: RosMessage>(
    node: &mut Node,
    names: &TopicNames,
    name: &str,
    qos: &QosProfile,
) -> Result<Subscription<M>> {
    let topic_name = names.ros_name(name)?;
    let topic = node
        .create_topic(&topic_name, message_type_name::<M>(), qos)
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("creating topic {topic_name} ({})", M::TYPE_NAME))?;
    node.create_subscription(&topic, Some(qos.clone()))
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("subscribing to {topic_name}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_split_package_and_name() {
        let t = message_type_name::<crate::NavAction>();
        assert_eq!(t.package_name(), "zsel_msgs");
        assert_eq!(t.type_name(), "NavAction");
        assert_eq!(t.dds_msg_type(), "zsel_msgs::msg::dds_::NavAction_");
    }

    #[test]
    fn remaps_match_relative_and_absolute_forms() {
        let names = TopicNames::new(
            "/robot",
            vec![
                Remap {
                    from: "camera/image_raw".into(),
                    to: "/front/rgb".into(),
                },
                Remap {
                    from: "/robot/goal/label".into(),
                    to: "spoken_goal".into(),
                },
            ],
        );
        assert_eq!(names.resolve("camera/image_raw"), "/front/rgb");
        assert_eq!(names.resolve("goal/label"), "spoken_goal");
        assert_eq!(names.resolve("action"), "action");
        assert_eq!(TopicNames::default().absolute("action"), "/action");
    }

    #[test]
    fn dds_topic_names_follow_ros2_mangling() {
        let node = ros2_client::NodeName::new("/", "n").unwrap();
        let root = TopicNames::new("/", vec![]);
        let dds = |names: &TopicNames, t: &str, node: &ros2_client::NodeName| {
            names.ros_name(t).unwrap().to_dds_name("rt", node, "")
        };
        assert_eq!(dds(&root, "camera/image_raw", &node), "rt/camera/image_raw");
        let ns = TopicNames::new("/robot1", vec![]);
        let node = ros2_client::NodeName::new("/robot1", "n").unwrap();
        assert_eq!(dds(&ns, "action", &node), "rt/robot1/action");
        assert_eq!(dds(&ns, "/tf", &node), "rt/tf");
    }
}
