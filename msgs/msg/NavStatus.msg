# The navigation node's state, published on every change and periodically.

uint8 IDLE=0
uint8 NAVIGATING=1
uint8 STOPPED=2
uint8 ERROR=3

std_msgs/Header header

# IDLE (no goal yet), NAVIGATING, STOPPED (the policy chose STOP) or ERROR (see message)
uint8 state

# the modality of the current goal (empty when there is none)
string goal_modality

# counts the goals the node has accepted since it started (0 = none yet)
uint32 goal_id

# actions taken for the current goal
uint32 steps

# time the last step spent in the agent (frame decode, encoders, policy), milliseconds
float32 inference_ms

# human-readable detail: why a goal or frame was rejected, why the node is in ERROR
string message
