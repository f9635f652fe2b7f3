# One tracked source, as odas_ros publishes them: x, y, z a unit vector in the array's frame.
int64 id
float64 x
float64 y
float64 z
float64 activity
