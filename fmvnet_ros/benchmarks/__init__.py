"""Benchmarks of the ROS side (run as modules; they print figures, they are not tests):
``fmvnet bench``'s library (:mod:`.offline_stages`), the running node's stage latencies
(:mod:`.node_stages`), the soak (:mod:`.soak`) and the interleaved A/B of two checkouts'
node paths (:mod:`.compare_node`)."""
