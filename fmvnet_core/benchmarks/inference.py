"""Inference latency of Fast FMVNet: ONNX Runtime (each available provider, fp32/fp16/int8) vs torch.

``python -m fmvnet_core.benchmarks.inference --scans /path/to/sequences/00``

The model is randomly initialised (latency does not depend on the weights) and exported with
``fmvnet_core.export`` -- so every timed ONNX file has passed the export self-check on the real
scans given. Inputs are those real scans' network tensors; each figure is the median (and 90th
percentile) of ``--repeats`` runs after warm-up, one (6, 64, W) image per run.
"""

from __future__ import annotations

import argparse
import itertools
import platform
import statistics
import tempfile
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from fmvnet_core.config import dataset_config
from fmvnet_core.benchmarks.preprocess import time_call
from fmvnet_core.engine import InferenceEngine, resolve_providers
from fmvnet_core.export import build_metadata, export_model, scan_tensors
from fmvnet_core.models import create_model
from fmvnet_core.options import parse_widths
from fmvnet_core.pipeline import PipelineConfig
from fmvnet_core.errors import DataError

ARCH = "fast_fmvnet"
DATASET = "semantickitti"


def _timed(step, tensors: list[np.ndarray], repeats: int) -> tuple[float, float]:
    """(median, p90) ms of ``step`` over the tensors in turn, after two warm-up calls beyond the
    engine's own."""
    inputs = itertools.cycle(tensors)
    times = time_call(lambda: step(next(inputs)), repeats, warmup=2)
    return statistics.median(times), float(np.percentile(times, 90))


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=Path, required=True, help="SemanticKITTI-layout sequence folder")
    parser.add_argument("--widths", nargs="+", default=["512,1024,2048"],
                        help="image widths, comma- or space-separated (default 512,1024,2048)")
    parser.add_argument("--precisions", nargs="+", default=["fp32", "fp16", "int8"])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--threads", type=int, default=None, help="intra-op threads (default: all cores)")
    args = parser.parse_args(argv)
    try:
        args.widths = parse_widths(",".join(args.widths))
    except DataError as err:
        parser.error(str(err))

    providers = resolve_providers(None)  # every available one, in the engine's order of preference
    num_classes = dataset_config(DATASET).classes.num_classes
    torch.manual_seed(0)
    model = create_model(ARCH, num_classes, aux_heads=False).eval()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"machine: {_cpu_name()}, {torch.get_num_threads()} torch threads; onnxruntime {ort.__version__}, "
          f"torch {torch.__version__}; {ARCH} random init, batch 1, median of {args.repeats} runs")
    rows = []
    with tempfile.TemporaryDirectory(prefix="fmvnet-bench-") as tmp:
        for width in args.widths:
            pipeline = PipelineConfig.from_dataset(DATASET, width=width)
            ids, tensors = scan_tensors(args.scans, pipeline, "0-2")
            _, calibration = scan_tensors(args.scans, pipeline, "3-5")
            with torch.inference_mode():
                rows.append((width, "torch eager", "fp32", *_timed(lambda t: model(torch.from_numpy(t)[None]),
                                                                   tensors, args.repeats), ""))
            for precision in args.precisions:
                path = Path(tmp) / f"{ARCH}_{width}_{precision}.onnx"
                meta = build_metadata(ARCH, "fmvnet", DATASET, pipeline, trained=False,
                                      training_data="untrained: random initialisation, benchmark only",
                                      precision=precision, dynamic_shape=False)
                check = export_model(model, meta, path, tensors, ids, calibration)
                note = f"agree {100 * check.argmax_agreement:.2f}%, max|dl| {check.max_abs_dlogit:.2g}"
                for provider in providers:
                    engine = InferenceEngine(path, providers=[provider], threads=args.threads)
                    rows.append((width, engine.providers[0].replace("ExecutionProvider", ""), precision,
                                 *_timed(engine.run, tensors, args.repeats), note))
                    print(f"  done 64x{width} {precision} {engine.providers[0]}", flush=True)
    print(f"\n{'image':>8} {'runtime':<12} {'prec':<5} {'median ms':>10} {'p90 ms':>8} {'FPS':>7}  verification")
    for width, runtime, precision, median, p90, note in rows:
        image = f"64x{width}"
        print(f"{image:>8} {runtime:<12} {precision:<5} {median:10.1f} {p90:8.1f} {1e3 / median:7.1f}  {note}")
    for width in args.widths:
        best = min((r for r in rows if r[0] == width), key=lambda r: r[3])
        print(f"best at 64x{width}: {best[1]} {best[2]} ({best[3]:.1f} ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
