# One separated (or post-filtered) source's audio: the track id, then audio_utils/AudioFrame's fields (one channel).
std_msgs/Header header
uint32 source_id

string format
uint32 channel_count
uint32 sampling_frequency
uint32 frame_sample_count
uint8[] data
