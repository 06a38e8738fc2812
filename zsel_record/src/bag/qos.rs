//! The QoS a topic was offered with, and its rosbag2 form: the channel metadata
//! `offered_qos_profiles`, a YAML list of rmw QoS profiles as rosbag2 serializes it.

use serde::Deserialize;

/// Whether every sample must arrive (reliable) or the newest is enough (best effort).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reliability {
    Reliable,
    BestEffort,
}

/// Whether late-joining subscribers get the last samples (transient local) or not (volatile).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Durability {
    Volatile,
    TransientLocal,
}

/// How many samples a publisher keeps for delivery.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum History {
    KeepLast(u32),
    KeepAll,
}

/// The QoS policies that decide whether a publisher and a subscriber match.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qos {
    pub reliability: Reliability,
    pub durability: Durability,
    pub history: History,
}

/// Which rosbag2 serializes the QoS YAML: Jazzy and later write policy names (`reliable`),
/// Humble and Iron write rmw enum numbers (`1`), and each only parses its own form.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RosDistro {
    #[default]
    Jazzy,
    Humble,
}

// rmw's "unspecified" duration (sec 0, nsec 0): the RMW default, accepted by every distro.
const UNSPECIFIED_DURATION: &str = "\n    sec: 0\n    nsec: 0";

impl Qos {
    /// ROS 2 sensor-data QoS (camera frames): best effort, volatile, keep last 5.
    pub const SENSOR_DATA: Qos = Qos {
        reliability: Reliability::BestEffort,
        durability: Durability::Volatile,
        history: History::KeepLast(5),
    };
    /// Latched goals and episode info: reliable, transient local, keep last 1.
    pub const LATCHED: Qos = Qos {
        reliability: Reliability::Reliable,
        durability: Durability::TransientLocal,
        history: History::KeepLast(1),
    };
    /// The ROS 2 default (`rclcpp::QoS(10)`): reliable, volatile, keep last 10.
    pub const DEFAULT: Qos = Qos {
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
        history: History::KeepLast(10),
    };

    /// The `offered_qos_profiles` value for one publisher with this QoS, laid out as rosbag2's
    /// yaml-cpp emitter writes it.
    pub fn to_rosbag2_yaml(&self, distro: RosDistro) -> String {
        let (history, depth) = match self.history {
            History::KeepLast(n) => (1, n),
            History::KeepAll => (2, 0),
        };
        let reliability = match self.reliability {
            Reliability::Reliable => 1,
            Reliability::BestEffort => 2,
        };
        let durability = match self.durability {
            Durability::TransientLocal => 1,
            Durability::Volatile => 2,
        };
        let liveliness = 1; // automatic
        let (history, reliability, durability, liveliness) = match distro {
            RosDistro::Humble => (
                history.to_string(),
                reliability.to_string(),
                durability.to_string(),
                liveliness.to_string(),
            ),
            RosDistro::Jazzy => (
                ["", "keep_last", "keep_all"][history].to_string(),
                ["", "reliable", "best_effort"][reliability].to_string(),
                ["", "transient_local", "volatile"][durability].to_string(),
                "automatic".to_string(),
            ),
        };
        let d = UNSPECIFIED_DURATION;
        format!(
            "- history: {history}\n  depth: {depth}\n  reliability: {reliability}\n  durability: {durability}\n  \
             deadline:{d}\n  lifespan:{d}\n  liveliness: {liveliness}\n  liveliness_lease_duration:{d}\n  \
             avoid_ros_namespace_conventions: false"
        )
    }

    /// Parses an `offered_qos_profiles` value (either distro's form; numbers or names).
    /// Profiles with unknown policies (rosbag2 records `unknown` history from the graph) keep
    /// the known ones and default the rest to the ROS default.
    pub fn parse_rosbag2_yaml(yaml: &str) -> Result<Vec<Qos>, String> {
        if yaml.trim().is_empty() {
            return Ok(Vec::new());
        }
        let profiles: Vec<RawProfile> = serde_yaml::from_str(yaml).map_err(|e| e.to_string())?;
        profiles.into_iter().map(RawProfile::into_qos).collect()
    }
}

/// One profile as it appears in the YAML; policies as numbers or names.
#[derive(Deserialize)]
struct RawProfile {
    history: Option<serde_yaml::Value>,
    depth: Option<u32>,
    reliability: Option<serde_yaml::Value>,
    durability: Option<serde_yaml::Value>,
}

/// A policy value as rmw's enum number or its rosbag2 name (`None` = system default/unknown).
fn policy(
    value: &Option<serde_yaml::Value>,
    names: &[&str],
    field: &str,
) -> Result<Option<usize>, String> {
    match value {
        None => Ok(None),
        Some(serde_yaml::Value::Number(n)) => match n.as_u64() {
            Some(0) => Ok(None),
            Some(i) if (i as usize) < names.len() => Ok(Some(i as usize)),
            _ => Ok(None),
        },
        Some(serde_yaml::Value::String(s)) => Ok(names
            .iter()
            .position(|name| !name.is_empty() && name.eq_ignore_ascii_case(s))),
        Some(other) => Err(format!(
            "{field}: expected a number or a policy name, found {other:?}"
        )),
    }
}

impl RawProfile {
    fn into_qos(self) -> Result<Qos, String> {
        let depth = self.depth.unwrap_or(0);
        let history = match policy(&self.history, &["", "keep_last", "keep_all"], "history")? {
            Some(2) => History::KeepAll,
            // rosbag2 records depth 0 with history unknown; playback then uses the default depth.
            _ => History::KeepLast(if depth == 0 { 10 } else { depth }),
        };
        let reliability = match policy(
            &self.reliability,
            &["", "reliable", "best_effort"],
            "reliability",
        )? {
            Some(2) => Reliability::BestEffort,
            _ => Reliability::Reliable,
        };
        let durability = match policy(
            &self.durability,
            &["", "transient_local", "volatile"],
            "durability",
        )? {
            Some(1) => Durability::TransientLocal,
            _ => Durability::Volatile,
        };
        Ok(Qos {
            reliability,
            durability,
            history,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_distro_forms_parse_back() {
        for qos in [Qos::SENSOR_DATA, Qos::LATCHED, Qos::DEFAULT] {
            for distro in [RosDistro::Jazzy, RosDistro::Humble] {
                let yaml = qos.to_rosbag2_yaml(distro);
                assert_eq!(
                    Qos::parse_rosbag2_yaml(&yaml).unwrap(),
                    vec![qos],
                    "{distro:?}: {yaml}"
                );
            }
        }
    }

    #[test]
    fn jazzy_writes_names_humble_numbers() {
        let jazzy = Qos::SENSOR_DATA.to_rosbag2_yaml(RosDistro::Jazzy);
        assert!(
            jazzy.contains("reliability: best_effort") && jazzy.contains("history: keep_last"),
            "{jazzy}"
        );
        let humble = Qos::SENSOR_DATA.to_rosbag2_yaml(RosDistro::Humble);
        assert!(
            humble.contains("reliability: 2") && humble.contains("depth: 5"),
            "{humble}"
        );
    }

    #[test]
    fn recorded_graph_profile_with_unknown_history() {
        // As rosbag2 records a topic from the ROS graph: history unknown (3), depth 0.
        let yaml = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n";
        assert_eq!(
            Qos::parse_rosbag2_yaml(yaml).unwrap(),
            vec![Qos {
                history: History::KeepLast(10),
                ..Qos::LATCHED
            }]
        );
        assert!(Qos::parse_rosbag2_yaml("- history: [1]").is_err());
        assert!(Qos::parse_rosbag2_yaml("").unwrap().is_empty());
    }
}
