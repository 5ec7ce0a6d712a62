"""fmvnet_core: the algorithms of "Filling Missing Values Matters for Range Image-Based
Point Cloud Segmentation" (SU++, KNNI, FMVNet, NLA) over numpy arrays. Never imports ROS;
only the modules under ``fmvnet_core.models``, ``fmvnet_core.export`` and
``fmvnet_core.training`` import torch."""

__version__ = "0.1.0"
