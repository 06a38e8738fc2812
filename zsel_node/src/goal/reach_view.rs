//! How a reach head sees the current view: through f_G^I (`image`, the default), or, for pose
//! goals given as edgemaps, as the view's own edgemap through f_G^E (`edgemap`). A distilled
//! edgemap embedding lies far from f_G^I's embedding of the same view (exact-view retrieval is
//! weak), but the edgemap of the view where the goal was drawn is nearly the goal itself, so
//! comparing like with like keeps the head sharp.

use super::edgemap::edgemap_views;
use super::GoalEncoder;
use crate::nn::ReachFeatures;
use candle_core::{bail, Result, Tensor};
use serde::{Deserialize, Serialize};
use zsel_msgs::GoalModality;

/// The modality a reach head's view embedding lives in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReachView {
    /// The RGB view through the image-goal encoder.
    #[default]
    Image,
    /// The view's edgemap through the edgemap-goal encoder.
    Edgemap,
}

impl ReachView {
    /// The goal encoder that embeds the view.
    pub fn encoder_modality(self) -> GoalModality {
        match self {
            ReachView::Image => GoalModality::Image,
            ReachView::Edgemap => GoalModality::Edgemap,
        }
    }

    /// Embeds views `pixels` ([N, 3, H, W] RGB, 0..255) with `encoder`, the encoder of
    /// `encoder_modality`.
    pub fn embed(self, encoder: &dyn GoalEncoder, pixels: &Tensor) -> Result<Tensor> {
        encoder.forward(&self.input(pixels)?)
    }

    /// What a head sees of views `pixels`: their embeddings and, with `map_block`, the
    /// encoder's maps after that block.
    pub fn features(
        self,
        encoder: &dyn GoalEncoder,
        pixels: &Tensor,
        map_block: Option<usize>,
    ) -> Result<ReachFeatures> {
        let Some(block) = map_block else {
            return Ok(ReachFeatures::embeddings(self.embed(encoder, pixels)?));
        };
        match encoder.forward_with_map(&self.input(pixels)?, block)? {
            (embedding, Some(map)) => Ok(ReachFeatures {
                embedding,
                map: Some(map),
            }),
            (_, None) => bail!("the {} encoder has no map to compare", encoder.modality()),
        }
    }

    /// The encoder input of views `pixels`.
    fn input(self, pixels: &Tensor) -> Result<Tensor> {
        match self {
            ReachView::Image => Ok(pixels.clone()),
            ReachView::Edgemap => edgemap_views(pixels),
        }
    }
}
