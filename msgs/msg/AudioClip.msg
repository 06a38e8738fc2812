# A clip of sound, e.g. an audio goal: the sound the target object makes.

std_msgs/Header header

# samples per second per channel
uint32 sample_rate

# number of interleaved channels (1 = mono)
uint16 channels

# interleaved samples in [-1, 1]; length is a multiple of channels
float32[] samples
