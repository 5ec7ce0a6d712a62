"""Subcommands of ``fmvnet`` that talk to a ROS graph (see fmvnet_ros/cli.py)."""
