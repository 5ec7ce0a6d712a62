"""Subcommands of ``fmvnet`` that need no ROS (see fmvnet_ros/cli.py)."""
