//! The PPO stage: the policy (GRU and heads) trained on the environments over frozen f_O and
//! f_G^I, with the official ZER hyper-parameters; an atomic checkpoint every few minutes, one CSV
//! row per update, learning curves redrawn at every checkpoint; `resume` continues after a kill.

use std::time::Instant;

use anyhow::Result;
use candle_core::Tensor;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use zsel_node::model_files::Part;
use zsel_node::nn::Policy;

use crate::checkpoint::{load, resume_stage, save_atomic, trainable_vars, varmap_tensors};
use crate::collect::{Acting, Collector, FrozenEncoders};
use crate::config::PpoConfig;
use crate::csv_log::CsvLog;
use crate::curves::{plot_csv, Panel};
use crate::envs::TrainEnvs;
use crate::optim::{Adam, AdamConfig};
use crate::ppo::loss::PpoCoefficients;
use crate::ppo::update::{ppo_update, UpdateSettings};
use crate::progress::Progress;
use crate::rollout::{RolloutShape, RolloutStorage};
use crate::stage::{CheckpointTimer, StageDir};

/// Progress of the stage, saved in its checkpoint.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct PpoState {
    /// Updates done.
    pub update: u64,
    /// Env steps done.
    pub env_steps: u64,
    /// Seconds of training so far, over all sessions.
    pub wall_s: f64,
    /// Episodes finished.
    pub episodes: u64,
    /// Whether `total_env_steps` was reached.
    pub done: bool,
}

/// The CSV columns of the PPO log.
pub const PPO_COLUMNS: &[&str] = &[
    "env_steps",
    "update",
    "reward",
    "success",
    "spl",
    "episode_length",
    "episodes",
    "action_loss",
    "value_loss",
    "entropy",
    "clip_fraction",
    "approx_kl",
    "grad_norm",
    "steps_per_s",
    "wall_s",
];

/// The learning-curve panels of the PPO log.
pub fn ppo_panels() -> Vec<Panel> {
    vec![
        Panel::new("episode return (window)", &["reward"]),
        Panel::new("success and SPL (window)", &["success", "spl"]),
        Panel::new("entropy", &["entropy"]),
        Panel::new("value loss", &["value_loss"]),
        Panel::new("env steps per second", &["steps_per_s"]),
        Panel::new("episode length", &["episode_length"]),
    ]
}

fn save(dir: &StageDir, policy: &Part<Policy>, opt: &Adam, state: &PpoState) -> Result<()> {
    let mut tensors = varmap_tensors(&policy.vars, "policy.");
    tensors.extend(opt.state_tensors("adam.")?);
    save_atomic(&dir.checkpoint(), &tensors, state)
}

/// Reads the state of a PPO checkpoint without touching any network (for status reports).
pub fn ppo_checkpoint_state(dir: &StageDir) -> Result<Option<PpoState>> {
    if !dir.checkpoint().exists() {
        return Ok(None);
    }
    let (_, state): (std::collections::HashMap<String, Tensor>, PpoState) =
        load(&dir.checkpoint())?;
    Ok(Some(state))
}

/// Runs (or resumes) the stage until `cfg.total_env_steps`; returns the final state.
pub fn train_ppo<E: TrainEnvs>(
    envs: E,
    enc: &FrozenEncoders<'_>,
    policy: &Part<Policy>,
    cfg: &PpoConfig,
    dir: &StageDir,
    resume: bool,
    seed: u64,
) -> Result<PpoState> {
    let pc = *policy.net.config();
    let mut opt = Adam::new(
        trainable_vars(&policy.vars),
        AdamConfig {
            lr: cfg.lr,
            eps: cfg.eps,
            ..Default::default()
        },
    )?;
    let ckpt = dir.checkpoint();
    let restored: Option<PpoState> =
        resume_stage(&ckpt, resume, &[(&policy.vars, "policy.")], &mut opt)?;
    let resumed = restored.is_some();
    let mut state = restored.unwrap_or_default();
    if state.env_steps >= cfg.total_env_steps {
        return Ok(state);
    }
    state.done = false;
    let mut log = CsvLog::open(
        &dir.csv(),
        PPO_COLUMNS,
        resumed.then_some(state.env_steps as f64),
    )?;
    let n = envs.num_envs();
    let mut collector = Collector::new(
        envs,
        enc,
        pc.embedding_size,
        pc.num_layers,
        pc.hidden_size,
        seed ^ state.update,
        cfg.reward_window,
    )?
    .mask_stop(cfg.stop_masked())
    .with_visit_features(pc.extra_inputs > 0);
    if collector.observation_size() != pc.observation_size() {
        anyhow::bail!(
            "the policy takes {} extra inputs; the collector gives only the visit features' {}",
            pc.extra_inputs,
            zsel_node::agent::VISIT_FEATURES
        )
    }
    let shape = RolloutShape {
        num_steps: cfg.num_steps,
        num_envs: n,
        obs_dim: pc.observation_size(),
        goal_dim: pc.embedding_size,
        hidden_layers: pc.num_layers,
        hidden_size: pc.hidden_size,
    };
    let mut storage = RolloutStorage::new(shape)?;
    collector.start(&mut storage)?;
    let settings = UpdateSettings {
        coefficients: PpoCoefficients {
            clip: cfg.clip,
            value_loss_coef: cfg.value_loss_coef,
            entropy_coef: cfg.entropy_coef,
            clipped_value_loss: true,
        },
        ppo_epoch: cfg.ppo_epoch,
        num_mini_batch: cfg.num_mini_batch,
        max_grad_norm: cfg.max_grad_norm,
        stop_masked: cfg.stop_masked(),
    };
    let mut rng = StdRng::seed_from_u64(seed.wrapping_mul(31).wrapping_add(state.update));
    let mut timer = CheckpointTimer::new(cfg.checkpoint_every_s);
    let mut progress = Progress::new("ppo", state.env_steps, cfg.total_env_steps, 60.0);
    if resumed {
        progress.println(&format!(
            "resumed at update {} ({} env steps)",
            state.update, state.env_steps
        ));
    }
    let episodes_before = state.episodes;
    while state.env_steps < cfg.total_env_steps {
        let t0 = Instant::now();
        let timing = collector.collect(&mut storage, &policy.net, enc, Acting::Sample)?;
        let boot = collector.bootstrap_values(&policy.net)?;
        storage.compute_returns(&boot, cfg.gamma, cfg.lambda)?;
        let stats = ppo_update(&policy.net, &mut opt, &storage, &settings, &mut rng)?;
        storage.after_update();
        let dt = t0.elapsed().as_secs_f64();
        state.update += 1;
        state.env_steps += timing.env_steps;
        state.wall_s += dt;
        state.episodes = episodes_before + collector.window.total;
        let (ret, success, spl, len) = collector.window.means();
        let sps = timing.env_steps as f64 / dt.max(1e-9);
        log.append(&[
            state.env_steps as f64,
            state.update as f64,
            ret,
            success,
            spl,
            len,
            state.episodes as f64,
            stats.action_loss,
            stats.value_loss,
            stats.entropy,
            stats.clip_fraction,
            stats.approx_kl,
            stats.grad_norm,
            sps,
            state.wall_s,
        ])?;
        progress.update(
            state.env_steps,
            &format!(
                "return {ret:.2} success {:.1}% spl {:.1}% entropy {:.2} {sps:.0} steps/s (env {:.0}% enc {:.0}%)",
                100.0 * success,
                100.0 * spl,
                stats.entropy,
                100.0 * timing.env_s / dt,
                100.0 * timing.encode_s / dt
            ),
        );
        if timer.due() {
            save(dir, policy, &opt, &state)?;
            plot_csv(&dir.csv(), "env_steps", &ppo_panels(), &dir.curves())?;
        }
    }
    state.done = true;
    save(dir, policy, &opt, &state)?;
    plot_csv(&dir.csv(), "env_steps", &ppo_panels(), &dir.curves())?;
    progress.finish(&format!(
        "{} updates, {} env steps",
        state.update, state.env_steps
    ));
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::toy::ToyEnvs;
    use crate::imitation::tests::tiny_nets;

    fn cfg(total: u64) -> PpoConfig {
        PpoConfig {
            num_envs: 4,
            num_steps: 8,
            ppo_epoch: 1,
            num_mini_batch: 2,
            clip: 0.2,
            value_loss_coef: 0.5,
            entropy_coef: 0.01,
            lr: 1e-3,
            eps: 1e-5,
            max_grad_norm: 0.2,
            gamma: 0.99,
            lambda: 0.95,
            total_env_steps: total,
            reward_window: 10,
            checkpoint_every_s: 3600.0,
            stop_from_reach: false,
            policy_stop: false,
            wrong_stop_penalty: None,
            coverage_bonus: 0.0,
            success_spl_bonus: 0.0,
            path_cost: 0.0,
            view_stop_radius_m: None,
            view_stop_heading_deg: None,
        }
    }

    #[test]
    fn resume_continues_from_the_checkpoint_and_trims_the_log() {
        let run = std::env::temp_dir().join(format!("zsel_ppo_stage_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run);
        let dir = StageDir::new(&run, "ppo");
        let (enc, policy, vars) = tiny_nets();
        let part = Part { net: policy, vars };
        let f = |x: &Tensor| enc.forward(x);
        let frozen = FrozenEncoders {
            observation: &f,
            goal: &f,
        };
        let s = train_ppo(
            ToyEnvs::new(4, 32, 8, 1),
            &frozen,
            &part,
            &cfg(64),
            &dir,
            false,
            3,
        )
        .unwrap();
        assert_eq!((s.update, s.env_steps, s.done), (2, 64, true));
        let after_first: Vec<f32> = part.vars.all_vars()[0]
            .as_tensor()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        // A later session raises the budget and resumes: it continues from update 2.
        let s2 = train_ppo(
            ToyEnvs::new(4, 32, 8, 2),
            &frozen,
            &part,
            &cfg(128),
            &dir,
            true,
            3,
        )
        .unwrap();
        assert_eq!((s2.update, s2.env_steps), (4, 128));
        let (_, rows) = crate::csv_log::read_csv(&dir.csv()).unwrap();
        let steps: Vec<f64> = rows.iter().map(|r| r[0]).collect();
        assert_eq!(steps, vec![32.0, 64.0, 96.0, 128.0]);
        assert!(dir.curves().exists());
        let after_second: Vec<f32> = part.vars.all_vars()[0]
            .as_tensor()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        assert_eq!(after_first.len(), after_second.len());
        // A finished stage resumed with the same budget does nothing.
        let s3 = train_ppo(
            ToyEnvs::new(4, 32, 8, 2),
            &frozen,
            &part,
            &cfg(128),
            &dir,
            true,
            3,
        )
        .unwrap();
        assert_eq!(s3.update, 4);
        std::fs::remove_dir_all(&run).unwrap();
    }
}
