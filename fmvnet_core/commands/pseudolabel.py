"""``fmvnet pseudolabel MODEL SEQUENCE OUT --scans A-B``: a teacher model's labels for unlabelled scans.

Writes OUT, a SemanticKITTI sequence folder that links SEQUENCE's point clouds, calibration,
poses, times and ground-truth labels, and holds MODEL's labels (raw ids, through the run-time
pipeline and NLA) for the scans A-B, which must have no ground truth. Point a training config's
``data.root`` at OUT's dataset root (``OUT/../..``) to train a student on them: distillation by
pseudo-labels (``fmvnet_core.training.pseudolabels``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..training.pseudolabels import write_pseudo_labels


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", type=Path, help="the teacher: an ONNX model from fmvnet export")
    parser.add_argument("sequence", type=Path, help="SemanticKITTI sequence folder (velodyne/, labels/, ...)")
    parser.add_argument("out", type=Path, help="new sequence folder to write (e.g. ROOT/sequences/00)")
    parser.add_argument("--scans", required=True, help="inclusive range A-B of scans without ground truth")


def run(args: argparse.Namespace) -> int:
    written = write_pseudo_labels(args.model, args.sequence, args.out, args.scans)
    print(f"{args.out}: {args.model.name}'s labels for scans {', '.join(written)}; "
          f"the other files link {args.sequence}")
    return 0
