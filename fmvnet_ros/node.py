"""``fmvnet_node``: real-time semantic segmentation of ``sensor_msgs/PointCloud2`` scans.

Per scan: numpy view of the message buffer -> (optional skew) -> SU++ range image from the
rings -> KNNI -> ONNX model (``fmvnet_core.inference.engine``) -> NLA -> labelled cloud, all through the
``fmvnet_core.projection.pipeline.Pipeline`` the model's metadata describes.

The plain node comes up in its constructor: parameters validated, model loaded and warmed up,
input subscribed. ``fmvnet_lifecycle_node`` (:mod:`fmvnet_ros.lifecycle_node`) is the same node
brought up by lifecycle transitions; both are made of the parts in :mod:`fmvnet_ros.bringup`
(real-time behaviour and threading are described there).

No torch anywhere here: the runtime path is numpy + onnxruntime.
"""

from __future__ import annotations

import sys
from typing import Any

from rclpy.node import Node

from fmvnet_core.runtime.parameters import NODE_NAME
from fmvnet_ros.bringup import Segmentation, diagnostic_status, publish_diagnostics, run
from fmvnet_ros.node_parameters import NodeParameters

EXECUTABLE = "fmvnet_node"


class FmvnetNode(Node):
    """The segmentation node; see the module docstring and config/fmvnet_node.yaml. ``kwargs``
    go to rclpy's ``Node`` (a context, parameter overrides)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._segmentation: Segmentation | None = None
        self._params = NodeParameters(self, lambda: self._segmentation)
        settings = self._params.settings()  # StartupError: the node does not start
        self._segmentation = Segmentation(self, settings)
        publish_diagnostics(self, settings.diagnostics.period_s, lambda: diagnostic_status(self, self._segmentation))
        self._segmentation.start()

    @property
    def finished(self) -> bool:
        return False  # runs until a signal

    def close(self) -> None:
        """Stop taking scans, finish the scan in hand and stop the worker."""
        if self._segmentation is not None:
            self._segmentation.close()
            self._segmentation = None


def main(args: list[str] | None = None) -> int:
    """Entry point of the ``fmvnet_node`` executable.

    Returns 0 after SIGINT/SIGTERM (the scan in hand is finished and published first), 1 when the
    node cannot start (the reason in the ROS log), 2 for ROS arguments rcl cannot parse.
    """
    return run(FmvnetNode, EXECUTABLE, args)


if __name__ == "__main__":
    sys.exit(main())
