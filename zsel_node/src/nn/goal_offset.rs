//! The goal-offset head: where the goal pose lies from the current view, in metres ahead and
//! metres to the left, regressed from the features the reach head compares. The image head's
//! wrong STOPs are mostly views 0.8–1.2 m *beside* the goal, looking at what it looks at, which
//! no head can tell from views just inside the 1 m success radius; a coarse guess of the side
//! lets a last-mile step walk there before the STOP (`agent::last_mile_moves`).
//!
//! Two regressors of the reach head's shape (`ahead.*`, `left.*`), fitted offline on rendered
//! views within 2 m and 75° of their goal with f_G^I frozen (`zsel_train train-goal-offset`),
//! and optionally a gate of the same shape (`gate.*`): the probability that the view faces
//! within 45° of the goal view's heading near it. The reach head also fires near the goal
//! facing away, where no view can tell where the goal is and the regressors' guesses are noise.

use anyhow::bail;

use super::reach_head::{MapGrid, ReachFeatures, ReachHead};
use candle_core::Result;
use candle_nn::VarBuilder;

/// Regressors of the goal's position seen from the view.
#[derive(Clone, Debug)]
pub struct GoalOffsetHead {
    ahead: ReachHead,
    left: ReachHead,
    gate: Option<ReachHead>,
}

impl GoalOffsetHead {
    /// Builds both regressors (and, `gated`, the gate) for `embedding_size`-wide embeddings
    /// and, with `map`, the map correlations of that grid (the reach head's they run beside).
    pub fn new(
        embedding_size: usize,
        map: Option<MapGrid>,
        gated: bool,
        vb: VarBuilder,
    ) -> Result<Self> {
        Ok(GoalOffsetHead {
            ahead: ReachHead::new(embedding_size, map, vb.pp("ahead"))?,
            left: ReachHead::new(embedding_size, map, vb.pp("left"))?,
            gate: gated
                .then(|| ReachHead::new(embedding_size, map, vb.pp("gate")))
                .transpose()?,
        })
    }

    /// Whether it has a gate.
    pub fn gated(&self) -> bool {
        self.gate.is_some()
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

    /// `offsets`, with None where the gate's probability is below `gate_from` (every row
    /// kept without a threshold). A threshold for a head without a gate is an error.
    pub fn gated_offsets(
        &self,
        view: &ReachFeatures,
        goal: &ReachFeatures,
        gate_from: Option<f32>,
    ) -> anyhow::Result<Vec<Option<[f32; 2]>>> {
        let offsets = self.offsets(view, goal)?;
        let Some(from) = gate_from else {
            return Ok(offsets.into_iter().map(Some).collect());
        };
        let Some(gate) = &self.gate else {
            bail!("a gate threshold ({from}) for a goal-offset head without a gate")
        };
        let p: Vec<f32> = gate.probabilities(view, goal)?.to_vec1()?;
        Ok(offsets
            .into_iter()
            .zip(p)
            .map(|(o, p)| (p >= from).then_some(o))
            .collect())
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
        let head = GoalOffsetHead::new(8, None, false, seeded_var_builder(&vm, 4, &dev))?;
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

    #[test]
    fn the_gate_drops_the_guesses_below_its_threshold() -> anyhow::Result<()> {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let head = GoalOffsetHead::new(8, None, true, seeded_var_builder(&vm, 4, &dev))?;
        assert!(head.gated());
        let x = |s: f64| -> Result<ReachFeatures> {
            Ok(ReachFeatures::embeddings(
                (Tensor::rand(0f32, 1., (3, 8), &dev)? + s)?,
            ))
        };
        let (view, goal) = (x(0.0)?, x(1.0)?);
        let plain: Vec<Option<[f32; 2]>> =
            head.offsets(&view, &goal)?.into_iter().map(Some).collect();
        // Without a threshold every guess counts; the gate's own output decides the rest.
        assert_eq!(head.gated_offsets(&view, &goal, None)?, plain);
        let gate = ReachHead::new(8, None, vm_prefix(&vm, "gate"))?;
        let p: Vec<f32> = gate.probabilities(&view, &goal)?.to_vec1()?;
        let from = (p[0] + p[1] + p[2]) / 3.0;
        let got = head.gated_offsets(&view, &goal, Some(from))?;
        for ((g, o), p) in got.iter().zip(&plain).zip(&p) {
            assert_eq!(*g, if *p >= from { *o } else { None }, "{p} against {from}");
        }
        assert_eq!(head.gated_offsets(&view, &goal, Some(0.0))?, plain);
        assert!(head
            .gated_offsets(&view, &goal, Some(1.01))?
            .iter()
            .all(Option::is_none));
        // A threshold needs a gate.
        let ungated =
            GoalOffsetHead::new(8, None, false, seeded_var_builder(&VarMap::new(), 4, &dev))?;
        let e = ungated.gated_offsets(&view, &goal, Some(0.5)).unwrap_err();
        assert!(e.to_string().contains("without a gate"), "{e}");
        Ok(())
    }
}
