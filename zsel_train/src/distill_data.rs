//! Distillation pairs from a bank of labelled views: for each modality, goals that describe a
//! view (its visible categories or room type as a label, a sketch or a sound of a visible
//! category, its own edgemap) and goals that do not, paired with the view's frozen f_G^I
//! embedding. Also the retrieval test (goal → matching view) on held-out houses.

use anyhow::{bail, Result};
use candle_core::Tensor;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use zsel_msgs::{GoalLabel, GoalModality, ObjectCategory};
use zsel_node::goal::GoalEncoder;
use zsel_sim_bridge::goal::{audio_goal, edgemap, EdgeParams, GoalData, GoalSplit, SketchBank};

use crate::distill::{retrieval_top1, rows_tensor, stack_inputs, DistillBatch, DistillSource};
use crate::eval::to_node_goal;
use crate::sim_views::LabelledView;

/// The labels a view matches: its visible goal categories and its room type.
pub fn view_labels(v: &LabelledView, min_fraction: f32) -> Vec<GoalLabel> {
    let mut out: Vec<GoalLabel> = ObjectCategory::ALL
        .into_iter()
        .filter(|c| v.shows(*c, min_fraction))
        .map(GoalLabel::Object)
        .collect();
    out.extend(v.room.map(GoalLabel::Room));
    out
}

/// The labels a view does not match at all: categories with no pixel in it, other room types.
pub fn labels_absent(v: &LabelledView) -> Vec<GoalLabel> {
    GoalLabel::all()
        .into_iter()
        .filter(|l| match l {
            GoalLabel::Object(c) => !v.shows_any(*c),
            GoalLabel::Room(r) => v.room != Some(*r),
        })
        .collect()
}

/// Makes a raw goal of `modality` that describes (`positive`) or does not describe view `v`;
/// `None` when the view admits no such goal (e.g. no visible category for a positive sketch).
#[allow(clippy::too_many_arguments)]
pub fn make_goal(
    modality: GoalModality,
    v: &LabelledView,
    other: &LabelledView,
    positive: bool,
    min_fraction: f32,
    split: GoalSplit,
    sketches: Option<&SketchBank>,
    res: usize,
    rng: &mut StdRng,
) -> Result<Option<GoalData>> {
    let visible: Vec<ObjectCategory> = ObjectCategory::ALL
        .into_iter()
        .filter(|c| v.shows(*c, min_fraction))
        .collect();
    let hidden: Vec<ObjectCategory> = ObjectCategory::ALL
        .into_iter()
        .filter(|c| !v.shows_any(*c))
        .collect();
    let pick_category = |rng: &mut StdRng| -> Option<ObjectCategory> {
        let pool = if positive { &visible } else { &hidden };
        (!pool.is_empty()).then(|| pool[rng.random_range(0..pool.len())])
    };
    Ok(match modality {
        GoalModality::Label => {
            let labels = view_labels(v, min_fraction);
            let pool: Vec<GoalLabel> = if positive { labels } else { labels_absent(v) };
            (!pool.is_empty()).then(|| GoalData::Label(pool[rng.random_range(0..pool.len())]))
        }
        GoalModality::Sketch => {
            let Some(bank) = sketches else {
                bail!("sketch goals need the sketch bank")
            };
            match pick_category(rng) {
                Some(c) => Some(GoalData::Sketch(bank.goal(c, split, rng)?)),
                None => None,
            }
        }
        GoalModality::Audio => {
            let distance = rng.random_range(1.0f32..10.0);
            pick_category(rng).map(|c| GoalData::Audio(audio_goal(c, split, distance, rng)))
        }
        GoalModality::Edgemap => {
            let src = if positive { v } else { other };
            let img = image::RgbImage::from_raw(res as u32, res as u32, src.rgb.clone())
                .ok_or_else(|| {
                    anyhow::anyhow!("view of {} bytes is not {res}×{res} RGB", src.rgb.len())
                })?;
            Some(GoalData::Edgemap(edgemap(
                &img,
                Some(&src.depth),
                &EdgeParams::default(),
            )))
        }
        GoalModality::Image => {
            bail!("the image modality is the distillation target, not a student")
        }
    })
}

/// Training pairs of one modality over a view bank with frozen target embeddings.
pub struct BankPairs<'a> {
    /// The modality.
    pub modality: GoalModality,
    /// The views.
    pub views: &'a [LabelledView],
    /// f_G^I of each view, `[views, 128]`.
    pub targets: &'a [Vec<f32>],
    /// The student encoder (for `prepare`).
    pub encoder: &'a dyn GoalEncoder,
    /// Sketch drawings.
    pub sketches: Option<&'a SketchBank>,
    /// Negatives per positive.
    pub negatives_per_positive: usize,
    /// Minimum covered fraction for a category to count as visible.
    pub min_fraction: f32,
    /// View side.
    pub res: usize,
    /// Randomness.
    pub rng: StdRng,
}

impl DistillSource for BankPairs<'_> {
    fn batch(&mut self, n: usize) -> Result<DistillBatch> {
        let mut inputs = Vec::with_capacity(n);
        let mut targets: Vec<&[f32]> = Vec::with_capacity(n);
        let mut positive = Vec::with_capacity(n);
        let mut tries = 0;
        while inputs.len() < n {
            tries += 1;
            if tries > 50 * n + 100 {
                bail!(
                    "{} distillation: too few views admit goals (bank of {})",
                    self.modality,
                    self.views.len()
                );
            }
            let i = self.rng.random_range(0..self.views.len());
            let j = self.rng.random_range(0..self.views.len());
            let pos = self.rng.random_range(0..=self.negatives_per_positive) == 0;
            let Some(goal) = make_goal(
                self.modality,
                &self.views[i],
                &self.views[j],
                pos,
                self.min_fraction,
                GoalSplit::Train,
                self.sketches,
                self.res,
                &mut self.rng,
            )?
            else {
                continue;
            };
            if self.modality == GoalModality::Edgemap && !pos && i == j {
                continue;
            }
            inputs.push(self.encoder.prepare(&to_node_goal(&goal)?)?);
            targets.push(&self.targets[i]);
            positive.push(pos as u32 as f32);
        }
        Ok(DistillBatch {
            inputs: stack_inputs(&inputs)?,
            targets: rows_tensor(&targets)?,
            positive: Tensor::new(positive.as_slice(), &candle_core::Device::Cpu)?,
        })
    }
}

/// Retrieval of held-out views from goals of `modality`: (top-1 accuracy, chance, queries).
/// Label queries are the 12 labels; sketch and audio queries cycle through the categories (held-out
/// drawings and clips); a label, sketch or sound retrieves any view showing its category (or
/// standing in its room type); an edgemap must retrieve exactly the view it was made from.
#[allow(clippy::too_many_arguments)]
pub fn retrieval(
    modality: GoalModality,
    encoder: &dyn GoalEncoder,
    views: &[LabelledView],
    view_embeddings: &[Vec<f32>],
    queries: usize,
    min_fraction: f32,
    sketches: Option<&SketchBank>,
    res: usize,
    seed: u64,
) -> Result<(f64, f64, usize)> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut goals: Vec<(GoalData, Vec<bool>)> = Vec::new();
    match modality {
        GoalModality::Label => {
            for label in GoalLabel::all() {
                let rel: Vec<bool> = views
                    .iter()
                    .map(|v| match label {
                        GoalLabel::Object(c) => v.shows(c, min_fraction),
                        GoalLabel::Room(r) => v.room == Some(r),
                    })
                    .collect();
                if rel.iter().any(|r| *r) {
                    goals.push((GoalData::Label(label), rel));
                }
            }
        }
        GoalModality::Sketch | GoalModality::Audio => {
            for k in 0..queries {
                let c = ObjectCategory::ALL[k % ObjectCategory::ALL.len()];
                let rel: Vec<bool> = views.iter().map(|v| v.shows(c, min_fraction)).collect();
                if !rel.iter().any(|r| *r) {
                    continue;
                }
                let goal = if modality == GoalModality::Sketch {
                    let Some(bank) = sketches else {
                        bail!("sketch retrieval needs the sketch bank")
                    };
                    GoalData::Sketch(bank.goal(c, GoalSplit::Test, &mut rng)?)
                } else {
                    GoalData::Audio(audio_goal(
                        c,
                        GoalSplit::Test,
                        rng.random_range(1.0f32..10.0),
                        &mut rng,
                    ))
                };
                goals.push((goal, rel));
            }
        }
        GoalModality::Edgemap => {
            for _ in 0..queries {
                let i = rng.random_range(0..views.len());
                if let Some(goal) = make_goal(
                    modality,
                    &views[i],
                    &views[i],
                    true,
                    min_fraction,
                    GoalSplit::Test,
                    None,
                    res,
                    &mut rng,
                )? {
                    goals.push((goal, (0..views.len()).map(|k| k == i).collect()));
                }
            }
        }
        GoalModality::Image => bail!("retrieval is measured for the distilled modalities"),
    }
    let mut q_emb = Vec::with_capacity(goals.len());
    let mut relevant = Vec::with_capacity(goals.len());
    for (goal, rel) in goals {
        let e = encoder
            .forward(&encoder.prepare(&to_node_goal(&goal)?)?.unsqueeze(0)?)?
            .detach();
        q_emb.push(e.flatten_all()?.to_vec1::<f32>()?);
        relevant.push(rel);
    }
    let (acc, chance) = retrieval_top1(&q_emb, view_embeddings, &relevant)?;
    Ok((acc, chance, q_emb.len()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use zsel_msgs::RoomType;
    use zsel_sim_bridge::scene::Pose;

    fn view(fractions: [f32; 6], room: Option<RoomType>) -> LabelledView {
        LabelledView {
            scene_seed: 0,
            pose: Pose::new(0.0, 0.0, 0.0),
            rgb: vec![0; 32 * 32 * 3],
            depth: vec![1.0; 32 * 32],
            category_fraction: fractions,
            room,
        }
    }

    #[test]
    fn positives_describe_the_view_and_negatives_do_not() {
        // A bed covering 20 %, a sliver of chair (below the threshold), in a bedroom.
        let v = view([0.2, 0.001, 0.0, 0.0, 0.0, 0.0], Some(RoomType::Bedroom));
        let other = view([0.0; 6], Some(RoomType::Kitchen));
        let mut rng = StdRng::seed_from_u64(1);
        for _ in 0..50 {
            let Some(GoalData::Label(p)) = make_goal(
                GoalModality::Label,
                &v,
                &other,
                true,
                0.01,
                GoalSplit::Train,
                None,
                32,
                &mut rng,
            )
            .unwrap() else {
                panic!("no positive label")
            };
            assert!(
                p == GoalLabel::Object(ObjectCategory::Bed)
                    || p == GoalLabel::Room(RoomType::Bedroom),
                "{p}"
            );
            let Some(GoalData::Label(n)) = make_goal(
                GoalModality::Label,
                &v,
                &other,
                false,
                0.01,
                GoalSplit::Train,
                None,
                32,
                &mut rng,
            )
            .unwrap() else {
                panic!("no negative label")
            };
            // Neither the bed, the partly visible chair, nor the bedroom is a negative.
            assert!(
                ![
                    GoalLabel::Object(ObjectCategory::Bed),
                    GoalLabel::Object(ObjectCategory::Chair),
                    GoalLabel::Room(RoomType::Bedroom)
                ]
                .contains(&n),
                "{n}"
            );
        }
        assert_eq!(labels_absent(&v).len(), 12 - 3);
        // Audio negatives are of categories with no pixel in view.
        let hits = (0..20)
            .filter_map(|_| {
                make_goal(
                    GoalModality::Audio,
                    &v,
                    &other,
                    false,
                    0.01,
                    GoalSplit::Train,
                    None,
                    32,
                    &mut rng,
                )
                .unwrap()
            })
            .count();
        assert_eq!(hits, 20);
    }
}
