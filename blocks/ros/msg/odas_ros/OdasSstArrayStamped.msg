std_msgs/Header header
odas_ros/OdasSst[] sources
