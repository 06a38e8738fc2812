# How a simulated navigation episode ended, published by the simulator node.

std_msgs/Header header

# position of the episode in this run and its id in the dataset (as in EpisodeInfo)
uint32 index
string episode_id
string scene
string task
string goal_modality
string goal

# the success criterion of the task was met when the agent chose STOP
bool success

# success weighted by path length, and its soft variant
float32 spl
float32 soft_spl

# actions executed, metres travelled, geodesic distance left to the goal at the end
uint32 steps
float32 path_length
float32 distance_to_goal

# the agent chose STOP (false: the step budget ran out or the episode was aborted)
bool stopped

# steps on which the agent bumped into something
uint32 collisions

# why the episode ended early, if it did (empty otherwise)
string message
