"""Data: rosbag2 bags of LiDAR clouds and dataset scans as bag clouds."""
