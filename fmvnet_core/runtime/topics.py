"""The node's topic names, once: what it subscribes to, publishes and reports on.

The names are relative to the node (``~/...``), as the node declares them; :func:`qualified`
gives the name a peer (the offline replay's bags, the live recorder, the tests) sees for a node
of a given name. Remapping ``~/input/points`` (the launch files' ``input_topic``) changes what
the node hears, not these names.
"""

from __future__ import annotations

from fmvnet_core.runtime.parameters import NODE_NAME

#: The input clouds (``sensor_msgs/PointCloud2``).
INPUT = "~/input/points"
#: The labelled clouds: every input field, then rgb, confidence and label.
LABELS = "~/output/labels"
#: The input points the filtered classes and the crop box leave.
FILTERED = "~/output/filtered"
#: The range image (32FC1) and the label image (rgb8) of each scan.
RANGE_IMAGE = "~/debug/range_image"
LABEL_IMAGE = "~/debug/label_image"
#: Header stamp to published, in ms (``publish_timings``).
PIPELINE_LATENCY = "~/debug/pipeline_latency_ms"
#: The node's health report (``diagnostic_msgs/DiagnosticArray``), a global name.
DIAGNOSTICS = "/diagnostics"


def stage_time(stage: str) -> str:
    """The topic of one stage's time in ms (:data:`fmvnet_core.support.timing.SCAN_STAGES`)."""
    return f"~/debug/processing_time/{stage}_ms"


def qualified(topic: str, node: str = NODE_NAME) -> str:
    """``topic`` as a node named ``node`` (in the root namespace) publishes or hears it."""
    return f"/{node}/{topic[2:]}" if topic.startswith("~/") else topic


#: The fully qualified input and labelled output of the node under its own name.
INPUT_TOPIC = qualified(INPUT)
OUTPUT_TOPIC = qualified(LABELS)
