//! The imitation warm-start stage (DAgger): round 0 follows the oracle, later rounds execute the
//! learner's own samples (the oracle's with probability β/2^(r−1)) while recording the oracle's
//! labels; after each round the policy is trained on the aggregated data. A checkpoint is taken
//! after every round (the aggregated data is not saved: a resumed round collects afresh).

use std::time::Instant;

use anyhow::Result;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use zsel_node::model_files::Part;
use zsel_node::nn::{Policy, VisualEncoder};

use crate::checkpoint::{
    load, load_varmap, resume_stage, save_atomic, trainable_vars, varmap_tensors,
};
use crate::collect::{Acting, Collector, FrozenEncoders};
use crate::config::ImitationConfig;
use crate::csv_log::CsvLog;
use crate::curves::{plot_csv, Panel};
use crate::envs::TrainEnvs;
use crate::imitation::{imitation_update, EncoderTraining, ImitationBuffer, ImitationSettings};
use crate::optim::{Adam, AdamConfig};
use crate::progress::Progress;
use crate::rollout::{RolloutShape, RolloutStorage};
use crate::stage::StageDir;

/// Progress of the stage, saved in its checkpoint.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct ImitationState {
    /// Rounds completed.
    pub rounds: usize,
    /// Env steps collected in completed rounds.
    pub env_steps: u64,
    /// Seconds of training so far, over all sessions.
    pub wall_s: f64,
}

/// The CSV columns of the imitation log (one row per round).
pub const IMITATION_COLUMNS: &[&str] = &[
    "env_steps",
    "round",
    "beta",
    "success",
    "spl",
    "episode_length",
    "cross_entropy",
    "accuracy",
    "value_loss",
    "buffer_steps",
    "steps_per_s",
    "wall_s",
];

/// The learning-curve panels of the imitation log.
pub fn imitation_panels() -> Vec<Panel> {
    vec![
        Panel::new("success and SPL while collecting", &["success", "spl"]),
        Panel::new("oracle-label accuracy", &["accuracy"]),
        Panel::new("cross-entropy", &["cross_entropy"]),
        Panel::new("beta (oracle share)", &["beta"]),
    ]
}

/// The oracle-execution probability of round `r`.
pub fn round_beta(cfg: &ImitationConfig, r: usize) -> f32 {
    if r == 0 {
        1.0
    } else {
        cfg.beta * cfg.beta_decay.powi(r as i32 - 1)
    }
}

/// How `batch` sequences per training batch come out of rollouts of `num_envs` environments:
/// (minibatches split from each rollout, minibatches joined per batch).
pub fn batch_layout(num_envs: usize, batch: usize) -> (usize, usize) {
    let batch = batch.max(1);
    if batch >= num_envs {
        (1, (batch / num_envs).max(1))
    } else if num_envs.is_multiple_of(num_envs / batch) {
        (num_envs / batch, 1)
    } else {
        (1, 1)
    }
}

/// Checkpoint prefixes of f_O and its optimiser where the stage trains f_O.
pub const OBSERVATION_PREFIX: &str = "observation.";
const OBSERVATION_ADAM_PREFIX: &str = "adam_observation.";

/// Runs (or resumes) the stage until `cfg.rounds` rounds are done. With `observation` given
/// (and `cfg.observation_encoder_lr` > 0), f_O is trained through the sequences too; `enc`
/// must then encode observations with that same, updated network.
#[allow(clippy::too_many_arguments)]
pub fn train_imitation<E: TrainEnvs>(
    envs: E,
    enc: &FrozenEncoders<'_>,
    policy: &Part<Policy>,
    observation: Option<&Part<VisualEncoder>>,
    cfg: &ImitationConfig,
    dir: &StageDir,
    resume: bool,
    seed: u64,
) -> Result<ImitationState> {
    let pc = *policy.net.config();
    let mut opt = Adam::new(
        trainable_vars(&policy.vars),
        AdamConfig {
            lr: cfg.lr,
            ..Default::default()
        },
    )?;
    let ckpt = dir.checkpoint();
    let restored: Option<ImitationState> =
        resume_stage(&ckpt, resume, &[(&policy.vars, "policy.")], &mut opt)?;
    let observation = observation.filter(|_| cfg.observation_encoder_lr > 0.0);
    let mut obs_opt = match observation {
        Some(part) => Some(Adam::new(
            trainable_vars(&part.vars),
            AdamConfig {
                lr: cfg.observation_encoder_lr,
                ..Default::default()
            },
        )?),
        None => None,
    };
    if let (Some(part), Some(o), true) = (observation, obs_opt.as_mut(), restored.is_some()) {
        // A checkpoint from rounds with f_O frozen has no f_O: the run's model's f_O stands.
        let (t, _): (_, serde_json::Value) = load(&ckpt)?;
        if t.keys().any(|k| k.starts_with(OBSERVATION_PREFIX)) {
            load_varmap(&part.vars, &t, OBSERVATION_PREFIX, &ckpt)?;
            o.load_state(&t, OBSERVATION_ADAM_PREFIX)?;
        }
    }
    let resumed = restored.is_some();
    let mut state = restored.unwrap_or_default();
    if state.rounds >= cfg.rounds {
        return Ok(state);
    }
    let mut log = CsvLog::open(
        &dir.csv(),
        IMITATION_COLUMNS,
        resumed.then_some(state.env_steps as f64),
    )?;
    let n = envs.num_envs();
    let mut collector = Collector::new(
        envs,
        enc,
        pc.embedding_size,
        pc.num_layers,
        pc.hidden_size,
        seed ^ (state.rounds as u64) << 20,
        200,
    )?;
    let shape = RolloutShape {
        num_steps: cfg.seq_len,
        num_envs: n,
        obs_dim: pc.embedding_size,
        goal_dim: pc.embedding_size,
        hidden_layers: pc.num_layers,
        hidden_size: pc.hidden_size,
    };
    let (num_mini_batch, merge) = batch_layout(n, cfg.batch);
    let settings = ImitationSettings {
        epochs: cfg.epochs_per_round,
        num_mini_batch,
        merge,
        value_loss_coef: cfg.value_loss_coef,
        max_grad_norm: 1.0,
        goal_noise: cfg.goal_noise,
    };
    let mut buffer = ImitationBuffer::new(cfg.max_buffer_steps);
    let mut rng = StdRng::seed_from_u64(seed.wrapping_add(state.rounds as u64));
    let total_steps = cfg.steps_per_round * cfg.rounds as u64;
    let mut progress = Progress::new("imitation", state.env_steps, total_steps, 60.0);
    if resumed {
        progress.println(&format!(
            "resumed after round {} ({} env steps)",
            state.rounds, state.env_steps
        ));
    }
    let pixel_len = if observation.is_some() {
        collector.envs.resolution().pow(2) * 3
    } else {
        0
    };
    let new_storage =
        || -> Result<RolloutStorage> { Ok(RolloutStorage::new(shape)?.keep_pixels(pixel_len)) };
    let mut storage = new_storage()?;
    collector.start(&mut storage)?;
    let resolution = collector.envs.resolution();
    while state.rounds < cfg.rounds {
        let beta = round_beta(cfg, state.rounds);
        let t0 = Instant::now();
        let mut collected = 0u64;
        let window_before = collector.window.total;
        while collected < cfg.steps_per_round {
            let timing =
                collector.collect(&mut storage, &policy.net, enc, Acting::OracleMix { beta })?;
            let boot = collector.bootstrap_values(&policy.net)?;
            storage.compute_returns(&boot, 0.99, 0.95)?;
            collected += timing.env_steps;
            let mut next = new_storage()?;
            collector.start(&mut next)?;
            buffer.push(std::mem::replace(&mut storage, next));
            let (_, success, spl, _) = collector.window.means();
            progress.update(
                state.env_steps + collected,
                &format!(
                    "round {} beta {beta:.2} success {:.1}% spl {:.1}%",
                    state.rounds,
                    100.0 * success,
                    100.0 * spl
                ),
            );
        }
        let collect_s = t0.elapsed().as_secs_f64();
        let mut enc_training = match (observation, obs_opt.as_mut()) {
            (Some(part), Some(o)) => Some(EncoderTraining {
                net: &part.net,
                opt: o,
                resolution,
                grad_fraction: cfg.encoder_grad_fraction,
                chunk: 256,
            }),
            _ => None,
        };
        let stats = imitation_update(
            &policy.net,
            &mut opt,
            enc_training.as_mut(),
            &buffer,
            &settings,
            &mut rng,
        )?;
        let dt = t0.elapsed().as_secs_f64();
        state.rounds += 1;
        state.env_steps += collected;
        state.wall_s += dt;
        let (_, success, spl, len) = collector.window.means();
        let finished = collector.window.total - window_before;
        log.append(&[
            state.env_steps as f64,
            state.rounds as f64,
            beta as f64,
            success,
            spl,
            len,
            stats.cross_entropy,
            stats.accuracy,
            stats.value_loss,
            buffer.steps() as f64,
            collected as f64 / collect_s.max(1e-9),
            state.wall_s,
        ])?;
        progress.println(&format!(
            "round {} done: {finished} episodes, accuracy {:.1}%, cross-entropy {:.3}, {:.0} s",
            state.rounds,
            100.0 * stats.accuracy,
            stats.cross_entropy,
            dt
        ));
        let mut tensors = varmap_tensors(&policy.vars, "policy.");
        tensors.extend(opt.state_tensors("adam.")?);
        if let (Some(part), Some(o)) = (observation, obs_opt.as_ref()) {
            tensors.extend(varmap_tensors(&part.vars, OBSERVATION_PREFIX));
            tensors.extend(o.state_tensors(OBSERVATION_ADAM_PREFIX)?);
        }
        save_atomic(&ckpt, &tensors, &state)?;
        plot_csv(&dir.csv(), "env_steps", &imitation_panels(), &dir.curves())?;
    }
    progress.finish(&format!(
        "{} rounds, {} env steps",
        state.rounds, state.env_steps
    ));
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::batch_layout;

    #[test]
    fn batch_layout_splits_or_joins_rollouts() {
        assert_eq!(batch_layout(8, 16), (1, 2));
        assert_eq!(batch_layout(8, 8), (1, 1));
        assert_eq!(batch_layout(8, 4), (2, 1));
        assert_eq!(batch_layout(16, 128), (1, 8));
        assert_eq!(batch_layout(6, 4), (1, 1));
    }
}
