"""fmvnet_ros: the ROS 2 node, launch files and command line of fmvnet (no torch here)."""
