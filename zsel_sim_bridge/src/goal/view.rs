//! Goal views: the RGB image (ImageNav) or edgemap (ViewNav) seen from the goal position, with a
//! heading drawn anew at every training reset (the paper's view augmentation, `SAMPLING_TYPE:
//! random`) and fixed by the episode id for evaluation.

use super::edgemap::{edgemap, EdgeParams};
use crate::render::{Camera, Renderer};
use crate::scene::Pose;
use glam::Vec2;
use image::{GrayImage, RgbImage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f32::consts::TAU;

/// How a goal's random parts (view heading, drawing, clip and offset) are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum GoalSampling {
    /// Drawn anew every time the episode is reset (training; the paper's view augmentation).
    Random,
    /// Fixed by the episode id, the same on every run (evaluation).
    #[default]
    Fixed,
}

/// The goal view's heading in radians, in [0, 2π).
pub fn goal_view_heading(episode_id: &str, sampling: GoalSampling, rng: &mut impl Rng) -> f32 {
    match sampling {
        GoalSampling::Random => rng.random_range(0.0..TAU),
        GoalSampling::Fixed => {
            let seed = super::stable_hash(format!("goal-view/{episode_id}").as_bytes());
            ChaCha8Rng::seed_from_u64(seed).random_range(0.0..TAU)
        }
    }
}

/// The image goal: the RGB view from `position` facing `heading`.
pub fn image_goal(renderer: &Renderer, camera: &Camera, position: Vec2, heading: f32) -> RgbImage {
    let frame = renderer.render_frame(camera, &Pose { position, heading });
    RgbImage::from_raw(camera.width() as u32, camera.height() as u32, frame.rgb)
        .expect("frame size matches the camera")
}

/// The edgemap goal: edges of the RGB view from `position` facing `heading`, joined with its
/// depth discontinuities.
pub fn edgemap_goal(
    renderer: &Renderer,
    camera: &Camera,
    position: Vec2,
    heading: f32,
    params: &EdgeParams,
) -> GrayImage {
    let frame = renderer.render_frame(camera, &Pose { position, heading });
    let rgb = RgbImage::from_raw(camera.width() as u32, camera.height() as u32, frame.rgb)
        .expect("frame size matches the camera");
    edgemap(&rgb, Some(&frame.depth), params)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_views_depend_only_on_the_id_and_random_ones_vary() {
        let mut r1 = ChaCha8Rng::seed_from_u64(1);
        let mut r2 = ChaCha8Rng::seed_from_u64(2);
        let a = goal_view_heading("train/17", GoalSampling::Fixed, &mut r1);
        assert_eq!(
            a,
            goal_view_heading("train/17", GoalSampling::Fixed, &mut r2)
        );
        assert_ne!(
            a,
            goal_view_heading("train/18", GoalSampling::Fixed, &mut r2)
        );
        let draws: Vec<f32> = (0..50)
            .map(|_| goal_view_heading("train/17", GoalSampling::Random, &mut r1))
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
