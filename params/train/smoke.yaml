# A minutes-long end-to-end check of every stage (not a recipe for weights).
seed: 7
resolution: 64
base_planes: 32
train_scenes:
  split: train
  count: 6
pretrain:
  places_per_scene: 8
  steps: 6
  batch: 8
  lr: 1.0e-3
  temperature: 0.1
  positive_radius_m: 0.5
  positive_heading_deg: 30
  semantic_weight: 1.0
  checkpoint_every_s: 30
imitation:
  num_envs: 4
  steps_per_round: 256
  rounds: 2
  beta: 0.5
  epochs_per_round: 1
  seq_len: 32
  batch: 4
  lr: 1.0e-3
  value_loss_coef: 0.05
  max_buffer_steps: 4096
  checkpoint_every_s: 30
ppo:
  num_envs: 4
  num_steps: 32
  ppo_epoch: 2
  num_mini_batch: 2
  clip: 0.2
  value_loss_coef: 0.5
  entropy_coef: 0.01
  lr: 2.5e-4
  eps: 1.0e-5
  max_grad_norm: 0.2
  gamma: 0.99
  lambda: 0.95
  total_env_steps: 512
  reward_window: 20
  checkpoint_every_s: 30
distill:
  views_per_scene: 8
  label_steps: 10
  image_steps: 4
  batch: 8
  lr: 1.0e-3
  image_lr: 3.0e-4
  negative_margin: 0.3   # label and edgemap of the 2026-12-13 run were trained with 0
  negatives_per_positive: 1
  min_visible_fraction: 0.01
  checkpoint_every_s: 30
