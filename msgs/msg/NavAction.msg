# One decision of the zsel navigation policy, answering one camera frame.

uint8 STOP=0
uint8 MOVE_FORWARD=1
uint8 TURN_LEFT=2
uint8 TURN_RIGHT=3

# stamp and frame_id copied from the camera frame this action answers
std_msgs/Header header

# the chosen action: STOP, MOVE_FORWARD (0.25 m), TURN_LEFT or TURN_RIGHT (30 degrees)
uint8 action
string action_name

# policy probabilities in action order STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT
float32[4] probabilities

# the critic's value estimate
float32 value

# steps taken in the current episode, this one included (1 for the first action)
uint32 step

# the modality of the goal being pursued: image, label, sketch, audio or edgemap
string goal_modality
