//! Is the turn between two views in the cost volume of their first-block f_G^I maps
//! (`nn::goal_locator::cost_volume`)? For random goal poses in training houses, views at the
//! same spot turned by a known angle: prints, per turn, how often each horizontal displacement
//! has the largest mean cosine (a pure turn should peak near turn / 5.6° cells). Uncentred
//! maps peaked at no displacement whatever the turn (session 26), hence the centring.
//!
//! `cargo run --release -p zsel_train --example locator_signal -- MODEL_DIR [HOUSES]`

use std::path::Path;

use anyhow::{Context, Result};
use candle_core::Device;
use zsel_msgs::GoalModality;
use zsel_node::goal::ReachView;
use zsel_node::model_files::Model;
use zsel_node::nn::goal_locator::{cost_volume, MAX_DX, MAX_DY};
use zsel_node::nn::{Kernels, LOCATOR_MAP_BLOCK};
use zsel_sim_bridge::scene::{Pose, SimRng};
use zsel_train::embed::{goal_features, ViewEncoder};
use zsel_train::pipeline::first_train_houses;
use zsel_train::reach_pairs::{pose_goal_inputs, render_view_inputs};
use zsel_train::sim_views::{camera, random_pose, Houses};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = Path::new(args.get(1).context("MODEL_DIR")?);
    let houses: usize = args.get(2).map_or(Ok(5), |s| s.parse())?;
    let dev = Device::Cpu;
    let mut model = Model::load(dir, Kernels::Zsel, &dev)?;
    model.freeze(Kernels::Zsel, &dev)?;
    let enc = model.goal_encoders[&GoalModality::Image].net.as_ref();
    let view = ViewEncoder {
        view: ReachView::Image,
        encoder: enc,
    };
    let cam = camera(model.manifest.architecture.resolution)?;
    let hs = Houses::generate(&first_train_houses(houses)?)?;
    let turns_deg = [-30.0f32, -15.0, 0.0, 15.0, 30.0];
    let mut hist = vec![vec![0usize; 2 * MAX_DX + 1]; turns_deg.len()];
    let mut first = true;
    for world in &hs.worlds {
        let mut rng = SimRng::new(world.scene.seed());
        for _ in 0..20 {
            let goal = random_pose(world, &mut rng)?;
            let poses: Vec<Pose> = turns_deg
                .iter()
                .map(|t| Pose {
                    position: goal.position,
                    heading: goal.heading + t.to_radians(),
                })
                .collect();
            let g = goal_features(
                enc,
                &pose_goal_inputs(world, &cam, &[goal], enc)?,
                Some(LOCATOR_MAP_BLOCK),
            )?
            .map
            .unwrap();
            let v = view
                .features_inputs(
                    &render_view_inputs(world, &cam, &poses)?,
                    Some(LOCATOR_MAP_BLOCK),
                )?
                .map
                .unwrap();
            let g = g.repeat((poses.len(), 1, 1, 1))?;
            let c = cost_volume(&v, &g)?; // [n, D, H, W]
            let dxs = 2 * MAX_DX + 1;
            // mean over cells of the dy = 0 row
            let row0 = c
                .narrow(1, MAX_DY * dxs, dxs)?
                .mean_keepdim(3)?
                .mean_keepdim(2)?
                .flatten_from(1)?;
            let best: Vec<u32> = row0.argmax(1)?.to_vec1()?;
            for (k, b) in best.iter().enumerate() {
                hist[k][*b as usize] += 1;
            }
            if first {
                first = false;
                println!(
                    "dy = 0 mean cosines (×4), turn 0: {:?}",
                    row0.get(2)?.to_vec1::<f32>()?
                );
                println!(
                    "dy = 0 mean cosines (×4), turn +30°: {:?}",
                    row0.get(4)?.to_vec1::<f32>()?
                );
            }
        }
    }
    for (k, t) in turns_deg.iter().enumerate() {
        let h: Vec<String> = hist[k].iter().map(|n| n.to_string()).collect();
        println!(
            "turn {t:+.0}°: argmax dx (−{MAX_DX}..{MAX_DX}) counts {}",
            h.join(" ")
        );
    }
    Ok(())
}
