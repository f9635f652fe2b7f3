# manyears_ros' tracked sources of one frame; md5 001908c0eeb8958ce0b3f7443ad1ff4d, so its subscribers work.
Header header
uint32 sequence
SourceInfo[] tracked_sources
