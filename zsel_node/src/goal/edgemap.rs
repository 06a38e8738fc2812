//! The edgemap-goal encoder (ViewNav): an edge image of the goal view, given as a frame and
//! embedded by its own ResNet9. `edgemap_views` sees camera views the same way, for the
//! edgemap reach head.

use super::{FrameGoalEncoder, GoalEncoder, GoalEncoderConfig, ModalityEntry};
use anyhow::Result;
use candle_core::{DType, Tensor};
use candle_nn::VarBuilder;
use rayon::prelude::*;
use zsel_msgs::edgemap::{canny, luma, EdgeParams};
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

/// The edgemaps of a batch of views, as the edgemap encoder takes them: `pixels` is
/// [N, 3, H, W] RGB in 0..255 (as `frames_to_batch` makes it), the result the same shape with
/// each pixel's edge (0 or 255) in all three channels, as a mono8 goal converts to RGB. The
/// detector is the goal convention's (`zsel_msgs::edgemap`) without depth, which a camera
/// frame lacks, so an edgemap reach head compares like with like.
pub fn edgemap_views(pixels: &Tensor) -> candle_core::Result<Tensor> {
    let (n, c, h, w) = pixels.dims4()?;
    if c != 3 {
        candle_core::bail!(
            "edgemap views need RGB batches [N, 3, H, W], got {:?}",
            pixels.dims()
        )
    }
    let data = pixels
        .to_dtype(DType::F32)?
        .flatten_all()?
        .to_vec1::<f32>()?;
    let plane = h * w;
    let out: Vec<f32> = data
        .par_chunks(3 * plane)
        .flat_map_iter(|rgb| {
            let grey: Vec<f32> = (0..plane)
                .map(|i| luma(rgb[i], rgb[plane + i], rgb[2 * plane + i]))
                .collect();
            let edges = canny(&grey, w, h, &EdgeParams::default());
            let mono: Vec<f32> = edges.iter().map(|&e| if e { 255.0 } else { 0.0 }).collect();
            mono.repeat(3)
        })
        .collect();
    Tensor::from_vec(out, (n, 3, h, w), pixels.device())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{frames_to_batch, Frame, PixelEncoding};
    use candle_core::Device;

    #[test]
    fn a_views_edges_match_the_goal_conventions_in_every_channel() -> Result<()> {
        let side = 32usize;
        let rgb: Vec<u8> = (0..side * side)
            .flat_map(|i| {
                if i % side >= 16 {
                    [220u8, 200, 180]
                } else {
                    [20u8, 40, 60]
                }
            })
            .collect();
        let grey: Vec<f32> = rgb
            .chunks(3)
            .map(|p| luma(p[0] as f32, p[1] as f32, p[2] as f32))
            .collect();
        let expected = canny(&grey, side, side, &EdgeParams::default());
        let frames = [
            Frame::packed(side as u32, side as u32, PixelEncoding::Rgb8, rgb)?,
            Frame::packed(
                side as u32,
                side as u32,
                PixelEncoding::Rgb8,
                vec![90; side * side * 3],
            )?,
        ];
        let batch = frames_to_batch(&frames, side, &Device::Cpu)?;
        let got = edgemap_views(&batch)?.flatten_all()?.to_vec1::<f32>()?;
        let plane = side * side;
        assert!(expected.iter().any(|v| *v), "the step has edges");
        for c in 0..3 {
            let channel = &got[c * plane..(c + 1) * plane];
            let want = expected.iter().map(|e| if *e { 255.0 } else { 0.0 });
            assert!(channel.iter().copied().eq(want), "channel {c}");
        }
        assert!(
            got[3 * plane..].iter().all(|v| *v == 0.0),
            "a flat view has no edges"
        );
        assert!(edgemap_views(&batch.narrow(1, 0, 1)?).is_err());
        Ok(())
    }
}
