//! The goal locator: where the goal pose lies from the current view (metres ahead, metres to
//! the left), how the view is turned from the goal view, and whether it faces the goal view's
//! way — from the first backbone block's maps of both views (f_G^I's, frozen).
//!
//! The goal-offset head regresses the offsets from what the reach head compares: embeddings
//! and cosines between the two views' coarse cells. Those features were trained to match
//! views across places and headings, so they keep little of the geometry; within 3 m of the
//! goal its guesses are off by most of the distance (`train-goal-offset` and
//! `train-goal-locator` score them on the same kind of held-out views). The locator instead compares both 16×16 maps (at 64²) as optical-flow networks
//! do, by their cost volume: at every view cell, the cosine with the goal cell a few cells to
//! either side and above or below. Turns shift the view sideways and distance along the view
//! spreads it out from the centre, so both read as patterns of displacements; an MLP reads
//! them, with where things sit down the rows of each view (`pair_features`). A few
//! convolutions over the maps and the full volume learnt too slowly on two cores (120 views/s,
//! session 26). Trained so far, it places the goal no better than the head (a median 1.54 m
//! off at 1.94 m): f_G^I's maps keep what stays the same when the camera moves.

use candle_core::{bail, Result, Tensor, D};
use candle_nn::{Module, VarBuilder};

use super::layers::linear;

/// The backbone block whose maps it compares (16×16 at 64²).
pub const LOCATOR_MAP_BLOCK: usize = 1;
/// Outputs per pair: ahead (m), left (m), sin and cos of the view's turn from the goal view,
/// and the logit of "faces within 45° of the goal view".
pub const LOCATOR_OUTPUTS: usize = 5;
/// Widths of its hidden layers.
const HIDDEN: [usize; 2] = [256, 128];
/// The cost volume's horizontal displacements: −`MAX_DX`..=`MAX_DX` cells (5.6° each at 16
/// cells over 90°) …
pub const MAX_DX: usize = 7;
/// … and vertical ones.
pub const MAX_DY: usize = 1;
/// Cosines are in [-1, 1]; scaled so their spread matches the maps'.
const COST_SCALE: f64 = 4.0;

/// Displacements in the cost volume.
pub const fn cost_channels() -> usize {
    (2 * MAX_DX + 1) * (2 * MAX_DY + 1)
}

/// The cost volume of maps [N, C, H, W]: channel (dy, dx) at view cell (y, x) is the cosine
/// of the view's cell with the goal's cell (y + dy, x + dx) (0 outside the map) →
/// [N, `cost_channels()`, H, W].
pub fn cost_volume(view_map: &Tensor, goal_map: &Tensor) -> Result<Tensor> {
    // Centred per channel first: the maps are ReLU outputs, and uncentred every cell is like
    // every other (and most like the one at the same place in the other view, whatever the
    // turn: floors are low and ceilings high in every view).
    let unit = |m: &Tensor| -> Result<Tensor> {
        let m = m.broadcast_sub(&m.mean_keepdim(3)?.mean_keepdim(2)?)?;
        m.broadcast_div(&(m.sqr()?.sum_keepdim(1)?.sqrt()? + 1e-6)?)
    };
    let (v, g) = (unit(view_map)?, unit(goal_map)?);
    let (_, _, h, w) = v.dims4()?;
    let g = g
        .pad_with_zeros(2, MAX_DY, MAX_DY)?
        .pad_with_zeros(3, MAX_DX, MAX_DX)?;
    let mut out = Vec::with_capacity(cost_channels());
    for dy in 0..=2 * MAX_DY {
        for dx in 0..=2 * MAX_DX {
            let shifted = g.narrow(2, dy, h)?.narrow(3, dx, w)?;
            out.push((&v * &shifted)?.sum_keepdim(1)?);
        }
    }
    Tensor::cat(&out, 1)? * COST_SCALE
}

/// What the locator says about one view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Location {
    /// [metres ahead, metres to the left] of the goal pose.
    pub offset: [f32; 2],
    /// The view's heading minus the goal view's (radians, −π..π).
    pub turn: f32,
    /// Probability that the view faces within 45° of the goal view.
    pub facing: f32,
}

impl Location {
    /// One per row of raw outputs [N, `LOCATOR_OUTPUTS`].
    pub fn of_outputs(out: &Tensor) -> Result<Vec<Location>> {
        let facing = candle_nn::ops::sigmoid(&out.narrow(D::Minus1, 4, 1)?)?;
        let rows: Vec<Vec<f32>> = Tensor::cat(&[out.narrow(D::Minus1, 0, 4)?, facing], 1)?
            .to_dtype(candle_core::DType::F32)?
            .to_vec2()?;
        Ok(rows
            .into_iter()
            .map(|r| Location {
                offset: [r[0], r[1]],
                turn: r[2].atan2(r[3]),
                facing: r[4],
            })
            .collect())
    }
}

/// An MLP over `pair_features` → `LOCATOR_OUTPUTS`.
#[derive(Clone, Debug)]
pub struct GoalLocator {
    channels: usize,
    side: usize,
    hidden: Vec<candle_nn::Linear>,
    out: candle_nn::Linear,
}

/// Horizontal bands the cost volume is averaged over (rows within a band are alike: a turn
/// shifts every row the same, and distance spreads each row out from the centre).
pub const BANDS: usize = 4;

/// How many `pair_features` maps of `channels` × `side` × `side` give.
pub fn pair_feature_count(channels: usize, side: usize) -> usize {
    cost_channels() * BANDS * side + 2 * channels * side
}

/// What the locator's MLP reads of view and goal maps [N, C, side, side]: their cost volume
/// averaged over `BANDS` bands of rows (each displacement at each column: where things moved
/// to and how much they spread), and each map averaged over its columns (each channel down
/// the rows: where the floor meets the wall says how far the wall is) → [N,
/// `pair_feature_count`]. No parameters, so training computes it once per pair.
pub fn pair_features(view_map: &Tensor, goal_map: &Tensor) -> Result<Tensor> {
    let (n, _, h, w) = view_map.dims4()?;
    if !h.is_multiple_of(BANDS) {
        bail!("maps of {h} rows cannot be split into {BANDS} bands")
    }
    let cost = cost_volume(view_map, goal_map)?
        .reshape((n, cost_channels(), BANDS, h / BANDS, w))?
        .mean(3)?
        .flatten_from(1)?;
    let rows = |m: &Tensor| -> Result<Tensor> { m.mean(3)?.flatten_from(1) };
    Tensor::cat(&[cost, rows(view_map)?, rows(goal_map)?], 1)
}

impl GoalLocator {
    /// Builds it for maps of `channels` × `side` × `side` (side divisible by `BANDS`); tensors
    /// `hidden1.*`, `hidden2.*`, `out.*`.
    pub fn new(channels: usize, side: usize, vb: VarBuilder) -> Result<Self> {
        if side == 0 || !side.is_multiple_of(BANDS) {
            bail!("the goal locator needs maps whose side is a multiple of {BANDS}, not {side}")
        }
        let mut hidden = Vec::new();
        let mut from = pair_feature_count(channels, side);
        for (i, &to) in HIDDEN.iter().enumerate() {
            hidden.push(linear(from, to, vb.pp(format!("hidden{}", i + 1)))?);
            from = to;
        }
        Ok(GoalLocator {
            channels,
            side,
            hidden,
            out: linear(from, LOCATOR_OUTPUTS, vb.pp("out"))?,
        })
    }

    /// Raw outputs [N, `LOCATOR_OUTPUTS`] for `pair_features` [N, F].
    pub fn forward_features(&self, features: &Tensor) -> Result<Tensor> {
        let mut x = features.clone();
        for layer in &self.hidden {
            x = layer.forward(&x)?.relu()?;
        }
        self.out.forward(&x)
    }

    /// Raw outputs [N, `LOCATOR_OUTPUTS`] for view and goal maps, both [N, C, side, side].
    pub fn forward(&self, view_map: &Tensor, goal_map: &Tensor) -> Result<Tensor> {
        let want = [self.channels, self.side, self.side];
        for (what, m) in [("view", view_map), ("goal", goal_map)] {
            if m.dims().len() != 4 || m.dims()[1..] != want {
                bail!(
                    "the goal locator compares [N, {}, {}, {}] maps; the {what} map is {:?}",
                    want[0],
                    want[1],
                    want[2],
                    m.dims()
                )
            }
        }
        self.forward_features(&pair_features(view_map, goal_map)?)
    }

    /// The offset of a single view and goal (maps [1, C, side, side]), None where its facing
    /// probability is below `gate_from` (kept without a threshold): what the decoding walks by.
    pub fn gated_offset(
        &self,
        view_map: &Tensor,
        goal_map: &Tensor,
        gate_from: Option<f32>,
    ) -> Result<Option<[f32; 2]>> {
        let Some(here) = self.locate(view_map, goal_map)?.first().copied() else {
            bail!("the goal locator was given no view")
        };
        Ok(gate_from
            .is_none_or(|from| here.facing >= from)
            .then_some(here.offset))
    }

    /// One `Location` per row of the maps.
    pub fn locate(&self, view_map: &Tensor, goal_map: &Tensor) -> Result<Vec<Location>> {
        Location::of_outputs(&self.forward(view_map, goal_map)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded_var_builder;
    use candle_core::Device;
    use candle_nn::VarMap;

    #[test]
    fn the_cost_volume_finds_a_shifted_map_at_its_shift() -> Result<()> {
        let dev = Device::Cpu;
        let g = Tensor::randn(0f32, 1.0, (1, 16, 6, 12), &dev)?;
        // The view is the goal moved 2 cells to the right: view (y, x) = goal (y, x − 2).
        let v = Tensor::cat(&[&g.narrow(3, 0, 2)?, &g.narrow(3, 0, 10)?], 3)?;
        let c = cost_volume(&v, &g)?;
        assert_eq!(c.dims(), &[1, cost_channels(), 6, 12]);
        // dy = 0, dx = −2 is channel MAX_DY·(2·MAX_DX + 1) + MAX_DX − 2.
        let want = MAX_DY * (2 * MAX_DX + 1) + MAX_DX - 2;
        let best: Vec<u32> = c.narrow(3, 4, 8)?.argmax(1)?.flatten_all()?.to_vec1()?;
        assert!(best.iter().all(|&b| b as usize == want), "{best:?}");
        let top = c
            .narrow(1, want, 1)?
            .narrow(3, 4, 8)?
            .min_all()?
            .to_scalar::<f32>()?;
        // Nearly 1 (×scale): centring each map on its own mean moves the cosines a little.
        assert!((top - COST_SCALE as f32).abs() < 0.05, "{top}");
        Ok(())
    }

    #[test]
    fn locates_each_pair_and_names_a_wrong_map() -> Result<()> {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let loc = GoalLocator::new(8, 16, seeded_var_builder(&vm, 3, &dev))?;
        let v = Tensor::randn(0f32, 1.0, (3, 8, 16, 16), &dev)?;
        let g = Tensor::randn(0f32, 1.0, (3, 8, 16, 16), &dev)?;
        let out = loc.locate(&v, &g)?;
        assert_eq!(out.len(), 3);
        for l in &out {
            assert!((0.0..=1.0).contains(&l.facing), "{l:?}");
            assert!(l.turn.abs() <= std::f32::consts::PI);
        }
        // Each row depends on its own pair only.
        let first = loc.locate(&v.narrow(0, 0, 1)?, &g.narrow(0, 0, 1)?)?;
        assert!(
            (first[0].offset[0] - out[0].offset[0]).abs() < 1e-3 * (1.0 + out[0].offset[0].abs())
        );
        let e = loc
            .forward(&v.narrow(1, 0, 4)?, &g)
            .unwrap_err()
            .to_string();
        assert!(e.contains("view map"), "{e}");
        let (v0, g0) = (v.narrow(0, 0, 1)?, g.narrow(0, 0, 1)?);
        assert_eq!(loc.gated_offset(&v0, &g0, None)?, Some(first[0].offset));
        assert_eq!(
            loc.gated_offset(&v0, &g0, Some(0.0))?,
            Some(first[0].offset)
        );
        assert_eq!(loc.gated_offset(&v0, &g0, Some(1.01))?, None);
        assert!(GoalLocator::new(8, 10, seeded_var_builder(&vm, 3, &dev)).is_err());
        Ok(())
    }
}
