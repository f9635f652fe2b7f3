# introlab audio_utils' multichannel audio frame (what odas_ros and audio_utils' capture_node use).
std_msgs/Header header

# "signed_16", "signed_32", "float" (float32) and "double" are read by flowears; all little endian.
string format
uint32 channel_count
uint32 sampling_frequency
uint32 frame_sample_count

# frame_sample_count samples of every channel, interleaved
uint8[] data
