//! Distillation pairs against category prototypes, for goals that name a category (sketch,
//! audio): the target of a goal of category c is the frozen label encoder's embedding f_G^L(c)
//! instead of f_G^I of one view showing c. f_G^L was itself distilled onto f_G^I (Eq. 3), so
//! f_G^L(c) is where f_G^I puts views of c on average: the same space, without the noise of a
//! single view that shows c among other things. Negatives pair the goal with another
//! category's prototype. Training drawings and clips only.

use anyhow::{bail, Result};
use candle_core::Tensor;
use rand::rngs::StdRng;
use rand::Rng;
use zsel_msgs::{GoalLabel, GoalModality, ObjectCategory};
use zsel_node::goal::{Goal, GoalEncoder};
use zsel_sim_bridge::goal::{audio_goal, GoalData, GoalSplit, SketchBank};

use crate::distill::{rows_tensor, stack_inputs, DistillBatch, DistillSource};
use crate::eval::to_node_goal;

/// f_G^L of every object category, in `ObjectCategory::ALL` order.
pub fn label_prototypes(label_encoder: &dyn GoalEncoder) -> Result<Vec<Vec<f32>>> {
    if label_encoder.modality() != GoalModality::Label {
        bail!(
            "prototypes come from the label encoder, not the {} one",
            label_encoder.modality()
        )
    }
    let inputs: Vec<Tensor> = ObjectCategory::ALL
        .iter()
        .map(|c| label_encoder.prepare(&Goal::Label(GoalLabel::Object(*c).name().into())))
        .collect::<Result<_>>()?;
    let y = label_encoder.forward(&stack_inputs(&inputs)?)?;
    Ok(y.to_vec2::<f32>()?)
}

/// Category goals of one modality paired with category prototypes.
pub struct PrototypePairs<'a> {
    /// Sketch or audio.
    pub modality: GoalModality,
    /// f_G^L per category (`label_prototypes`).
    pub prototypes: &'a [Vec<f32>],
    /// The student encoder (for `prepare`).
    pub encoder: &'a dyn GoalEncoder,
    /// Sketch drawings (sketch goals).
    pub sketches: Option<&'a SketchBank>,
    /// Negatives per positive.
    pub negatives_per_positive: usize,
    /// Randomness.
    pub rng: StdRng,
}

/// A goal of `modality` (sketch or audio) naming `category`, from `split`'s drawings or clips.
fn category_goal(
    modality: GoalModality,
    category: ObjectCategory,
    split: GoalSplit,
    sketches: Option<&SketchBank>,
    rng: &mut StdRng,
) -> Result<GoalData> {
    Ok(match modality {
        GoalModality::Sketch => match sketches {
            Some(bank) => GoalData::Sketch(bank.goal(category, split, rng)?),
            None => bail!("sketch goals need the sketch bank"),
        },
        GoalModality::Audio => {
            let distance = rng.random_range(1.0f32..10.0);
            GoalData::Audio(audio_goal(category, split, distance, rng))
        }
        m => bail!("prototype pairs are for sketch and audio goals, not {m}"),
    })
}

impl PrototypePairs<'_> {
    /// One pair: a training goal, its category and the category whose prototype it is paired
    /// with (its own for a positive).
    fn draw(&mut self) -> Result<(GoalData, usize, usize)> {
        let k = ObjectCategory::ALL.len();
        let c = self.rng.random_range(0..k);
        let pos = self.rng.random_range(0..=self.negatives_per_positive) == 0;
        let t = if pos {
            c
        } else {
            (c + self.rng.random_range(1..k)) % k
        };
        let goal = category_goal(
            self.modality,
            ObjectCategory::ALL[c],
            GoalSplit::Train,
            self.sketches,
            &mut self.rng,
        )?;
        Ok((goal, c, t))
    }
}

impl DistillSource for PrototypePairs<'_> {
    fn batch(&mut self, n: usize) -> Result<DistillBatch> {
        let k = ObjectCategory::ALL.len();
        if self.prototypes.len() != k {
            bail!("{} prototypes for {k} categories", self.prototypes.len())
        }
        let mut inputs = Vec::with_capacity(n);
        let mut targets: Vec<&[f32]> = Vec::with_capacity(n);
        let mut positive = Vec::with_capacity(n);
        for _ in 0..n {
            let (goal, c, t) = self.draw()?;
            inputs.push(self.encoder.prepare(&to_node_goal(&goal)?)?);
            targets.push(&self.prototypes[t]);
            positive.push((c == t) as u32 as f32);
        }
        Ok(DistillBatch {
            inputs: stack_inputs(&inputs)?,
            targets: rows_tensor(&targets)?,
            positive: Tensor::new(positive.as_slice(), &candle_core::Device::Cpu)?,
        })
    }
}

/// Share of `split` goals of every category whose embedding is nearest (cosine) to their own
/// category's prototype: `rounds` goals per category.
pub fn prototype_accuracy(
    modality: GoalModality,
    encoder: &dyn GoalEncoder,
    prototypes: &[Vec<f32>],
    sketches: Option<&SketchBank>,
    split: GoalSplit,
    rounds: usize,
    rng: &mut StdRng,
) -> Result<f64> {
    let unit = |v: &[f32]| -> Vec<f32> {
        let n = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-8);
        v.iter().map(|x| x / n).collect()
    };
    let protos: Vec<Vec<f32>> = prototypes.iter().map(|p| unit(p)).collect();
    let (mut hits, mut total) = (0usize, 0usize);
    for (ci, c) in ObjectCategory::ALL.into_iter().enumerate() {
        let mut inputs = Vec::with_capacity(rounds);
        for _ in 0..rounds {
            let goal = category_goal(modality, c, split, sketches, rng)?;
            inputs.push(encoder.prepare(&to_node_goal(&goal)?)?);
        }
        for row in encoder.forward(&stack_inputs(&inputs)?)?.to_vec2::<f32>()? {
            let u = unit(&row);
            let best = (0..protos.len())
                .map(|j| (j, protos[j].iter().zip(&u).map(|(a, b)| a * b).sum::<f32>()))
                .fold((0, f32::MIN), |b, x| if x.1 > b.1 { x } else { b })
                .0;
            hits += (best == ci) as usize;
            total += 1;
        }
    }
    Ok(hits as f64 / total.max(1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use zsel_node::model_files::{Manifest, Model};
    use zsel_node::nn::Kernels;

    #[test]
    fn pairs_are_positive_exactly_on_their_own_categorys_prototype() -> Result<()> {
        let dev = candle_core::Device::Cpu;
        let model = Model::init(Manifest::reference(32), 3, Kernels::Stock, &dev)?;
        let label = model.goal_encoders[&GoalModality::Label].net.as_ref();
        let audio = model.goal_encoders[&GoalModality::Audio].net.as_ref();
        let prototypes = label_prototypes(label)?;
        assert_eq!(prototypes.len(), ObjectCategory::ALL.len());
        assert!(
            label_prototypes(audio).is_err(),
            "prototypes come from labels only"
        );
        let mut pairs = PrototypePairs {
            modality: GoalModality::Audio,
            prototypes: &prototypes,
            encoder: audio,
            sketches: None,
            negatives_per_positive: 1,
            rng: StdRng::seed_from_u64(5),
        };
        let (mut pos, mut cats) = (0, std::collections::HashSet::new());
        for _ in 0..200 {
            let (goal, c, t) = pairs.draw()?;
            assert!(matches!(goal, GoalData::Audio(_)));
            assert!(t < prototypes.len());
            pos += (c == t) as usize;
            cats.insert(c);
        }
        assert_eq!(
            cats.len(),
            ObjectCategory::ALL.len(),
            "every category is drawn"
        );
        assert!((70..130).contains(&pos), "about half are positives: {pos}");
        let b = pairs.batch(8)?;
        assert_eq!(b.targets.dims(), &[8, prototypes[0].len()]);
        assert_eq!(b.positive.dims(), &[8]);
        // Sketch goals need drawings; image goals are no category goals.
        pairs.modality = GoalModality::Sketch;
        assert!(pairs.draw().is_err());
        pairs.modality = GoalModality::Image;
        assert!(pairs.draw().is_err());
        Ok(())
    }
}
