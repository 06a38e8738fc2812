//! zsel_record: what both zsel nodes (navigation and simulator) use to record and show what they
//! do, without depending on each other: rosbag2-compatible MCAP bags and the rerun side channel.

pub mod bag;
#[cfg(feature = "rerun")]
pub mod viz;
