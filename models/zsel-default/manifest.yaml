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
  edgemap: reach_head_edgemap.safetensors
  label: reach_head_label.safetensors
  sketch: reach_head_sketch.safetensors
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
    audio: null
    edgemap: 0.65
    image: 0.95
    label: 0.93
    sketch: 0.8
  stop_source: policy
  stop_source_by_modality:
    edgemap: reach_head
    image: reach_head
    label: reach_head
    sketch: reach_head
  reach_steps_by_modality:
    label: 2
provenance:
  recipe: params/train/zsel-default.yaml (see MODEL_CARD.md)
  steps: 2260992
  metrics:
    imitation_env_steps: 2260992.0
    imitation_hours: 2.864304423080277
    imitation_rounds: 46.0
    pretrain_hours: 0.1395190012283334
    pretrain_images: 72000.0
    pretrain_steps: 1500.0
  notes: exported from runs/zsel-default by zsel_train export; policy from the imitation checkpoint; f_O trained with the policy, from the imitation checkpoint
