//! The heading of an image goal's view: drawn anew at every training reset (the paper's view
//! augmentation, `SAMPLING_TYPE: random`) and fixed by the episode id for evaluation.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f32::consts::TAU;

/// How the goal view's heading is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ViewSampling {
    /// A new uniform heading every time the episode is reset (training).
    Random,
    /// One heading per episode id, the same on every run (evaluation).
    #[default]
    Fixed,
}

/// The goal view's heading in radians, in [0, 2π).
pub fn goal_view_heading(episode_id: &str, sampling: ViewSampling, rng: &mut impl Rng) -> f32 {
    match sampling {
        ViewSampling::Random => rng.random_range(0.0..TAU),
        ViewSampling::Fixed => {
            let seed = super::stable_hash(format!("goal-view/{episode_id}").as_bytes());
            ChaCha8Rng::seed_from_u64(seed).random_range(0.0..TAU)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_views_depend_only_on_the_id_and_random_ones_vary() {
        let mut r1 = ChaCha8Rng::seed_from_u64(1);
        let mut r2 = ChaCha8Rng::seed_from_u64(2);
        let a = goal_view_heading("train/17", ViewSampling::Fixed, &mut r1);
        assert_eq!(
            a,
            goal_view_heading("train/17", ViewSampling::Fixed, &mut r2)
        );
        assert_ne!(
            a,
            goal_view_heading("train/18", ViewSampling::Fixed, &mut r2)
        );
        let draws: Vec<f32> = (0..50)
            .map(|_| goal_view_heading("train/17", ViewSampling::Random, &mut r1))
            .collect();
        assert!(draws.iter().all(|h| (0.0..TAU).contains(h)));
        let spread = draws.iter().cloned().fold(f32::MIN, f32::max)
            - draws.iter().cloned().fold(f32::MAX, f32::min);
        assert!(
            spread > 4.0,
            "random headings cover the circle: spread {spread}"
        );
    }
}
