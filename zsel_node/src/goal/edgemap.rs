//! The edgemap-goal encoder (ViewNav): an edge image of the goal view, given as a frame and
//! embedded by its own ResNet9. `edges_from_frame` makes such a goal from a photo, so datasets
//! and demos can derive edgemaps from rendered views.

use super::{FrameGoalEncoder, GoalEncoder, GoalEncoderConfig, ModalityEntry};
use crate::frame::{Frame, PixelEncoding};
use anyhow::{bail, Result};
use candle_nn::VarBuilder;
use zsel_msgs::GoalModality;

/// Registry entry for edgemap goals.
pub const ENTRY: ModalityEntry = ModalityEntry {
    modality: GoalModality::Edgemap,
    build,
};

fn build(config: &GoalEncoderConfig, vb: VarBuilder) -> Result<Box<dyn GoalEncoder>> {
    Ok(Box::new(FrameGoalEncoder::new(
        GoalModality::Edgemap,
        config,
        vb,
    )?))
}

/// A mono8 edgemap (white edges on black) of `frame` at `resolution`²: Sobel gradient magnitude
/// of the grey image, thresholded at `threshold` (0..1 of the maximum possible magnitude).
pub fn edges_from_frame(
    frame: &Frame,
    resolution: usize,
    threshold: f32,
) -> Result<Frame<'static>> {
    if !(threshold.is_finite() && (0.0..=1.0).contains(&threshold)) {
        bail!("edge threshold {threshold} must be within 0..=1")
    }
    let grey = frame.to_gray_chw(resolution)?;
    let r = resolution;
    let at = |x: isize, y: isize| {
        grey[(y.clamp(0, r as isize - 1) as usize) * r + x.clamp(0, r as isize - 1) as usize]
    };
    // Largest Sobel magnitude for 0..255 input is 4·255·√2.
    let limit = threshold * 4.0 * 255.0 * std::f32::consts::SQRT_2;
    let mut out = vec![0u8; r * r];
    for y in 0..r as isize {
        for x in 0..r as isize {
            let gx = at(x + 1, y - 1) + 2.0 * at(x + 1, y) + at(x + 1, y + 1)
                - at(x - 1, y - 1)
                - 2.0 * at(x - 1, y)
                - at(x - 1, y + 1);
            let gy = at(x - 1, y + 1) + 2.0 * at(x, y + 1) + at(x + 1, y + 1)
                - at(x - 1, y - 1)
                - 2.0 * at(x, y - 1)
                - at(x + 1, y - 1);
            if (gx * gx + gy * gy).sqrt() > limit {
                out[y as usize * r + x as usize] = 255;
            }
        }
    }
    Frame::packed(r as u32, r as u32, PixelEncoding::Mono8, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_edge_is_found_and_flat_images_have_none() -> Result<()> {
        let mut img = vec![0u8; 32 * 32];
        for y in 0..32 {
            for x in 16..32 {
                img[y * 32 + x] = 255;
            }
        }
        let e = edges_from_frame(&Frame::packed(32, 32, PixelEncoding::Mono8, img)?, 32, 0.2)?;
        let d = e.data();
        assert_eq!(d[10 * 32 + 16], 255);
        assert_eq!(d[10 * 32 + 4], 0);
        let flat = edges_from_frame(
            &Frame::packed(8, 8, PixelEncoding::Mono8, vec![90u8; 64])?,
            8,
            0.1,
        )?;
        assert!(flat.data().iter().all(|v| *v == 0));
        assert!(edges_from_frame(&flat, 8, f32::NAN).is_err());
        Ok(())
    }
}
