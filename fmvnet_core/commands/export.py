"""``fmvnet export [CHECKPOINT] OUT.onnx``: a checkpoint (or ``--random-init ARCH``) -> verified ONNX.

``--dataset`` gives the class map (and normalisation), ``--sensor`` the image geometry (a profile of
config/sensors.yaml: its rings are the height), independently: ``--sensor vlp32c`` makes a
SemanticKITTI-class 32-row model. Verification runs on ``--verify-scans`` (recordings of that sensor)
or, without them, on simulated scans of the sensor's profile.
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import replace
from pathlib import Path

import torch

from fmvnet_core.config import dataset_config, dataset_names, sensor_profile, sensor_profiles
from fmvnet_core.errors import DataError, UsageError
from fmvnet_core.inference.export import build_metadata, export_model, load_checkpoint
from fmvnet_core.inference.verification import THRESHOLDS, scan_tensors, simulated_tensors
from fmvnet_core.models import STEMS, create_model, model_names
from fmvnet_core.projection.pipeline import PipelineConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("paths", nargs="+", metavar="[CHECKPOINT] OUT.onnx",
                        help="training checkpoint and output file (only OUT.onnx with --random-init)")
    parser.add_argument("--random-init", metavar="ARCH", choices=model_names(),
                        help="export an untrained, randomly initialised model (tests, benchmarks)")
    parser.add_argument("--stem", choices=STEMS, default="fmvnet", help="stem of the --random-init model")
    parser.add_argument("--seed", type=int, default=0, help="seed of the --random-init weights")
    parser.add_argument("--dataset", choices=dataset_names(), default=None,
                        help="class map and image geometry (default: the checkpoint's, else semantickitti)")
    parser.add_argument("--sensor", choices=sorted(sensor_profiles()), default=None,
                        help="sensor profile of the images: its rings are the height, its width the default width "
                             "(default: the checkpoint's, else the dataset's sensor)")
    parser.add_argument("--height", type=int, help="range-image height (default: the pipeline's; not with --sensor)")
    parser.add_argument("--width", type=int, help="range-image width (default: the sensor's or the pipeline's)")
    parser.add_argument("--dynamic", action="store_true", help="accept any image height and width")
    parser.add_argument("--precision", choices=sorted(THRESHOLDS), default="fp32")
    parser.add_argument("--verify-scans", type=Path, metavar="DIR",
                        help="sequence folder of the dataset (nuScenes: its root) recorded with the sensor, to verify "
                             "the export on (default: simulated scans of the sensor's profile)")
    parser.add_argument("--verify-range", default="0-2", metavar="A-B", help="scans of DIR (or simulated sweeps) to verify on")
    parser.add_argument("--calib-scans", type=Path, metavar="DIR", help="int8: sequence folder to calibrate on")
    parser.add_argument("--calib-range", default="0-31", metavar="A-B", help="int8: scans of the calibration DIR")


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.dynamic and (args.height or args.width):
        raise UsageError("--dynamic and --height/--width are exclusive")
    if args.sensor and args.height:
        raise UsageError(f"--sensor {args.sensor} gives the height (its rings); leave out --height")
    if args.random_init:
        if len(args.paths) != 1:
            raise UsageError("with --random-init give only OUT.onnx")
        out = Path(args.paths[0])
        dataset = args.dataset or "semantickitti"
        pipeline = PipelineConfig.from_dataset(dataset)
        torch.manual_seed(args.seed)
        model = create_model(args.random_init, dataset_config(dataset).classes.num_classes, stem=args.stem,
                             aux_heads=False).eval()
        arch, stem, trained, info = args.random_init, args.stem, False, {"seed": args.seed}
        training_data = f"untrained: random initialisation (seed {args.seed}); for tests and benchmarks only"
    else:
        if len(args.paths) != 2:
            raise UsageError("give CHECKPOINT and OUT.onnx (or --random-init ARCH OUT.onnx)")
        checkpoint, out = Path(args.paths[0]), Path(args.paths[1])
        model, info = load_checkpoint(checkpoint)
        dataset = args.dataset or info["dataset"]
        if "pipeline" in info:
            pipeline = PipelineConfig.from_dict(info["pipeline"])
        else:
            pipeline = PipelineConfig.from_dataset(dataset)
        arch, stem, trained = info["arch"], info.get("stem", "fmvnet"), True
        info = {k: v for k, v in info.items() if isinstance(v, (int, float, str, bool))}
        info["source"] = checkpoint.name
        training_data = info.get("training_data") or f"{dataset} checkpoint {checkpoint.name}"
    sensor = args.sensor or info.get("sensor") or dataset_config(dataset).sensor.name
    if args.sensor:
        pipeline = pipeline.with_sensor(sensor_profile(args.sensor), args.width)
    elif args.height or args.width:
        pipeline = replace(pipeline, height=args.height or pipeline.height, width=args.width or pipeline.width)
    metadata = build_metadata(arch, stem, dataset, pipeline, trained=trained, training_data=training_data,
                              precision=args.precision, dynamic_shape=args.dynamic, checkpoint=info, sensor=sensor)
    if args.verify_scans is None:
        verify_ids, verify_tensors = simulated_tensors(sensor, pipeline, args.verify_range, dataset)
    else:
        try:
            verify_ids, verify_tensors = scan_tensors(args.verify_scans, pipeline, args.verify_range, dataset)
        except DataError as err:
            raise DataError(f"--verify-scans {args.verify_scans}: {err}; give scans of the {sensor} "
                            f"({pipeline.height} rings), or leave --verify-scans out to verify on simulated "
                            f"{sensor} scans") from err
    calibration = None
    if args.precision == "int8":
        if args.calib_scans is None:
            raise UsageError("--precision int8 needs --calib-scans DIR")
        calibration = scan_tensors(args.calib_scans, pipeline, args.calib_range, dataset)[1]
    result = export_model(model, metadata, out, verify_tensors, verify_ids, calibration)
    print(f"verification {result.summary()}")
    print(f"wrote {out} ({arch}, {args.precision}, {sensor} {pipeline.height}x{pipeline.width}"
          f"{', dynamic size' if args.dynamic else ''}, {'trained' if trained else 'UNTRAINED random init'})")
    return 0
