"""``fmvnet replay``: run a bag's clouds through the segmentation, offline or live through the node.

Offline (default, :mod:`fmvnet_core.runtime.offline`): every cloud of the bag goes through the node's
own per-scan path (:func:`fmvnet_core.runtime.scan_input.read_scan`, :class:`fmvnet_core.projection.pipeline.Pipeline`
and :class:`fmvnet_core.inference.engine.InferenceEngine` configured from the model metadata,
:func:`fmvnet_core.runtime.scan_io.write_labelled`) without any ROS graph.

``--live`` (:mod:`fmvnet_ros.live`): starts ``fmvnet_node`` as its own process (the installed executable beside
``sys.executable``, ``config/fmvnet_node.yaml`` plus reliable QoS overrides), publishes the
bag's clouds with rclpy at the recorded rate (``--rate`` scales it; ``--lockstep`` sends each
scan once the previous result came back, so a slow CPU drops nothing), records what the
node publishes and reports received / dropped scans and the end-to-end latency (receive time
minus publish time of each scan, matched by header stamp).

Both write ``--out``: a bag with every message of the input bag plus the labelled clouds on
``/fmvnet_node/output/labels`` (the node's ``~/output/labels`` layout: input fields, then
``rgb``, ``confidence``, ``label`` = train id). A labelled cloud is logged at its input's log
time, so the bag keeps the recording's clock and order (live latencies are in the summary).

Exit status: 0 when every cloud came back labelled, 3 when some were dropped or skipped
(the labelled bag is still written), 1 on bad input or when the node cannot start.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fmvnet_core.data import bags
from fmvnet_core.runtime.offline import NODE_PARAMS_FILE, node_parameters, parse_overrides, print_summary, replay_offline, resolve_model
from fmvnet_core.runtime.parameters import SHIPPED_MODEL
from fmvnet_ros.live import LiveReplay, replay_live


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="input bag with sensor_msgs/PointCloud2 clouds")
    parser.add_argument("--out", type=Path, help="labelled bag to write (default: BAG_labelled)")
    parser.add_argument("--model", help=f"ONNX model from `fmvnet export` (default: the shipped {SHIPPED_MODEL})")
    parser.add_argument("--topic", help="cloud topic of the bag (default: its only PointCloud2 topic)")
    parser.add_argument("--live", action="store_true", help="replay through a running fmvnet_node process")
    parser.add_argument("--rate", type=float, default=1.0, help="--live: playback speed factor (default 1 = recorded rate)")
    parser.add_argument("--lockstep", action="store_true", help="--live: publish each scan once the previous result arrived")
    parser.add_argument("--params-file", type=Path, help=f"node parameter file (default config/{NODE_PARAMS_FILE})")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                        help="node parameter override (both modes), e.g. -p max_points:=200000; repeatable")
    parser.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID for --live (default: $ROS_DOMAIN_ID or 0)")
    parser.add_argument("--timeout", type=float, default=30.0, help="--live: seconds to wait for a result before counting it lost")
    parser.add_argument("--storage", choices=bags.STORAGES, default="mcap", help="storage of the output bag")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    out = args.out if args.out is not None else args.bag.with_name(args.bag.name + "_labelled")
    model = resolve_model(args.model)
    overrides = parse_overrides(args.param)
    settings = node_parameters(args.params_file, overrides)  # the node's own checks, in both modes
    if args.live:
        summary = replay_live(LiveReplay(args.bag, out, model, topic=args.topic, rate=args.rate, lockstep=args.lockstep,
                                         params=args.params_file, domain_id=args.domain_id, timeout=args.timeout,
                                         storage=args.storage, overrides=overrides))
    else:
        summary = replay_offline(args.bag, out, model, settings, args.topic, args.storage)
    print_summary(summary, args.json)
    return 0 if summary.received == summary.published else 3
