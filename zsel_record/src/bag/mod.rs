//! rosbag2-compatible MCAP bags: record what a node publishes and receives, read bags back
//! (ours or rosbag2's), recover the complete messages of a bag whose recorder was killed, and
//! replay a bag on its recorded clock.
//!
//! A bag is one `.mcap` file with profile `ros2`, one `ros2msg` schema per message type (the
//! full `.msg` text with its dependencies), message encoding `cdr` (4-byte encapsulation header
//! `00 01 00 00`, little endian) and the channel metadata `offered_qos_profiles` that rosbag2
//! writes, so `ros2 bag info/play`, `rosbags`, Foxglove and rerun open it without a
//! `metadata.yaml`.
//!
//! ```no_run
//! use zsel_record::bag::{BagReader, BagWriter, Qos};
//! # fn demo<M: zsel_msgs::RosMessage>(msg: M) -> Result<(), zsel_record::bag::BagError> {
//! let mut bag = BagWriter::create("run.mcap")?;
//! bag.write("camera/image_raw", &msg, zsel_record::bag::now_ns(), &Qos::SENSOR_DATA)?;
//! bag.finish()?; // dropping the writer also finishes it
//! for message in BagReader::open("run.mcap")?.messages()? {
//!     let message = message?;
//!     let _typed: M = message.decode()?;
//! }
//! # Ok(()) }
//! ```

mod cdr;
mod error;
mod playback;
mod qos;
mod reader;
mod recover;
mod schema;
#[cfg(feature = "shutdown")]
mod shutdown;
#[cfg(feature = "shutdown")]
mod tap;
mod writer;

pub use cdr::{decode_cdr, encode_cdr, CDR_LE_HEADER};
pub use error::BagError;
pub use playback::PlaybackClock;
pub use qos::{Durability, History, Qos, Reliability, RosDistro};
pub use reader::{BagMessage, BagMessages, BagReader, TopicInfo};
pub use recover::Recovered;
pub use schema::Schema;
#[cfg(feature = "shutdown")]
pub use shutdown::Shutdown;
#[cfg(feature = "shutdown")]
pub use tap::BagTap;
pub use writer::{now_ns, BagOptions, BagSummary, BagWriter, Compression, Recorder};

#[cfg(test)]
mod tests;
