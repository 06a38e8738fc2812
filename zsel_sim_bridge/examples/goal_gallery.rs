//! Writes one PNG per goal modality for people to look at: for a validation ImageNav episode
//! its image and edgemap goals, a sketch of each category (train and test drawings) and a
//! waveform strip of each category's audio goal plus the real toilet clip.
//!
//! `cargo run --release -p zsel_sim_bridge --no-default-features --example goal_gallery -- [OUT_DIR]`

use anyhow::Result;
use image::{GrayImage, Luma, RgbImage};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::Arc;
use zsel_msgs::vocab::ObjectCategory;
use zsel_sim_bridge::env::{Env, EnvConfig};
use zsel_sim_bridge::goal::audio::{audio_goal, real_toilet_clip, AudioClip};
use zsel_sim_bridge::goal::{GoalData, GoalSplit, SketchBank};
use zsel_sim_bridge::nav::NavConfig;
use zsel_sim_bridge::scene::SceneSplit;
use zsel_sim_bridge::task::{generate_dataset, GeneratorConfig, TaskKind, WorldCache};

/// A 512×64 min/max waveform strip, dark on white.
fn waveform(clip: &AudioClip) -> GrayImage {
    let (w, h) = (512u32, 64u32);
    let mut img = GrayImage::from_pixel(w, h, Luma([255]));
    let per = clip.samples.len().div_ceil(w as usize);
    for (x, chunk) in clip.samples.chunks(per).enumerate() {
        let lo = chunk.iter().cloned().fold(0f32, f32::min);
        let hi = chunk.iter().cloned().fold(0f32, f32::max);
        let y0 = ((1.0 - hi) * 0.5 * (h - 1) as f32) as u32;
        let y1 = ((1.0 - lo) * 0.5 * (h - 1) as f32) as u32;
        for y in y0..=y1.min(h - 1) {
            img.put_pixel(x as u32, y, Luma([40]));
        }
    }
    img
}

fn main() -> Result<()> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "goal_gallery".into()),
    );
    std::fs::create_dir_all(&out)?;
    let worlds = Arc::new(WorldCache::new(NavConfig::default(), 4));
    let ds = generate_dataset(
        TaskKind::ImageNav,
        SceneSplit::Val,
        0..1,
        &GeneratorConfig::default(),
        &worlds,
    )?;
    let ep = &ds.episodes[0];
    let mut env = Env::new(EnvConfig::default(), worlds.clone(), 0)?;
    let (first, goal) = env.reset_frame(ep)?;
    RgbImage::from_raw(128, 128, first.rgb)
        .expect("128×128 frame")
        .save(out.join("start_view.png"))?;
    if let GoalData::Image(img) = goal {
        img.save(out.join("goal_image.png"))?;
    }
    let mut edges = Env::new(
        EnvConfig {
            modality: Some(zsel_msgs::vocab::GoalModality::Edgemap),
            ..EnvConfig::default()
        },
        worlds,
        0,
    )?;
    if let (_, GoalData::Edgemap(img)) = edges.reset_frame(ep)? {
        img.save(out.join("goal_edgemap.png"))?;
    }
    let bank = SketchBank::load_default()?;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for c in ObjectCategory::ALL {
        let name = c.name().replace(' ', "_");
        for split in [GoalSplit::Train, GoalSplit::Test] {
            bank.goal(c, split, &mut rng)?
                .save(out.join(format!("sketch_{name}_{split:?}.png").to_lowercase()))?;
        }
        waveform(&audio_goal(c, GoalSplit::Train, 1.0, &mut rng))
            .save(out.join(format!("audio_{name}.png")))?;
    }
    waveform(&real_toilet_clip(1.0)?).save(out.join("audio_toilet_real.png"))?;
    println!("wrote goal PNGs to {}", out.display());
    Ok(())
}
