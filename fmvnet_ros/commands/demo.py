"""``fmvnet demo``: the whole system on a machine with no data of its own, in well under 2 minutes.

1. Simulates a short HDL-64E sequence (:func:`fmvnet_core.simulation.simulator.simulate_sequence`: a seeded
   street, points stored ring by ring like KITTI, raw (skewed) sweeps with ground truth) and
   writes it as a bag with the ``fmvnet kitti2bag`` writer; ``--kitti DIR`` converts real
   KITTI scans instead.
2. Replays the bag live through ``fmvnet_node`` (its own process, reliable QoS), one scan at a
   time (``--lockstep``: CPU inference takes longer than a 10 Hz sweep, and the node would
   otherwise drop scans by design), and records the labelled clouds.
3. Writes the latency table, the per-class IoU against the ground truth, and PNG range images
   (range, predicted labels, ground truth) of the first scan, and ``comparison.png``: its ground
   truth | prediction | errors with its accuracy and mIoU and a legend of the classes shown.

Everything goes to ``--out`` (default ``./fmvnet_demo``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from fmvnet_core.config import dataset_config
from fmvnet_core.data.bag_scans import kitti_scans
from fmvnet_core.data.bags import DEFAULT_EPOCH_S, BagScan, read_clouds, stamp_to_ns, write_scan_bag
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.errors import DataError
from fmvnet_core.evaluation.metrics import ConfusionMatrix
from fmvnet_core.evaluation.scoring import evaluate_bags
from fmvnet_core.inference.engine import read_metadata
from fmvnet_core.projection.pipeline import PipelineConfig
from fmvnet_core.projection.views import range_images
from fmvnet_core.runtime.offline import parse_overrides, print_summary, resolve_model
from fmvnet_core.runtime.parameters import SHIPPED_MODEL
from fmvnet_core.runtime.topics import OUTPUT_TOPIC
from fmvnet_core.simulation.simulator import simulate_sequence
from fmvnet_core.support.images import comparison_panel, label_colors, range_colors, write_png
from fmvnet_core.support.outputs import make_folder, write_text
from fmvnet_core.support.progress import Progress
from fmvnet_ros.live import LiveReplay, replay_live

#: Rows are repeated so that a 64-row range image is comfortable to look at.
ROW_SCALE = 4


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("fmvnet_demo"), help="output folder (default ./fmvnet_demo)")
    parser.add_argument("--model", help=f"ONNX model (default: the shipped {SHIPPED_MODEL})")
    parser.add_argument("--kitti", type=Path, help="use this KITTI sequence folder instead of the simulator")
    parser.add_argument("--scans", type=int, default=3, help="number of scans (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="simulator seed (default 0)")
    parser.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default 100 + pid %% 100: a graph of its own)")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE", help="node parameter override")


def simulated_scans(num_scans: int, seed: int) -> list[BagScan]:
    """Raw (skewed, as a driver publishes them) simulated sweeps with ground truth and poses."""
    sensor = dataset_config("semantickitti").sensor
    scans = simulate_sequence(num_scans, seed)
    # rel_time is seconds from the mid-sweep reference instant; the time field counts from the sweep start.
    return [
        BagScan(
            stamp_ns=stamp_to_ns(DEFAULT_EPOCH_S + scan.stamp),
            points=scan.raw_points,
            ring_index=scan.ring_index,
            time=(scan.rel_time + sensor.scan_period_s / 2).astype(np.float32),
            labels=scan.labels_raw,
            pose=scan.pose,
        )
        for scan in scans
    ]


def write_images(input_bag: Path, labelled_bag: Path, out: Path, model: Path) -> list[Path]:
    """PNGs of the first labelled scan (:func:`~fmvnet_core.projection.views.range_images`): SU++
    range (with the model's KNNI, if it has one), predicted labels, and where the input has them,
    ground truth and the comparison panel (:func:`~fmvnet_core.support.images.comparison_panel`)."""
    metadata = read_metadata(model)
    pipeline = PipelineConfig.from_dict(metadata.pipeline)
    classes = dataset_config(metadata.dataset).classes
    colors = metadata.colors_array
    cloud = next(iter(read_clouds(labelled_bag, OUTPUT_TOPIC))).cloud
    points = np.stack([cloud[n] for n in ("x", "y", "z", "intensity")], axis=1).astype(np.float32)
    rings = cloud["ring"].astype(np.int32)
    predicted = range_images(points, rings, pipeline, cloud["label"], views=("su", "su_knni"))
    su, shown = predicted["su"], predicted.get("su_knni", predicted["su"])
    assert su.labels is not None  # labels were given
    images = {"range": np.repeat(range_colors(shown.values[0], shown.mask), ROW_SCALE, axis=0),
              "predicted_labels": np.repeat(label_colors(su.labels, su.mask, colors), ROW_SCALE, axis=0)}
    truth = next(iter(read_clouds(input_bag))).cloud
    if "label" in (truth.dtype.names or ()):
        truth_ids = classes.to_train(truth["label"])
        truth_labels = range_images(points, rings, pipeline, truth_ids, views=("su",))["su"].labels
        assert truth_labels is not None
        images["ground_truth"] = np.repeat(label_colors(truth_labels, su.mask, colors), ROW_SCALE, axis=0)
        matrix = ConfusionMatrix(classes.num_classes)
        matrix.update(truth_ids, cloud["label"])
        images["comparison"] = comparison_panel(truth_labels, su.labels, su.mask, colors, classes.names,
                                                f"first scan, {model.name}", matrix.accuracy(),
                                                matrix.miou(present_only=True), ROW_SCALE)
    return [write_png(out / f"{name}.png", rgb) for name, rgb in images.items()]


def run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    out: Path = args.out
    model = resolve_model(args.model)
    overrides = parse_overrides(args.param)
    if args.scans < 1:
        raise DataError(f"--scans must be >= 1, got {args.scans}")
    if out.exists() and any(out.iterdir()):
        raise DataError(f"{out} exists and is not empty; remove it or choose another --out")
    make_folder(out, "the --out folder")
    input_bag, labelled_bag = out / "input_bag", out / "labelled_bag"
    if args.kitti is not None:
        sequence = SemanticKittiSequence(args.kitti, f"0-{args.scans - 1}")
        scans = kitti_scans(sequence, dataset_config(sequence.dataset).sensor, DEFAULT_EPOCH_S, skew=False)
        count = len(sequence)
        source = f"{count} KITTI scans from {args.kitti}"
    else:
        print(f"simulating {args.scans} HDL-64E scans (seed {args.seed}) ...", file=sys.stderr)
        simulated = simulated_scans(args.scans, args.seed)
        scans = iter(simulated)
        count = len(simulated)
        source = f"{count} simulated HDL-64E scans (seed {args.seed})"
    write_scan_bag(input_bag, scans, on_scan=Progress(count, "writing bag").update)
    domain = args.domain_id if args.domain_id is not None else 100 + os.getpid() % 100
    summary = replay_live(LiveReplay(input_bag, labelled_bag, model, lockstep=True, domain_id=domain,
                                     log_dir=out, overrides=overrides, timeout=120.0))
    has_truth = "label" in (next(iter(read_clouds(input_bag))).cloud.dtype.names or ())
    matrix, scored = evaluate_bags(input_bag, labelled_bag, read_metadata(model).dataset) if has_truth else (None, 0)
    images = write_images(input_bag, labelled_bag, out, model)
    names = dataset_config(read_metadata(model).dataset).classes.names
    write_text(out / "latency.json", json.dumps(summary.as_dict(), indent=2), "latency table")
    print(f"\nfmvnet demo: {source} through fmvnet_node with {model}")
    print_summary(summary)
    if matrix is not None:
        write_text(out / "iou.txt", matrix.table(names) + "\n", "IoU table")
        print(f"\nper-class IoU over {scored} scans (ground truth of the input bag):")
        print(matrix.table(names))
    else:
        print("\nno ground-truth labels in the input: IoU not computed")
    print(f"\ninput bag:     {input_bag}")
    print(f"latency table: {out / 'latency.json'}")
    if matrix is not None:
        print(f"IoU table:     {out / 'iou.txt'}")
    for path in images:
        print(f"image:         {path}")
    print(f"done in {time.perf_counter() - started:.1f} s")
    return 0 if summary.received == summary.published else 3
