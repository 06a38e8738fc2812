//! ROS 2's QoS profiles for zsel's topics (ros2-client's defaults differ: its subscription
//! default is best effort depth 1, ROS 2's default is reliable depth 10).

use ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};

/// rclcpp's `SensorDataQoS`: best effort, volatile, keep last 5 (camera frames).
pub fn sensor_data() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 5 })
}

/// Goals: reliable and transient local, depth 1, so a node that starts late still gets the
/// last goal (`ros2 topic pub` publishes transient local by default).
pub fn goal() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// ROS 2's default profile: reliable, volatile, keep last 10 (actions, status, episodes).
pub fn reliable() -> QosProfile {
    reliable_depth(10)
}

/// Reliable and volatile with a given history depth.
pub fn reliable_depth(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles_are_ros2s() {
        let s = sensor_data();
        assert_eq!(s.reliability, Reliability::BestEffort);
        assert_eq!(s.history, History::KeepLast { depth: 5 });
        let g = goal();
        assert!(matches!(g.reliability, Reliability::Reliable { .. }));
        assert_eq!(g.durability, Durability::TransientLocal);
        assert_eq!(g.history, History::KeepLast { depth: 1 });
        let r = reliable();
        assert_eq!(r.durability, Durability::Volatile);
        assert_eq!(r.history, History::KeepLast { depth: 10 });
    }
}
