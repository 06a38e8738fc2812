//! The reach head: a frame-wise classifier of "a STOP here would succeed" from the current view
//! and the goal, both in the image-goal space: the view is embedded by f_G^I (not f_O, which
//! the policy's training moved away from that space), the goal by its modality's encoder. The
//! imitation policy learns STOP from a few percent of its labels and stays unsure near goals;
//! this head is trained offline on rendered (goal view, nearby view) pairs of many thousands of
//! distinct goals with f_G^I frozen, so it works zero-shot with every goal encoder distilled into
//! f_G^I's space. When the decoding says so, STOP comes from it instead of from the policy.

//!
//! A head may also see *where* things are: the cosine similarity of every cell of the goal's
//! map after one backbone block (the third by default) with every cell of the view's
//! (`map_correlation`). Near misses — views 1–2.5 m
//! from the goal facing its way, where an embedding-only head STOPs wrongly — show the same
//! things at other places and scales, which the two embeddings alone hardly tell apart.

use super::layers::linear;
use candle_core::{bail, Result, Tensor, D};
use candle_nn::{Module, VarBuilder};

/// Widths of the two hidden layers.
pub const REACH_HIDDEN: [usize; 2] = [256, 128];

/// Map correlations are cosines in [-1, 1]; scaled so their spread matches the other inputs'.
const CORRELATION_SCALE: f64 = 4.0;

/// The backbone block whose map a map-comparing head reads where its manifest names none.
pub const DEFAULT_MAP_BLOCK: usize = 3;

/// The map a head compares: after which backbone block, and how many cells it has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MapGrid {
    /// The block (counted from 1) whose output map is compared.
    pub block: usize,
    /// Cells of that map (H·W).
    pub cells: usize,
}

/// What a reach head compares, for views or goals: embeddings [N, E] and, for a head that sees
/// maps, the encoder's maps [N, C, H, W] after the head's block.
#[derive(Clone, Debug)]
pub struct ReachFeatures {
    /// Embeddings [N, E].
    pub embedding: Tensor,
    /// Maps [N, C, H, W] (None for a head without maps).
    pub map: Option<Tensor>,
}

impl ReachFeatures {
    /// Embeddings only.
    pub fn embeddings(embedding: Tensor) -> Self {
        ReachFeatures {
            embedding,
            map: None,
        }
    }

    /// Rows `idx` of both.
    pub fn rows(&self, idx: &Tensor) -> Result<Self> {
        Ok(ReachFeatures {
            embedding: self.embedding.index_select(idx, 0)?,
            map: self
                .map
                .as_ref()
                .map(|m| m.index_select(idx, 0))
                .transpose()?,
        })
    }
}

/// The cosine similarity of every goal cell with every view cell, maps [N, C, H, W] →
/// [N, (H·W)²] (goal cell major).
pub fn map_correlation(view_map: &Tensor, goal_map: &Tensor) -> Result<Tensor> {
    if view_map.dims() != goal_map.dims() || view_map.dims().len() != 4 {
        bail!(
            "map correlation: view {:?} and goal {:?} maps must both be [N, C, H, W]",
            view_map.dims(),
            goal_map.dims()
        )
    }
    let unit = |m: &Tensor| -> Result<Tensor> {
        let m = m.flatten_from(2)?; // [N, C, cells]
        m.broadcast_div(&(m.sqr()?.sum_keepdim(1)?.sqrt()? + 1e-6)?)
    };
    let (v, g) = (unit(view_map)?, unit(goal_map)?);
    g.transpose(1, 2)?
        .contiguous()?
        .matmul(&v.contiguous()?)?
        .flatten_from(1)
}

/// MLP over [obs, goal, E · unit obs ⊙ unit goal, |obs − goal|] (and, with maps, the map
/// correlation) → one logit.
#[derive(Clone, Debug)]
pub struct ReachHead {
    embedding_size: usize,
    map: Option<MapGrid>,
    l1: candle_nn::Linear,
    l2: candle_nn::Linear,
    out: candle_nn::Linear,
}

impl ReachHead {
    /// Builds the head for `embedding_size`-wide embeddings and, with `map`, maps of that
    /// grid; tensors `l1.*`, `l2.*`, `out.*`.
    pub fn new(embedding_size: usize, map: Option<MapGrid>, vb: VarBuilder) -> Result<Self> {
        let inputs = 4 * embedding_size + map.map_or(0, |g| g.cells * g.cells);
        Ok(ReachHead {
            embedding_size,
            map,
            l1: linear(inputs, REACH_HIDDEN[0], vb.pp("l1"))?,
            l2: linear(REACH_HIDDEN[0], REACH_HIDDEN[1], vb.pp("l2"))?,
            out: linear(REACH_HIDDEN[1], 1, vb.pp("out"))?,
        })
    }

    /// Whether it compares maps as well as embeddings.
    pub fn sees_maps(&self) -> bool {
        self.map.is_some()
    }

    /// The block whose maps it compares (None: it compares embeddings only).
    pub fn map_block(&self) -> Option<usize> {
        self.map.map(|g| g.block)
    }

    /// Logits [N] for views and goals.
    pub fn logits(&self, view: &ReachFeatures, goal: &ReachFeatures) -> Result<Tensor> {
        let correlation = match (self.sees_maps(), &view.map, &goal.map) {
            (false, _, _) => None,
            (true, Some(v), Some(g)) => Some(map_correlation(v, g)?),
            (true, _, _) => {
                bail!("this reach head compares maps: give it the view's and the goal's")
            }
        };
        self.logits_parts(&view.embedding, &goal.embedding, correlation.as_ref())
    }

    /// Logits [N] from the view's embedding `obs` and the `goal` embedding, both [N, E], and
    /// for a head with maps their `map_correlation` (training precomputes it).
    pub fn logits_parts(
        &self,
        obs: &Tensor,
        goal: &Tensor,
        correlation: Option<&Tensor>,
    ) -> Result<Tensor> {
        let e = self.embedding_size;
        if obs.dims() != goal.dims() || obs.dims().len() != 2 || obs.dim(1)? != e {
            bail!(
                "reach head: obs {:?} and goal {:?} must both be [N, {e}]",
                obs.dims(),
                goal.dims()
            )
        }
        let unit = |x: &Tensor| -> Result<Tensor> {
            x.broadcast_div(&(x.sqr()?.sum_keepdim(D::Minus1)?.sqrt()? + 1e-6)?)
        };
        let matched = ((unit(obs)? * unit(goal)?)? * e as f64)?;
        let diff = (obs - goal)?.abs()?;
        let mut parts = vec![obs.clone(), goal.clone(), matched, diff];
        let cells = self.map.map_or(0, |g| g.cells);
        let k = cells * cells;
        match correlation {
            None if k == 0 => {}
            Some(c) if k > 0 && c.dims() == [obs.dim(0)?, k] => {
                parts.push((c * CORRELATION_SCALE)?)
            }
            c => bail!(
                "reach head with {cells} map cells got a correlation of {:?}",
                c.map(|c| c.dims().to_vec())
            ),
        }
        let x = Tensor::cat(&parts, 1)?;
        let x = self.l1.forward(&x)?.relu()?;
        let x = self.l2.forward(&x)?.relu()?;
        self.out.forward(&x)?.squeeze(1)
    }

    /// Probabilities [N] that a STOP here succeeds.
    pub fn probabilities(&self, view: &ReachFeatures, goal: &ReachFeatures) -> Result<Tensor> {
        candle_nn::ops::sigmoid(&self.logits(view, goal)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded_var_builder;
    use candle_core::Device;
    use candle_nn::VarMap;

    #[test]
    fn gives_one_probability_per_row_and_rejects_mismatched_shapes() -> Result<()> {
        let vm = VarMap::new();
        let head = ReachHead::new(8, None, seeded_var_builder(&vm, 1, &Device::Cpu))?;
        let obs = Tensor::rand(0f32, 1., (3, 8), &Device::Cpu)?;
        let goal = Tensor::rand(0f32, 1., (3, 8), &Device::Cpu)?;
        let f = |x: &Tensor| ReachFeatures::embeddings(x.clone());
        let p: Vec<f32> = head.probabilities(&f(&obs), &f(&goal))?.to_vec1()?;
        assert_eq!(p.len(), 3);
        assert!(p.iter().all(|v| (0.0..=1.0).contains(v)));
        assert!(head.logits(&f(&obs), &f(&goal.narrow(0, 0, 2)?)).is_err());
        assert!(head
            .logits(&f(&obs.narrow(1, 0, 4)?), &f(&goal.narrow(1, 0, 4)?))
            .is_err());
        Ok(())
    }

    #[test]
    fn map_correlation_is_one_where_a_cell_matches_itself() -> Result<()> {
        let dev = Device::Cpu;
        let map = Tensor::rand(0f32, 1., (2, 5, 2, 2), &dev)?;
        let c: Vec<Vec<f32>> = map_correlation(&map, &map)?.to_vec2()?;
        assert_eq!(c[0].len(), 16);
        for row in &c {
            for cell in 0..4 {
                assert!((row[cell * 4 + cell] - 1.0).abs() < 1e-4, "{row:?}");
            }
            assert!(row.iter().all(|v| *v <= 1.0 + 1e-4));
        }
        // Goal cell major: goal cell 1 against view cell 2 is entry 1·4 + 2.
        let shifted = Tensor::cat(&[map.narrow(3, 1, 1)?, map.narrow(3, 0, 1)?], 3)?;
        let c: Vec<Vec<f32>> = map_correlation(&shifted, &map)?.to_vec2()?;
        assert!((c[0][4] - 1.0).abs() < 1e-4, "{:?}", c[0]);
        assert!(map_correlation(&map, &map.narrow(0, 0, 1)?).is_err());
        Ok(())
    }

    #[test]
    fn a_map_head_needs_both_maps_and_a_plain_head_ignores_them() -> Result<()> {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let grid = MapGrid { block: 3, cells: 4 };
        let head = ReachHead::new(8, Some(grid), seeded_var_builder(&vm, 2, &dev))?;
        assert_eq!(head.map_block(), Some(3));
        assert!(head.sees_maps());
        let emb = Tensor::rand(0f32, 1., (3, 8), &dev)?;
        let map = Tensor::rand(0f32, 1., (3, 6, 2, 2), &dev)?;
        let with = ReachFeatures {
            embedding: emb.clone(),
            map: Some(map),
        };
        let without = ReachFeatures::embeddings(emb);
        assert_eq!(head.probabilities(&with, &with)?.dims(), &[3]);
        assert!(head.probabilities(&with, &without).is_err());
        let plain = ReachHead::new(8, None, seeded_var_builder(&VarMap::new(), 2, &dev))?;
        let a: Vec<f32> = plain.probabilities(&with, &with)?.to_vec1()?;
        let b: Vec<f32> = plain.probabilities(&without, &without)?.to_vec1()?;
        assert_eq!(a, b);
        Ok(())
    }
}
