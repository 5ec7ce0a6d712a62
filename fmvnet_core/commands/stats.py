"""``fmvnet stats SEQUENCE_DIR``: the paper's Table V on a sequence (SemanticKITTI by default).

The folder is read with ``--dataset``'s adapter (:func:`fmvnet_core.datasets.registry.open_folder`);
rings are the dataset's own where it stores them, else RIG's. SK settings need poses and times.
For SP and SU++, on the scans as stored (deskewed, DSK) and re-skewed (SK, ``fmvnet_core.scan.skew``),
at each width: K_ratio (Eq. (12), kept points over all points of the chosen scans)
and, over the chosen scans that have labels, the upper-bound mIoU (Sec. IV-D2). The mIoU averages
the classes present in the chosen scans' ground truth (on a few scans the semantic-kitti-api
mean over all 19 classes would mostly measure which classes are absent); ``--json`` gives both.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import DatasetConfig, SensorProfile, dataset_config
from ..datasets import Scan, ScanSequence
from ..datasets.registry import open_folder
from ..errors import FmvnetError
from ..evaluation.metrics import ConfusionMatrix, upper_bound_labels
from ..projection.projection import EMPTY, Projection, scan_unfolding, spherical_projection
from ..scan.rings import checked_ring_indices
from ..scan.skew import skew_sequence_scan
from ..support.options import parse_widths
from ..training.setting import PAPER_SETTINGS, parse_setting

#: The settings of Table V (the paper's, without KNNI), in its order.
SETTINGS = tuple(name for name in PAPER_SETTINGS if not parse_setting(name).knni)
PAPER_LABELS = {"sp_dsk": "SP+DSK", "sp_sk": "SP+SK", "su_dsk": "SU+++DSK", "su_sk": "SU+++SK"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sequence", help="sequence folder of --dataset, e.g. SemanticKITTI's (velodyne/, labels/, poses.txt ...)")
    parser.add_argument("--scans", help="scan range A-B (inclusive), default all")
    parser.add_argument("--widths", default="512,1024,2048", help="comma-separated image widths")
    parser.add_argument("--dataset", default="semantickitti", help="dataset of the folder: its adapter, classes and sensor (config/datasets/<name>.yaml)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def compute(sequence: ScanSequence, widths: list[int]) -> dict[str, Any]:
    """The numbers of Table V for ``sequence`` (classes and sensor of its dataset); SK
    settings need poses and times."""
    config = dataset_config(sequence.dataset)
    poses, times = getattr(sequence, "poses_lidar", None), getattr(sequence, "times", None)
    can_skew = poses is not None and times is not None
    settings = [name for name in SETTINGS if can_skew or not parse_setting(name).skewed]
    tally = _Tally.empty(settings, widths, config.classes.num_classes)
    scans = []
    for index in range(len(sequence)):
        scan = sequence[index]
        ring_index, summary = _rings(scan, config.sensor)
        scans.append(summary)
        skewed = None
        if can_skew:
            assert poses is not None and times is not None
            number = sequence.scan_number(index) if hasattr(sequence, "scan_number") else index
            skewed = skew_sequence_scan(scan.points, poses, times, number, config.sensor.scan_period_s)
        tally.add(scan, ring_index, skewed, config)
    return tally.result(scans)


def _rings(scan: Scan, sensor: SensorProfile) -> tuple[np.ndarray, dict[str, Any]]:
    """The scan's ring indices (the dataset's where it stores them, else RIG's) and its line of
    the ``scans`` list."""
    if scan.ring_index is not None:  # stored by the dataset
        ring_index = scan.ring_index
        per_ring = np.bincount(ring_index)
        num_rings, max_ring_points = len(per_ring), int(per_ring.max(initial=0))
    else:
        rings = checked_ring_indices(scan.points, sensor.num_rings, sensor.max_ring_points, f"scan {scan.scan_id}")
        ring_index, num_rings, max_ring_points = rings.ring_index, rings.num_rings, rings.max_ring_points
    summary = {
        "scan": scan.scan_id,
        "num_points": int(len(scan.points)),
        "num_rings": num_rings,
        "max_ring_points": max_ring_points,
        "labelled": scan.labels is not None,
    }
    return ring_index, summary


@dataclass
class _Tally:
    """Kept points and upper-bound confusion per (setting, width), over the scans added so far."""

    settings: list[str]
    widths: list[int]
    kept: dict[tuple[str, int], int]
    matrices: dict[tuple[str, int], ConfusionMatrix]
    total_points: int = 0
    labelled: int = 0

    @classmethod
    def empty(cls, settings: list[str], widths: list[int], num_classes: int) -> _Tally:
        return cls(settings, widths, {(s, w): 0 for s in settings for w in widths},
                   {(s, w): ConfusionMatrix(num_classes) for s in settings for w in widths})

    def add(self, scan: Scan, ring_index: np.ndarray, skewed: np.ndarray | None, config: DatasetConfig) -> None:
        """One scan, projected in every setting at every width (``skewed``: its re-skewed points)."""
        sensor = config.sensor
        self.total_points += len(scan.points)
        labels = config.classes.to_train(scan.labels) if scan.labels is not None else None
        self.labelled += labels is not None
        for setting in self.settings:
            parsed = parse_setting(setting)
            points = skewed if parsed.skewed else scan.points
            assert points is not None  # SK settings only when the scan could be skewed
            for width in self.widths:
                projection: Projection
                if parsed.projection == "sp":
                    projection = spherical_projection(
                        points, sensor.num_rings, width, sensor.fov_up_deg, sensor.fov_down_deg
                    )
                else:
                    # The laser of a point does not change when it is re-skewed: same rings.
                    projection = scan_unfolding(points, ring_index, sensor.num_rings, width)
                self.kept[setting, width] += int(np.count_nonzero(projection.pixel_point != EMPTY))
                if labels is not None:
                    self.matrices[setting, width].update(labels, upper_bound_labels(labels, projection))

    def result(self, scans: list[dict[str, Any]]) -> dict[str, Any]:
        """``--json``'s object: K_ratio and upper-bound mIoU per setting and width, and the scans."""
        result: dict[str, Any] = {"settings": {}, "scans": scans}
        for setting in self.settings:
            result["settings"][setting] = {
                str(width): {
                    "k_ratio": 100.0 * self.kept[setting, width] / self.total_points,
                    "upper_bound_miou": (100.0 * self.matrices[setting, width].miou(present_only=True)
                                         if self.labelled else None),
                    "upper_bound_miou_all_classes": (100.0 * self.matrices[setting, width].miou()
                                                     if self.labelled else None),
                }
                for width in self.widths
            }
        return result


def format_table(result: dict[str, Any], widths: list[int], height: int = 64) -> str:
    header = f"{'method':<10}" + "".join(f" | {f'{height}x{w}':^17}" for w in widths)
    sub = f"{'':<10}" + "".join(f" | {'K_ratio':>8} {'mIoU':>8}" for _ in widths)
    lines = [header, sub, "-" * len(sub)]
    for setting, per_width in result["settings"].items():
        cells = []
        for width in widths:
            cell = per_width[str(width)]
            miou = cell["upper_bound_miou"]
            cells.append(f" | {cell['k_ratio']:8.2f} {'-' if miou is None else f'{miou:.2f}':>8}")
        lines.append(f"{PAPER_LABELS[setting]:<10}" + "".join(cells))
    lines.append("")
    num_labelled = sum(scan["labelled"] for scan in result["scans"])
    lines.append(
        f"K_ratio: % of kept points over {len(result['scans'])} scans; mIoU: % upper bound over the "
        f"{num_labelled} labelled scans, classes present in their ground truth"
    )
    lines.append("")
    lines.append(f"{'scan':<8} {'points':>8} {'rings':>6} {'max ring pts':>13} {'labels':>7}")
    for scan in result["scans"]:
        lines.append(
            f"{scan['scan']:<8} {scan['num_points']:8d} {scan['num_rings']:6d} "
            f"{scan['max_ring_points']:13d} {'yes' if scan['labelled'] else 'no':>7}"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    try:
        widths = parse_widths(args.widths)
        sequence = open_folder(args.dataset, Path(args.sequence), args.scans)
        result = compute(sequence, widths)
    except FmvnetError as err:
        print(f"fmvnet stats: {err}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_table(result, widths, dataset_config(sequence.dataset).sensor.num_rings))
    return 0
