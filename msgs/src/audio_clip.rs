//! zsel_msgs/AudioClip: a sound, e.g. an audio goal (the sound the target object makes).

use crate::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// zsel_msgs/AudioClip: interleaved float samples at a sample rate.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AudioClip {
    pub header: Header,
    /// Samples per second per channel.
    pub sample_rate: u32,
    /// Interleaved channels (1 = mono).
    pub channels: u16,
    /// Interleaved samples in [-1, 1].
    pub samples: Vec<f32>,
}

impl AudioClip {
    /// Seconds of sound in the clip (0 when the rate or channel count is 0).
    pub fn duration_secs(&self) -> f64 {
        if self.sample_rate == 0 || self.channels == 0 {
            return 0.0;
        }
        self.samples.len() as f64 / (self.sample_rate as f64 * self.channels as f64)
    }
}

ros_message!(
    AudioClip,
    zsel_msgs / AudioClip,
    std_msgs / Header,
    builtin_interfaces / Time
);
