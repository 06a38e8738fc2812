//! zsel_train: the offline trainer. Pretrains the encoders on rendered views, warm-starts the
//! GRU policy by imitation of the oracle, fine-tunes it with PPO (view reward, view augmentation)
//! over frozen embeddings, distils one goal encoder per modality, evaluates zero-shot transfer,
//! and exports the shipped weights. Every stage checkpoints atomically and resumes.

pub mod calibrate_stop;
pub mod category_reach_pairs;
pub mod checkpoint;
pub mod cli;
pub mod collect;
pub mod config;
pub mod csv_log;
pub mod curves;
pub mod decoding_reach_pairs;
pub mod distill;
pub mod distill_data;
pub mod embed;
pub mod envs;
pub mod eval;
pub mod font5x7;
pub mod goal_noise;
pub mod goal_sight;
pub mod imitation;
pub mod masked_walk;
pub mod optim;
pub mod path_reach_pairs;
pub mod pipeline;
pub mod ppo;
pub mod pretrain;
pub mod progress;
pub mod prototype_pairs;
pub mod reach_pairs;
pub mod report;
pub mod rollout;
pub mod sim_envs;
pub mod sim_views;
pub mod stage;
pub mod train_goal_locator;
pub mod train_goal_offset;
pub mod train_imitation;
pub mod train_ppo;
pub mod train_reach;
