# The start of a simulated navigation episode, published by the simulator node.

std_msgs/Header header

# position of the episode in this run (0, 1, ...) and its id in the dataset
uint32 index
string episode_id

# the scene (house) id
string scene

# imagenav, objectnav, roomnav or viewnav
string task

# image, label, sketch, audio or edgemap: the goal topic the goal went out on
string goal_modality

# what the goal is, for people: the label, or the goal pose for image goals
string goal

# the agent's start pose in the scene's map frame
geometry_msgs/Pose start_pose

# geodesic distance from the start to the goal, metres
float32 start_distance

# the step budget
uint32 max_steps
