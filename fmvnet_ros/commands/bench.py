"""``fmvnet bench``: per-scan latency of every stage, over real scans or the clouds of a bag (what
it measures and how: :mod:`fmvnet_ros.benchmarks.offline_stages`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fmvnet_core.inference.precision import PRECISION_CHOICES
from fmvnet_ros.benchmarks.offline_stages import StageBench, format_report, run_bench


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--kitti", type=Path, help="KITTI / SemanticKITTI sequence folder")
    source.add_argument("--bag", type=Path, help="bag with PointCloud2 clouds (e.g. from fmvnet kitti2bag)")
    parser.add_argument("--scans", help="--kitti: inclusive scan range A-B")
    parser.add_argument("--topic", help="--bag: cloud topic (default: its only one)")
    parser.add_argument("--height", type=int, help="pre-processing image height (default: the model's, else the sensor's rings)")
    parser.add_argument("--width", type=int, help="pre-processing image width (default: the model's, else the sensor's)")
    parser.add_argument("--model", help="ONNX model to time inference with (default: the shipped one, if present)")
    parser.add_argument("--no-inference", action="store_true", help="time pre- and post-processing only, even with a model")
    parser.add_argument("--providers", nargs="+", help="ONNX Runtime providers in order, e.g. cuda cpu")
    parser.add_argument("--precision", choices=PRECISION_CHOICES, default="auto",
                        help="inference precision (default auto, as the node)")
    parser.add_argument("--threads", type=int, default=0, help="inference threads (0 = the runtime's default)")
    parser.add_argument("--repeat", type=int, default=3, help="times each scan is processed (default 3)")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE", help="node parameter override")
    parser.add_argument("--default-allocator", action="store_true",
                        help="leave glibc's allocator settings as they are (default: keep freed memory, as the node)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--png", type=Path, help="write a latency histogram PNG here, and the stage chart beside it (NAME_stages.png)")


def run(args: argparse.Namespace) -> int:
    bench = StageBench(kitti=args.kitti, bag=args.bag, scans=args.scans, topic=args.topic, height=args.height,
                       width=args.width, model=args.model, no_inference=args.no_inference, providers=args.providers,
                       precision=args.precision, threads=args.threads, repeat=args.repeat, params=args.param,
                       default_allocator=args.default_allocator, png=args.png)
    result = run_bench(bench)
    print(json.dumps(result, indent=2) if args.json else format_report(result))
    return 0
