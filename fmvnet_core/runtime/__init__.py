"""The node's per-scan runtime without ROS: reading a cloud (``scan_input``), labelling it
(``labeller``, ``model_choice``), writing the labelled cloud (``scan_io``), the health counters
(``health``), pacing (``pacing``), offline replay (``offline``), and the node's parameter table
(``parameters``, ``parameter_file``) and topic names (``topics``). Imports neither rclpy nor torch;
``fmvnet_ros`` is the ROS adapter over it."""
