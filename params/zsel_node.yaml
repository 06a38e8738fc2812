# Parameters of the zsel navigation node (ROS 2 parameter-file form).
#   zsel_node --params-file params/zsel_node.yaml
#   zsel_node --ros-args --params-file params/zsel_node.yaml -p action_selection:=sampled
# `/**` applies to the node under any name or namespace; a `zsel_node:` (or `/ns/zsel_node:`)
# entry applies to that node only. Unknown keys and wrong types are errors at start.
/**:
  ros__parameters:
    # Model directory: manifest.yaml + safetensors (the --model option overrides it).
    model_dir: models/zsel-default
    # Encoder kernels: stock (candle's ops) or zsel (our AVX-512 kernels).
    kernels: stock
    # Convolution precision of the zsel kernels: f32, or bf16 (AVX512-BF16 products with f32
    # sums, ~1.4-1.5x faster; embeddings agree with f32 to cosine 0.99998; f32 without the
    # instructions). Ignored by the stock kernels.
    kernels_precision: f32
    # greedy (most probable action) or sampled (seeded draw); `ros2 param set` may change it.
    # The shipped weights were evaluated with sampled actions (MODEL_CARD.md).
    action_selection: sampled
    sample_seed: 0
    # Act on camera frames; `ros2 param set /zsel_node enabled false` pauses the robot.
    enabled: true
    # Seconds without a camera frame before status ERROR (and, with cmd_vel, zero velocity).
    camera_timeout: 2.0
    # Seconds between periodic status messages (status is also sent on every change).
    status_period: 1.0
    # geometry_msgs/Twist on cmd_vel for a real base: each action's velocity is held for
    # action_duration seconds, so MOVE_FORWARD moves linear_speed * action_duration metres.
    cmd_vel:
      enabled: false
      linear_speed: 0.25
      angular_speed: 0.5235987755982988
      action_duration: 1.0
