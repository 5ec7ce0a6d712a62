"""``fmvnet simstats SEQUENCE_DIR --scans A-B --seeds C-D``: per class, a real labelled
SemanticKITTI sequence's statistics beside the simulator's (:mod:`fmvnet_core.evaluation.class_stats`):
share of points, range, height above the ground and remission, then one line of gaps.

The simulated side is one sweep of each seed's street (:class:`~fmvnet_core.datasets.simulated.SimulatedSequence`),
the real side the chosen scans that have labels.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ..config import dataset_config
from ..datasets import ScanSequence
from ..datasets.registry import open_folder
from ..datasets.simulated import SimulatedSequence, parse_seed_range
from ..errors import DataError
from ..evaluation.class_stats import PointFeatures, class_statistics, gap, scan_features

DATASET = "semantickitti"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sequence", help="labelled SemanticKITTI sequence folder (velodyne/, labels/)")
    parser.add_argument("--scans", default="0-1", help="real scan range A-B (inclusive); default 0-1")
    parser.add_argument("--seeds", default="1000-1009", help="simulator seeds A-B, one sweep each; default 1000-1009")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def features(sequence: ScanSequence) -> PointFeatures:
    """The labelled points of every labelled scan of ``sequence``."""
    classes = dataset_config(DATASET).classes
    parts = []
    for index in range(len(sequence)):
        scan = sequence[index]
        if scan.labels is not None:
            parts.append(scan_features(scan.points, classes.to_train(scan.labels), classes.names))
    if not parts:
        raise DataError(f"simstats: none of the {len(sequence)} scans has labels")
    return PointFeatures.concatenate(parts)


def compute(real: ScanSequence, simulated: ScanSequence) -> dict[str, Any]:
    names = dataset_config(DATASET).classes.names
    real_stats = class_statistics(features(real), names)
    sim_stats = class_statistics(features(simulated), names)
    return {"real": real_stats, "simulated": sim_stats, "gap": gap(real_stats, sim_stats)}


def format_table(result: dict[str, Any]) -> str:
    """One row per class: real | simulated share, range, height and remission quantiles."""

    def cells(entry: dict[str, Any]) -> str:
        if not entry["points"]:
            return f"{entry['share']:6.2f} {'-':>16} {'-':>16} {'-':>16}"
        q = "{:5.1f}/{:4.1f}/{:4.1f}".format
        r = "{:4.2f}/{:4.2f}/{:4.2f}".format
        return (f"{entry['share']:6.2f} {q(*entry['range_quantiles']):>16} {q(*entry['height_quantiles']):>16} "
                f"{r(*entry['remission_quantiles']):>16}")

    head = f"{'share %':>6} {'range p10/50/90':>16} {'height p10/50/90':>16} {'remis p10/50/90':>16}"
    lines = [f"{'class':<14} | {'real':^57} | {'simulated':^57}", f"{'':<14} | {head} | {head}"]
    lines.append("-" * len(lines[1]))
    for name, real in result["real"].items():
        lines.append(f"{name:<14} | {cells(real)} | {cells(result['simulated'][name])}")
    lines.append("")
    lines.append("gap: " + ", ".join(f"{key} {value:.3g}" for key, value in result["gap"].items()))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    real = open_folder(DATASET, Path(args.sequence), args.scans)
    simulated = SimulatedSequence(parse_seed_range(args.seeds, "--seeds"), allow_demo_seed=True, option="--seeds")
    result = compute(real, simulated)
    print(json.dumps(result, indent=2) if args.json else format_table(result))
    return 0
