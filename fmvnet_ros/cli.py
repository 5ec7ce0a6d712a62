"""The ``fmvnet`` command line: one entry point, one subcommand per job.

Each subcommand lives in its own module with ``add_arguments(parser)`` and ``run(args) -> int``;
modules are imported only when their subcommand runs, so ``fmvnet replay`` never loads torch
and ``fmvnet train`` never loads rclpy.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "stats": ("fmvnet_core.commands.stats", "K_ratio and upper-bound mIoU of SP vs SU++ (Table V)"),
    "viz": ("fmvnet_core.commands.viz", "write PNG range images (SP, SU++, SU++ +KNNI) of a scan"),
    "export": ("fmvnet_core.commands.export", "export a checkpoint to a self-describing ONNX file"),
    "train": ("fmvnet_core.commands.train", "train a model from a YAML config (torchrun for many GPUs)"),
    "eval": ("fmvnet_core.commands.eval", "per-class IoU of a checkpoint, ONNX model or labelled bag"),
    "kitti2bag": ("fmvnet_core.commands.kitti2bag", "write a KITTI sequence as a rosbag2 (MCAP) bag with rings"),
    "replay": ("fmvnet_ros.commands.replay", "run a bag through the pipeline, offline or live through the node"),
    "bench": ("fmvnet_ros.commands.bench", "per-stage latency over real scans or a bag"),
    "demo": ("fmvnet_ros.commands.demo", "simulate a sequence, replay it live through the node, report"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fmvnet", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (_module, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in COMMANDS:
        name = argv[0]
        module = importlib.import_module(COMMANDS[name][0])
        parser = argparse.ArgumentParser(prog=f"fmvnet {name}", description=COMMANDS[name][1])
        module.add_arguments(parser)
        return int(module.run(parser.parse_args(argv[1:])) or 0)
    build_parser().parse_args(argv)  # prints usage / the unknown-command error
    return 2


if __name__ == "__main__":
    sys.exit(main())
