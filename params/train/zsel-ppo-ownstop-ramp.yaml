# Session 24: zsel-ppo-ownstop-soft.yaml with the wrong STOP's charge raised from 0.2 to 1.0,
# branched from that run's checkpoint at 5,708,800 env steps. At 0.2 the policy learnt to STOP
# inside the success region (training success 0.78-0.94, wrong STOPs non-terminal) but also
# everywhere else: on validation its STOP probability reaches 0.7 on 2,486 steps of which 23 %
# lie inside, so as a terminal STOP it ends most walks early (policy_stop >= 0.9 beside the
# head: 172.0 / 68.1 summed, head alone 205.3 / 72.9). Question: does a dearer wrong STOP,
# after the STOP has been learnt where it pays, sharpen it rather than unlearn it?
# `mkdir -p runs/zsel-ppo-ownstop-ramp/ppo && cp -r models/zsel-default runs/zsel-ppo-ownstop-ramp/model
#  && git show <commit>:runs/zsel-ppo-ownstop-soft/ppo/checkpoint.safetensors >
#  runs/zsel-ppo-ownstop-ramp/ppo/checkpoint.safetensors`, then
# `zsel_train --threads 1 --kernels zsel ppo --recipe params/train/zsel-ppo-ownstop-ramp.yaml
#  --run-dir runs/zsel-ppo-ownstop-ramp --resume`.
#
# Session 23, fourth try: zsel-ppo-ownstop.yaml (the policy's own STOP alone) with a charged
# wrong STOP of 0.2 (wrong_stop_penalty) and 20 × SPL at a successful end. The third try
# (zsel-ppo-wrongstop.yaml: the environment's STOP at the goal view beside the policy's,
# penalty 1) still lost the policy's STOP within 1M steps: the branch's policy STOPs on ~3 %
# of steps, so ~10 wrong STOPs an episode cost more than a success paid. Here every success
# needs the policy's STOP and a wrong one costs little. Run dir runs/zsel-ppo-ownstop-soft,
# started as below with that name.
#
# Session 23, first try: the visits recipe with the policy's own STOP unmasked and the environment's
# success as the only STOP (stop_from_reach: false), branched from the shipped visits
# checkpoint (3,790,848 env steps, git 2cc2826). Question: can PPO teach the policy's STOP
# (which sees its GRU state and the visit features) to find the first arrival that no
# view-based head finds? The shipped decoding keeps the head's STOP; the policy's STOP
# probability is read beside it (stop_signals) and added by rule only if it helps.
# `mkdir -p runs/zsel-ppo-ownstop/ppo && cp -r models/zsel-default runs/zsel-ppo-ownstop/model &&
#  git show 2cc2826:runs/zsel-ppo-visits/ppo/checkpoint.safetensors >
#  runs/zsel-ppo-ownstop/ppo/checkpoint.safetensors`, then
# `zsel_train --threads 1 --kernels zsel ppo --recipe params/train/zsel-ppo-ownstop.yaml
#  --run-dir runs/zsel-ppo-ownstop --resume`.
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
  # Unlike the visits recipe, the policy's STOP is not masked and the environment does not
  # STOP for it: only the policy's own STOP within 1 m succeeds, as in the official PPO.
  stop_from_reach: false
  # … a STOP away from the goal costs 0.2 and the episode goes on, and a success pays
  # 20 × its SPL more (session 23, fourth try).
  wrong_stop_penalty: 1.0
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
