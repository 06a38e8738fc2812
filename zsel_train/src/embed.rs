//! Frozen embeddings: RGB batches (HWC bytes, as the simulator renders them) to the encoders'
//! NCHW f32 input, and chunked no-grad encoding to flat `N × 128` host vectors for caching.

use anyhow::{bail, Result};
use candle_core::{Device, Tensor};
use zsel_node::goal::{GoalEncoder, ReachView};
use zsel_node::nn::ReachFeatures;

/// A view as a reach head sees it: the encoder of `view.encoder_modality()` over the view
/// (f_G^I on the RGB frame, or f_G^E on its edgemap).
#[derive(Clone, Copy)]
pub struct ViewEncoder<'a> {
    /// How the view is seen.
    pub view: ReachView,
    /// The encoder of `view.encoder_modality()`.
    pub encoder: &'a dyn GoalEncoder,
}

impl ViewEncoder<'_> {
    /// Embeds `n` HWC RGB frames of side `res`: `[n, E]`.
    pub fn embed_frames(
        &self,
        frames: &[u8],
        n: usize,
        res: usize,
        dev: &Device,
    ) -> Result<Tensor> {
        let flat = encode_images(
            &|x| self.view.embed(self.encoder, x),
            frames,
            n,
            res,
            32,
            dev,
        )?;
        let e = flat.len() / n.max(1);
        Ok(Tensor::from_vec(flat, (n, e), dev)?)
    }

    /// What a head sees of `n` HWC RGB frames of side `res`: embeddings `[n, E]` and, with
    /// `map_block`, the encoder's maps after that block, in chunks of 32.
    pub fn features_frames(
        &self,
        frames: &[u8],
        n: usize,
        res: usize,
        map_block: Option<usize>,
        dev: &Device,
    ) -> Result<ReachFeatures> {
        if map_block.is_none() {
            return Ok(ReachFeatures::embeddings(
                self.embed_frames(frames, n, res, dev)?,
            ));
        }
        let len = res * res * 3;
        let mut parts = Vec::new();
        for start in (0..n).step_by(32) {
            let m = 32.min(n - start);
            let x = hwc_to_nchw(&frames[start * len..(start + m) * len], m, res, dev)?;
            parts.push(self.view.features(self.encoder, &x, map_block)?);
        }
        concat_features(&parts)
    }

    /// What a head sees of prepared image inputs (`[3, res, res]` each, at least one):
    /// embeddings `[inputs, E]` and, with `map_block`, the encoder's maps after that block, in
    /// chunks of 64.
    pub fn features_inputs(
        &self,
        inputs: &[Tensor],
        map_block: Option<usize>,
    ) -> Result<ReachFeatures> {
        let parts = inputs
            .chunks(64)
            .map(|chunk| {
                Ok(self
                    .view
                    .features(self.encoder, &Tensor::stack(chunk, 0)?, map_block)?)
            })
            .collect::<Result<Vec<_>>>()?;
        concat_features(&parts)
    }
}

/// Rows of several feature batches (at least one), in order, as one.
pub fn concat_features(parts: &[ReachFeatures]) -> Result<ReachFeatures> {
    if parts.is_empty() {
        bail!("no features to join")
    }
    let embedding = Tensor::cat(&parts.iter().map(|p| &p.embedding).collect::<Vec<_>>(), 0)?;
    let maps: Option<Vec<&Tensor>> = parts.iter().map(|p| p.map.as_ref()).collect();
    Ok(ReachFeatures {
        embedding: embedding.detach(),
        map: maps
            .map(|m| Tensor::cat(&m, 0))
            .transpose()?
            .map(|m| m.detach()),
    })
}

/// The goal side of a head's comparison for goals whose prepared `inputs` `encoder` embeds:
/// embeddings and, with `map_block`, the encoder's maps after that block, in chunks of 64.
pub fn goal_features(
    encoder: &dyn GoalEncoder,
    inputs: &[Tensor],
    map_block: Option<usize>,
) -> Result<ReachFeatures> {
    let mut parts = Vec::new();
    for chunk in inputs.chunks(64) {
        let x = Tensor::stack(chunk, 0)?;
        let (embedding, map) = match map_block {
            None => (encoder.forward(&x)?, None),
            Some(block) => match encoder.forward_with_map(&x, block)? {
                (e, Some(m)) => (e, Some(m)),
                (_, None) => bail!(
                    "the {} goal encoder has no map to compare",
                    encoder.modality()
                ),
            },
        };
        parts.push(ReachFeatures { embedding, map });
    }
    concat_features(&parts)
}

/// `n` HWC RGB images of side `res` → a `[n, 3, res, res]` f32 tensor of pixel values 0..255.
pub fn hwc_to_nchw(images: &[u8], n: usize, res: usize, device: &Device) -> Result<Tensor> {
    let len = res * res * 3;
    if images.len() != n * len {
        bail!(
            "image batch: {} bytes for {n} images of {res}×{res}×3",
            images.len()
        );
    }
    let plane = res * res;
    let mut out = vec![0f32; n * len];
    for i in 0..n {
        let src = &images[i * len..(i + 1) * len];
        let dst = &mut out[i * len..(i + 1) * len];
        for p in 0..plane {
            dst[p] = src[3 * p] as f32;
            dst[plane + p] = src[3 * p + 1] as f32;
            dst[2 * plane + p] = src[3 * p + 2] as f32;
        }
    }
    Ok(Tensor::from_vec(out, (n, 3, res, res), device)?)
}

/// Runs `forward` over `n` images in chunks of `chunk`, without gradients, and returns the
/// embeddings as one flat host vector `n × dim`.
pub fn encode_images(
    forward: &dyn Fn(&Tensor) -> candle_core::Result<Tensor>,
    images: &[u8],
    n: usize,
    res: usize,
    chunk: usize,
    device: &Device,
) -> Result<Vec<f32>> {
    let len = res * res * 3;
    let chunk = chunk.max(1);
    let mut out = Vec::new();
    let mut start = 0;
    while start < n {
        let m = chunk.min(n - start);
        let x = hwc_to_nchw(&images[start * len..(start + m) * len], m, res, device)?;
        let y = forward(&x)?.detach();
        out.extend(y.flatten_all()?.to_vec1::<f32>()?);
        start += m;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_are_split_in_order() {
        // One 2×2 image whose pixel p has (r, g, b) = (p, 10 + p, 20 + p).
        let img: Vec<u8> = (0..4u8).flat_map(|p| [p, 10 + p, 20 + p]).collect();
        let t = hwc_to_nchw(&img, 1, 2, &Device::Cpu).unwrap();
        let v: Vec<f32> = t.flatten_all().unwrap().to_vec1().unwrap();
        assert_eq!(
            v,
            vec![0., 1., 2., 3., 10., 11., 12., 13., 20., 21., 22., 23.]
        );
        assert!(hwc_to_nchw(&img, 2, 2, &Device::Cpu).is_err());
    }

    #[test]
    fn chunked_encoding_equals_one_batch() {
        let img: Vec<u8> = (0..5 * 4 * 3).map(|i| (i * 7 % 256) as u8).collect();
        let f = |x: &Tensor| x.flatten_from(1)?.sum_keepdim(1);
        let a = encode_images(&f, &img, 5, 2, 2, &Device::Cpu).unwrap();
        let b = encode_images(&f, &img, 5, 2, 5, &Device::Cpu).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.len(), 5);
    }

    #[test]
    fn an_edgemap_view_is_embedded_from_the_frames_edges() -> Result<()> {
        use zsel_node::model_files::{Manifest, Model};
        let dev = Device::Cpu;
        let model = Model::init(
            Manifest::reference(32),
            2,
            zsel_node::nn::Kernels::Stock,
            &dev,
        )?;
        let enc = model.goal_encoders[&zsel_msgs::GoalModality::Edgemap]
            .net
            .as_ref();
        let img: Vec<u8> = (0..2 * 32 * 32 * 3)
            .map(|i| ((i / 48) * 90 % 256) as u8)
            .collect();
        let pixels = hwc_to_nchw(&img, 2, 32, &dev)?;
        let edges = zsel_node::goal::edgemap::edgemap_views(&pixels)?;
        let want = enc.forward(&edges)?.to_vec2::<f32>()?;
        let seen = ViewEncoder {
            view: ReachView::Edgemap,
            encoder: enc,
        };
        assert_eq!(
            seen.embed_frames(&img, 2, 32, &dev)?.to_vec2::<f32>()?,
            want
        );
        let inputs = [pixels.get(0)?, pixels.get(1)?];
        assert_eq!(
            seen.features_inputs(&inputs, None)?
                .embedding
                .to_vec2::<f32>()?,
            want
        );
        let raw = ViewEncoder {
            view: ReachView::Image,
            encoder: enc,
        };
        assert_ne!(raw.embed_frames(&img, 2, 32, &dev)?.to_vec2::<f32>()?, want);
        Ok(())
    }
}
