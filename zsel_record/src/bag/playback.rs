//! The replay clock: when each recorded message is due, at the recorded rate or scaled.

use std::time::{Duration, Instant};

/// Maps a bag's log times to wall-clock deadlines, anchored at the first message.
#[derive(Debug)]
pub struct PlaybackClock {
    rate: f64,
    anchor: Option<(u64, Instant)>,
}

impl PlaybackClock {
    /// A clock replaying at `rate` × the recorded speed (1.0 = as recorded, 2.0 = twice as
    /// fast); the rate must be a positive finite number.
    pub fn new(rate: f64) -> Result<PlaybackClock, String> {
        if !(rate.is_finite() && rate > 0.0) {
            return Err(format!(
                "playback rate must be a positive number, got {rate}"
            ));
        }
        Ok(PlaybackClock { rate, anchor: None })
    }

    /// When the message logged at `log_time_ns` is due; the first message anchors the clock
    /// now. A message logged before the anchor (out of order) is due at once.
    pub fn due(&mut self, log_time_ns: u64) -> Instant {
        self.due_from(log_time_ns, Instant::now())
    }

    /// [`PlaybackClock::due`] with the time "now" given (anchoring on the first call).
    pub fn due_from(&mut self, log_time_ns: u64, now: Instant) -> Instant {
        let (bag_start, wall_start) = *self.anchor.get_or_insert((log_time_ns, now));
        let offset_ns = log_time_ns.saturating_sub(bag_start) as f64 / self.rate;
        wall_start + Duration::from_nanos(offset_ns.round() as u64)
    }

    /// Sleeps until the message logged at `log_time_ns` is due.
    pub fn wait_for(&mut self, log_time_ns: u64) {
        let due = self.due(log_time_ns);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_offsets_from_the_first_message() {
        let t0 = Instant::now();
        let mut clock = PlaybackClock::new(2.0).unwrap();
        let start = 5_000_000_000u64;
        assert_eq!(clock.due_from(start, t0), t0);
        assert_eq!(
            clock.due_from(start + 1_000_000_000, t0 + Duration::from_secs(9)),
            t0 + Duration::from_millis(500)
        );
        // Out of order: due at the anchor, never in the past of it.
        assert_eq!(clock.due_from(start - 10, t0), t0);
        let mut slow = PlaybackClock::new(0.5).unwrap();
        slow.due_from(0, t0);
        assert_eq!(
            slow.due_from(100_000_000, t0),
            t0 + Duration::from_millis(200)
        );
    }

    #[test]
    fn rejects_bad_rates() {
        for rate in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(PlaybackClock::new(rate).is_err(), "{rate}");
        }
    }
}
