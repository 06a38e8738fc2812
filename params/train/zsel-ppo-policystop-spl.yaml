# Session 23, second try: zsel-ppo-policystop.yaml plus a success bonus for short paths
# (success_spl_bonus: 20 × SPL at a successful end). Without it the policy's STOP fell to
# ~0 within 1M steps: the view reward pays a STOP facing away from the goal view half the
# success reward, so waiting for the environment's STOP at the goal view paid more. With
# the bonus a STOP at the first arrival (SPL ~0.5) pays more than one after a detour.
# Run dir runs/zsel-ppo-policystop-spl, started as below with that name.
#
# Session 23, first try: the visits recipe with the policy's own STOP unmasked beside the environment's
# STOP at the goal view (policy_stop: true), branched from the shipped visits checkpoint
# (3,790,848 env steps, git 2cc2826). The walk keeps the visits run's successes at the goal
# view; the policy's STOP may end an episode anywhere, a success within 1 m at any heading,
# which is where the reach head cannot see the goal (runs/README.md, sessions 20-22). At run
# time the head keeps its STOP and the policy's STOP probability may add one by rule.
# `mkdir -p runs/zsel-ppo-policystop/ppo && cp -r models/zsel-default runs/zsel-ppo-policystop/model &&
#  git show 2cc2826:runs/zsel-ppo-visits/ppo/checkpoint.safetensors >
#  runs/zsel-ppo-policystop/ppo/checkpoint.safetensors`, then
# `zsel_train --threads 1 --kernels zsel ppo --recipe params/train/zsel-ppo-policystop.yaml
#  --run-dir runs/zsel-ppo-policystop --resume`.
#
# Session 18 (the visits recipe this one copies): PPO from the shipped policy (models/zsel-default: the coverage run's checkpoint at
# 3,919,872 env steps) with the visit features as new policy inputs (policy_visit_features,
# zsel_node::agent::VisitFeatures: dead-reckoned visits over the next 2 m at 12 headings, of the
# agent's own cell, and whether the last MOVE_FORWARD was blocked). The GRU gets zero weights
# for them, so the run starts from the shipped policy's behaviour; otherwise the coverage recipe.
# `cp -r models/zsel-default runs/zsel-ppo-visits/model`, then
# `zsel_train --threads 2 --kernels zsel ppo --recipe params/train/zsel-ppo-visits.yaml
#  --run-dir runs/zsel-ppo-visits --resume` (the first start widens the run's policy).
seed: 1
resolution: 64          # encoder input; 128 is the paper's, 64 is what stock candle affords on 2 cores
policy_goal_match: true  # policy input also gets unit obs ⊙ unit goal (set in session 2)
policy_visit_features: true  # and the visit features (session 18)
base_planes: 32
train_scenes:
  split: train
  count: 1000            # the first 1000 training houses (of 100,000); stages 1-2 and
                         # imitation rounds 0-2 ran on the first 200

pretrain:
  places_per_scene: 48
  steps: 1500
  batch: 24             # pairs (48 views) per step
  lr: 1.0e-3
  temperature: 0.1
  positive_radius_m: 0.5
  positive_heading_deg: 30
  semantic_weight: 1.0
  checkpoint_every_s: 240

imitation:
  # Session 2 restarted this stage with the goal-match policy (session 1's concat-only policy:
  # runs/zsel-default/imitation_attempt1). Round 0 ran with batch 128; from round 1 on, these
  # values hold (a resumed round starts with an empty aggregation buffer).
  num_envs: 16
  steps_per_round: 49152
  rounds: 120           # open-ended; session 4 ran rounds 57+ with `--precision bf16`
  beta: 0.5
  beta_decay: 1.0       # rounds 1-12 of session 2 halved beta each round (decay 0.5); from
                        # round 13 on the oracle stays in the loop half of the time
  epochs_per_round: 1   # rounds 1-23: 2 (f_O frozen, 600k-step buffer)
  seq_len: 64
  batch: 32             # sequences per training batch (rollouts joined side by side)
  lr: 3.0e-4             # rounds 0-61: 1e-3; annealed from round 62 (session 4)
  value_loss_coef: 0.05
  max_buffer_steps: 150000  # rounds 1-23: 600000; pixels are kept now (12 KB per step at 64×64)
  checkpoint_every_s: 240
  # From round 24 (session 3) f_O is trained through the policy's sequences (end to end, as
  # the paper's PPO does); f_G^I stays frozen, so the distilled goal encoders still fit.
  observation_encoder_lr: 2.5e-4   # rounds 24-30: 1e-4 (label accuracy stayed at 53 %), 31-61: 5e-4;
                                   # annealed from round 62 (session 4)
  encoder_grad_fraction: 0.25
  # Gaussian noise on the goal embeddings the policy trains on (relative std; 0: none). Session 4
  # tried 1.0 for rounds 75-87 (runs/zsel-default/imitation_goal_noise_r87/): on val the policy
  # then stopped within ~20-50 steps and ImageNav fell to 0-20 %, so `imitation/` was put back to
  # round 74 and the noise is off. A smaller value (0.2-0.3) is untried.
  goal_noise: 0.0

# PPO as in the official ZER config (config/imagenav/eval_ppo_imagenav_rgb.yaml).
ppo:
  num_envs: 8
  num_steps: 128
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
  total_env_steps: 20000000  # open-ended: later sessions resume and continue
  reward_window: 50
  checkpoint_every_s: 240
  # The policy's STOP is masked; the environment STOPs for it within 1 m facing the goal view
  # (30°), where the image reach head fires. The policy learns to walk there.
  stop_from_reach: true
  # … and the policy's own STOP stays unmasked: it may also STOP where it judges it has
  # arrived (session 23).
  policy_stop: true
  # … and 20 × SPL at a successful end (session 23, second try).
  success_spl_bonus: 20.0
  # Session 15: 0.1 reward the first time an episode stands in each 0.5 m floor cell (see
  # PpoConfig::coverage_bonus); the official view reward otherwise.
  coverage_bonus: 0.1

distill:
  views_per_scene: 64
  label_steps: 1500
  image_steps: 600
  batch: 32
  lr: 1.0e-3
  image_lr: 3.0e-4
  negative_margin: 0.3   # label and edgemap of the 2026-12-13 run were trained with 0
  negatives_per_positive: 1
  min_visible_fraction: 0.01
  checkpoint_every_s: 240
