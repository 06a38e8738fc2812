//! How a reach head sees the current view: through f_G^I (`image`, the default), or, for pose
//! goals given as edgemaps, as the view's own edgemap through f_G^E (`edgemap`). A distilled
//! edgemap embedding lies far from f_G^I's embedding of the same view (exact-view retrieval is
//! weak), but the edgemap of the view where the goal was drawn is nearly the goal itself, so
//! comparing like with like keeps the head sharp.

use super::edgemap::edgemap_views;
use super::GoalEncoder;
use candle_core::{Result, Tensor};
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
        match self {
            ReachView::Image => encoder.forward(pixels),
            ReachView::Edgemap => encoder.forward(&edgemap_views(pixels)?),
        }
    }
}
