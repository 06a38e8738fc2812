//! builtin_interfaces: Time and Duration, the stamps inside every header.

use serde::{Deserialize, Serialize};
use std::time::{Duration as StdDuration, SystemTime, UNIX_EPOCH};

/// builtin_interfaces/Time: a point in time, seconds and nanoseconds since the clock's zero.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// The time `since` after the clock's zero (saturating at the end of the int32 range).
    pub fn from_duration(since: StdDuration) -> Time {
        Time {
            sec: since.as_secs().min(i32::MAX as u64) as i32,
            nanosec: since.subsec_nanos(),
        }
    }

    /// Wall-clock now, as ROS 2's system clock reports it.
    pub fn now() -> Time {
        Time::from_duration(
            SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .unwrap_or_default(),
        )
    }

    /// Nanoseconds since the clock's zero.
    pub fn as_nanos(self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }

    /// Seconds since the clock's zero, as a float.
    pub fn as_secs_f64(self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// builtin_interfaces/Duration: a signed period, seconds and nanoseconds.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

impl Duration {
    /// A non-negative period from std's Duration (saturating).
    pub fn from_std(d: StdDuration) -> Duration {
        Duration {
            sec: d.as_secs().min(i32::MAX as u64) as i32,
            nanosec: d.subsec_nanos(),
        }
    }
}

ros_message!(Time, builtin_interfaces / Time);
ros_message!(Duration, builtin_interfaces / Duration);
