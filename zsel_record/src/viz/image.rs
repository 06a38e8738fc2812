//! An image in ROS message layout (width, height, encoding, row step, bytes), checked and
//! turned into a rerun image without the row padding.

use super::{bad, VizError};

/// An image as a sensor_msgs/Image carries it.
#[derive(Clone, Copy, Debug)]
pub struct VizImage<'a> {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `rgb8`, `bgr8`, `rgba8`, `bgra8` or `mono8`.
    pub encoding: &'a str,
    /// Bytes per row (at least width × bytes per pixel).
    pub step: u32,
    /// Row-major pixels, `step × height` bytes.
    pub data: &'a [u8],
}

impl<'a> From<&'a zsel_msgs::sensor_msgs::Image> for VizImage<'a> {
    /// Views a sensor_msgs/Image as it is (camera frames, image/sketch/edgemap goals).
    fn from(img: &'a zsel_msgs::sensor_msgs::Image) -> Self {
        VizImage {
            width: img.width,
            height: img.height,
            encoding: &img.encoding,
            step: img.step,
            data: &img.data,
        }
    }
}

impl VizImage<'_> {
    /// A tightly packed rgb8 image.
    pub fn rgb8(width: u32, height: u32, data: &[u8]) -> VizImage<'_> {
        VizImage {
            width,
            height,
            encoding: "rgb8",
            step: width * 3,
            data,
        }
    }

    /// The rerun image, rows repacked when `step` has padding.
    pub(super) fn rerun_image(&self, entity: &str) -> Result<rerun::Image, VizError> {
        let (model, channels) = match self.encoding {
            "rgb8" => (rerun::ColorModel::RGB, 3),
            "bgr8" => (rerun::ColorModel::BGR, 3),
            "rgba8" => (rerun::ColorModel::RGBA, 4),
            "bgra8" => (rerun::ColorModel::BGRA, 4),
            "mono8" => (rerun::ColorModel::L, 1),
            other => {
                return Err(bad(
                    entity,
                    format!("unsupported encoding {other:?} (rgb8, bgr8, rgba8, bgra8, mono8)"),
                ))
            }
        };
        let (w, h, step) = (
            self.width as usize,
            self.height as usize,
            self.step as usize,
        );
        let row = w * channels;
        if w == 0 || h == 0 {
            return Err(bad(entity, format!("empty image {w}x{h}")));
        }
        if step < row {
            return Err(bad(
                entity,
                format!("step {step} is less than width {w} × {channels} bytes"),
            ));
        }
        let needed = step * (h - 1) + row;
        if self.data.len() < needed {
            return Err(bad(
                entity,
                format!(
                    "{w}x{h} {} needs {needed} bytes, got {}",
                    self.encoding,
                    self.data.len()
                ),
            ));
        }
        let packed: Vec<u8> = if step == row {
            self.data[..row * h].to_vec()
        } else {
            (0..h)
                .flat_map(|r| &self.data[r * step..r * step + row])
                .copied()
                .collect()
        };
        Ok(rerun::Image::from_color_model_and_bytes(
            packed,
            [self.width, self.height],
            model,
            rerun::ChannelDatatype::U8,
        ))
    }
}
