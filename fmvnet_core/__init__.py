"""fmvnet_core: the algorithms of "Filling Missing Values Matters for Range Image-Based
Point Cloud Segmentation" (SU++, KNNI, FMVNet, NLA) over numpy arrays. Never imports ROS.
Only ``fmvnet_core.models``, ``fmvnet_core.inference.export`` and ``.verification``, ``fmvnet_core.training``, the commands
built on them (``commands.export``, ``commands.train``, ``commands.eval`` and ``training.evaluate.load_model`` for checkpoints) and the
model benchmarks (``benchmarks.complexity``, ``benchmarks.inference``) import torch; the
runtime path (pipeline, engine, bags, the per-scan ``runtime``) never does."""

__version__ = "0.1.0"
