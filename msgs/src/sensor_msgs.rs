//! sensor_msgs/Image: camera frames and image-like goals (image, sketch, edgemap).

use crate::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// sensor_msgs/Image: an uncompressed image, rows of `step` bytes, top-left first.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    /// Pixel rows, `step * height` bytes (serialised as one block: CDR `sequence<uint8>`).
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// Encoding names from sensor_msgs/image_encodings.hpp that zsel produces or accepts.
pub mod encodings {
    /// 8-bit red, green, blue.
    pub const RGB8: &str = "rgb8";
    /// 8-bit blue, green, red (OpenCV order).
    pub const BGR8: &str = "bgr8";
    /// 8-bit red, green, blue, alpha.
    pub const RGBA8: &str = "rgba8";
    /// 8-bit blue, green, red, alpha.
    pub const BGRA8: &str = "bgra8";
    /// 8-bit grey.
    pub const MONO8: &str = "mono8";
}

impl Image {
    /// A tightly packed rgb8 image (`data.len()` should be `width * height * 3`).
    pub fn rgb8(header: Header, width: u32, height: u32, data: Vec<u8>) -> Image {
        Image {
            header,
            height,
            width,
            encoding: encodings::RGB8.into(),
            is_bigendian: 0,
            step: width * 3,
            data,
        }
    }

    /// A tightly packed mono8 image (`data.len()` should be `width * height`).
    pub fn mono8(header: Header, width: u32, height: u32, data: Vec<u8>) -> Image {
        Image {
            header,
            height,
            width,
            encoding: encodings::MONO8.into(),
            is_bigendian: 0,
            step: width,
            data,
        }
    }
}

ros_message!(
    Image,
    sensor_msgs / Image,
    std_msgs / Header,
    builtin_interfaces / Time
);
