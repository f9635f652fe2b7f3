# One tracked source of manyears_ros (IntRoLab), field for field.
uint32 source_id
# direction as a unit vector in the array's frame
geometry_msgs/Point source_pos
# degrees
float32 longitude
float32 latitude
float32 source_energy
float32[] separation_data
