//! The goal-offset head: where the goal pose lies from the current view, in metres ahead and
//! metres to the left, regressed from the features the reach head compares. The image head's
//! wrong STOPs are mostly views 0.8–1.2 m *beside* the goal, looking at what it looks at, which
//! no head can tell from views just inside the 1 m success radius; a coarse guess of the side
//! lets a last-mile step walk there before the STOP (`agent::last_mile_moves`).
//!
//! Two regressors of the reach head's shape (`ahead.*`, `left.*`), fitted offline on rendered
//! views within 2 m and 75° of their goal with f_G^I frozen (`zsel_train train-goal-offset`).

use super::reach_head::{MapGrid, ReachFeatures, ReachHead};
use candle_core::Result;
use candle_nn::VarBuilder;

/// Regressors of the goal's position seen from the view.
#[derive(Clone, Debug)]
pub struct GoalOffsetHead {
    ahead: ReachHead,
    left: ReachHead,
}

impl GoalOffsetHead {
    /// Builds both regressors for `embedding_size`-wide embeddings and, with `map`, the map
    /// correlations of that grid (the reach head's they run beside).
    pub fn new(embedding_size: usize, map: Option<MapGrid>, vb: VarBuilder) -> Result<Self> {
        Ok(GoalOffsetHead {
            ahead: ReachHead::new(embedding_size, map, vb.pp("ahead"))?,
            left: ReachHead::new(embedding_size, map, vb.pp("left"))?,
        })
    }

    /// The block whose maps it compares (None: embeddings only).
    pub fn map_block(&self) -> Option<usize> {
        self.ahead.map_block()
    }

    /// [metres ahead, metres to the left] of the goal, one pair per row of `view` and `goal`.
    pub fn offsets(&self, view: &ReachFeatures, goal: &ReachFeatures) -> Result<Vec<[f32; 2]>> {
        let column = |h: &ReachHead| -> Result<Vec<f32>> { h.logits(view, goal)?.to_vec1() };
        let (ahead, left) = (column(&self.ahead)?, column(&self.left)?);
        Ok(ahead.into_iter().zip(left).map(|(a, l)| [a, l]).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded_var_builder;
    use candle_core::Device;
    use candle_core::{DType, Tensor};
    use candle_nn::VarMap;

    /// The variables of `vm` under `prefix`, as a builder reading them back.
    fn vm_prefix(vm: &VarMap, prefix: &str) -> VarBuilder<'static> {
        VarBuilder::from_varmap(vm, DType::F32, &Device::Cpu).pp(prefix)
    }

    #[test]
    fn gives_an_ahead_and_a_left_per_row_from_its_two_regressors() -> Result<()> {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let head = GoalOffsetHead::new(8, None, seeded_var_builder(&vm, 4, &dev))?;
        let names: Vec<String> = vm.data().lock().unwrap().keys().cloned().collect();
        assert!(names.iter().any(|n| n.starts_with("ahead.l1")), "{names:?}");
        assert!(names.iter().any(|n| n.starts_with("left.out")), "{names:?}");
        let f = |s: u64| -> Result<ReachFeatures> {
            let x = Tensor::rand(0f32, 1., (3, 8), &dev)?;
            Ok(ReachFeatures::embeddings((x + s as f64)?))
        };
        let (view, goal) = (f(0)?, f(1)?);
        let got = head.offsets(&view, &goal)?;
        assert_eq!(got.len(), 3);
        let ahead = ReachHead::new(8, None, vm_prefix(&vm, "ahead"))?;
        let want: Vec<f32> = ahead.logits(&view, &goal)?.to_vec1()?;
        for (o, w) in got.iter().zip(&want) {
            assert_eq!(o[0], *w);
        }
        // The two regressors are different networks.
        assert!(got.iter().any(|[a, l]| (a - l).abs() > 1e-6), "{got:?}");
        Ok(())
    }
}
