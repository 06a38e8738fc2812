# Parameters of the zsel simulator node (ROS 2 parameter-file form).
#   zsel_sim_bridge --params-file params/zsel_sim_bridge.yaml --task roomnav --episodes 5
# Command-line flags (--task, --modality, --split, --episodes, --seed, --dataset, --mode, --rate)
# override the file; `-p name=value` overrides both. Unknown keys and wrong types are errors.
/**:
  ros__parameters:
    # imagenav, objectnav, roomnav or viewnav.
    task: objectnav
    # image, label, sketch, audio or edgemap; empty = the task's default (objectnav/roomnav:
    # label, imagenav: image, viewnav: edgemap).
    modality: ""
    # Scene split episodes are generated from (train, val, test), episodes first_episode..+episodes.
    split: val
    episodes: 10
    first_episode: 0
    # Step budget per episode; 0 = the task's own (500 ObjectNav/RoomNav, 1000 ImageNav/ViewNav).
    max_steps: 0
    # An episode dataset file (.json or .json.gz) instead of generated episodes.
    dataset: ""
    # Seed of goal sampling and actuation noise.
    seed: 0
    # lockstep: each action yields the next frame (unanswered frames are resent after
    # resend_timeout); realtime: frames at `rate` Hz, actions executed as they arrive.
    mode: lockstep
    rate: 10.0
    resend_timeout: 2.0
    # Camera resolution and frame id.
    width: 128
    height: 128
    frame_id: camera
    # LoCoBot-like Gaussian actuation noise.
    actuation_noise: false
    # Seconds to wait for the navigation node, for a goal to be accepted, for an action.
    node_timeout: 60.0
    goal_timeout: 30.0
    action_timeout: 30.0
