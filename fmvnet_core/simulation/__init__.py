"""Simulation: the seeded LiDAR simulator and its scans laid out as the ROS 2 LiDAR drivers publish them."""
