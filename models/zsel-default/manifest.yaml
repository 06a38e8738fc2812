format_version: 1
architecture:
  name: zsel-resnet9-gru
  resolution: 64
  base_planes: 32
  num_groups: 16
  visual_flat_size: 512
  embedding_size: 128
  hidden_size: 128
  recurrent_layers: 2
  prev_action_size: 32
  policy_goal_match: true
  policy_visit_features: true
observation_encoder: observation.safetensors
policy: policy.safetensors
goal_encoders:
  audio: goal_audio.safetensors
  edgemap: goal_edgemap.safetensors
  image: goal_image.safetensors
  label: goal_label.safetensors
  sketch: goal_sketch.safetensors
reach_head: reach_head.safetensors
reach_head_by_modality:
  audio: reach_head_audio.safetensors
  edgemap: reach_head_edgemap.safetensors
  label: reach_head_label.safetensors
  sketch: reach_head_sketch.safetensors
reach_view_by_modality:
  edgemap: edgemap
reach_head_sees_maps:
- edgemap
- image
goal_offset_head_by_modality:
  image: goal_offset_image.safetensors
label_vocabulary:
- bed
- chair
- couch
- potted plant
- toilet
- tv
- living room
- kitchen
- bedroom
- office
- bathroom
- dining room
mel:
  window_ms: 25.0
  hop_ms: 10.0
  f_min: 20.0
  f_max: 8000.0
  db_range: 80.0
storage: f16
decoding:
  stop_threshold: null
  stop_threshold_by_modality:
    audio: 0.85
    edgemap: 0.7
    image: 0.85
    label: 0.85
    sketch: 0.8
  stop_source: policy
  stop_source_by_modality:
    audio: reach_head
    edgemap: reach_head
    image: reach_head
    label: reach_head
    sketch: reach_head
  reach_steps_by_modality:
    audio: 2
    edgemap: 2
    label: 2
    sketch: 3
  reach_forward_by_modality:
    audio: 2
    image: 1
    label: 1
    sketch: 2
  homing_from_by_modality:
    image: 0.15
  goal_memory_steps_by_modality:
    image: 10
  last_mile_side_by_modality:
    image: 0.5
provenance:
  recipe: params/train/zsel-default.yaml (stages 1-3, imitation to round 46), then params/train/zsel-ppo-reach.yaml (PPO, 991,232 env steps), then params/train/zsel-distill-session8.yaml (sketch and edgemap students), then train-reach-head --maps --look-alikes 2 for the image and edgemap heads (session 9), then train-goal-offset --houses 1000 --goals-per-house 40 --last-mile-side 0.5 (session 12), then a 10-step goal memory for image goals in the decoding (session 14), then the policy fine-tuned further by params/train/zsel-ppo-coverage.yaml (PPO with a coverage bonus of 0.1 per new 0.5 m cell, 1,762,304 more env steps in session 15 and 2,157,568 more in session 16, 3,919,872 in all), the edgemap threshold re-chosen on validation (0.7, session 16), the image threshold re-chosen on validation (0.85, session 17), then the policy given the visit features (dead-reckoned visit counts around the agent, zero weights to start) and fine-tuned by params/train/zsel-ppo-visits.yaml (3,790,848 more env steps, session 18), then the goal-offset head retrained with sighted views (train-goal-offset --houses 1000 --goals-per-house 40 --last-mile-side 0.5 --sighted-views 4, session 21) (see MODEL_CARD.md)
  steps: 10962944
  metrics:
    distill_edgemap_steps: 6000.0
    distill_sketch_steps: 3000.0
    imitation_env_steps: 2260992.0
    imitation_hours: 2.864304423080277
    imitation_rounds: 46.0
    ppo_env_steps: 8701952.0
    ppo_hours: 2.2046760381
    ppo_updates: 8498.0
    pretrain_hours: 0.1395190012283334
    pretrain_images: 72000.0
    pretrain_steps: 1500.0
    retrieval_edgemap_top1: 0.08333333333333333
    retrieval_sketch_top1: 0.575
    sketch_category_top1: 0.775
  notes: policy from the PPO checkpoint of runs/zsel-ppo-visits at 3,790,848 env steps (session 18, policy_visit_features, widened with zero weights from the checkpoint below, otherwise the coverage recipe), which started from the PPO checkpoint of runs/zsel-ppo-coverage at 3,919,872 env steps (sessions 15-16, ppo.coverage_bonus 0.1), which started from the PPO checkpoint of runs/zsel-ppo-reach at 991,232 env steps (session 7), which started from the round-46 imitation policy of runs/zsel-default; f_O from imitation round 46; label and audio encoders and the image, label and audio reach heads as in session 7; sketch encoder (label prototypes, 3000 steps) and edgemap encoder (6000 steps) from runs/zsel-distill-session8, with their reach heads (the edgemap head sees the view's edgemap) retrained on them (session 8); image and edgemap reach heads retrained in session 9 to also compare the goal's and the view's third-block maps, with look-alike negatives (train-reach-head --maps --look-alikes 2 --epochs 10), image goal-offset head from session 21 (four more views per goal that see the goal position from 1–4.5 m); decoding image 0.85 then one step forward (0.8 until session 16), edgemap 0.7 on two steps (0.5 until session 14, 0.6 in session 15)
