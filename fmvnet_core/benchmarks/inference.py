"""Inference latency of the model family: architectures x execution providers x precisions, interleaved.

    python -m fmvnet_core.benchmarks.inference --scans /path/to/sequences/00 [--widths 512,2048]
        [--archs fast_fmvnet,cpu_fmvnet_p24] [--files fp32,int8] [--precisions fp32,bf16,fp16]
        [--model FILE.onnx ...] [--repeats 10] [--json]

Every provider this onnxruntime can run (TensorRT, CUDA, OpenVINO, CPU) is tried in every
precision it offers; the model files are random-init models of each of ``--archs`` exported (and
so verified on the real scans given) by ``fmvnet_core.inference.export`` in each of ``--files``,
or the ``--model`` files (of one image size: trained models, a model and its int8 export).
Inputs are the network tensors of real scans. All configurations of one width, every
architecture's included, are timed interleaved, one call each in turn and the order reversed
every round, because this kind of machine drifts from minute to minute; each figure is the
median (and 90th percentile) over ``--repeats`` rounds after warm-up. ``x ref`` is the speed-up
over the reference row, ONNX Runtime's CPU provider on the first model's fp32 file; ``agreement``
is the share of valid pixels whose label equals that of the row's own model on ONNX Runtime's CPU
provider in fp32 (files exported from the same weights count as one model).
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import onnxruntime as ort

from fmvnet_core.benchmarks.options import positive
from fmvnet_core.config import dataset_config
from fmvnet_core.errors import DataError, FmvnetError
from fmvnet_core.inference.engine import InferenceEngine, read_metadata
from fmvnet_core.inference.metadata import ModelError
from fmvnet_core.inference.precision import label_agreement
from fmvnet_core.inference.providers import PROVIDERS
from fmvnet_core.inference.verification import scan_tensors
from fmvnet_core.projection.pipeline import PipelineConfig
from fmvnet_core.support.options import parse_widths
from fmvnet_core.support.timing import cpu_description, interleaved_ms

DATASET = "semantickitti"
FILE_PRECISIONS = ("fp32", "fp16", "int8")


@dataclass(frozen=True)
class Row:
    image: str  # "64x512"
    model: str  # the architecture
    file: str  # the model file's precision
    provider: str
    precision: str  # what the engine runs it in
    median_ms: float
    p90_ms: float
    speedup: float  # over the reference row (ONNX Runtime CPU on the first model's fp32 file), same rounds
    agreement: float  # of labels with the same model's on ONNX Runtime CPU fp32, over valid pixels


def engines_for(path: Path, precisions: tuple[str, ...], threads: int | None) -> tuple[list[InferenceEngine], list[str]]:
    """One engine per (provider, precision) that runs ``path`` here, and why the others do not."""
    file_precision = read_metadata(path).precision
    engines, skipped = [], []
    for spec in PROVIDERS:
        wanted = [p for p in spec.precisions if p in precisions] if file_precision == "fp32" else [file_precision]
        for precision in wanted:
            try:
                engine = InferenceEngine(path, [spec.name], threads, "auto" if file_precision != "fp32" else precision)
            except ModelError as err:
                skipped.append(f"{spec.short} {precision}: {err}")
                continue
            if engine.provider != spec.name:  # fell back to the CPU: that row is timed on its own
                skipped.append(f"{spec.short} {precision}: {'; '.join(engine.skipped)}")
                continue
            engines.append(engine)
    return engines, skipped


def time_interleaved(engines: list[InferenceEngine], tensors: list[np.ndarray], repeats: int) -> list[list[float]]:
    """ms of each engine per round: every engine runs the round's tensor in turn, the order
    reversed each round (two untimed rounds first)."""
    return interleaved_ms([engine.run for engine in engines], tensors, repeats, warm_rounds=2)


def random_models(
    folder: Path, width: int, files: list[str], scans: Path, arch: str
) -> tuple[list[Path], list[np.ndarray], list[str]]:
    """Random-init ``arch`` files at ``width`` in each precision of ``files`` (exported and
    verified on scans 0-2, int8 calibrated on 3-5), the tensors of scans 0-2, and why a file is
    missing: its export failed verification (a random-init model's int8 labels can agree with
    fp32's on fewer pixels than the threshold), which skips that file, not the benchmark."""
    import torch  # only to make the models; the timed path is ONNX Runtime's

    from fmvnet_core.inference.export import ExportError, build_metadata, export_model
    from fmvnet_core.models import create_model

    torch.manual_seed(0)
    model = create_model(arch, dataset_config(DATASET).classes.num_classes, aux_heads=False).eval()
    pipeline = PipelineConfig.from_dataset(DATASET, width=width)
    ids, tensors = scan_tensors(scans, pipeline, "0-2")
    _, calibration = scan_tensors(scans, pipeline, "3-5") if "int8" in files else ([], [])
    paths, skipped = [], []
    for precision in files:
        path = folder / f"{arch}_64x{width}_{precision}.onnx"
        meta = build_metadata(arch, "fmvnet", DATASET, pipeline, trained=False,
                              training_data="untrained: random initialisation, benchmark only",
                              precision=precision, dynamic_shape=False)
        try:
            export_model(model, meta, path, tensors, ids, calibration or None)
        except ExportError as err:
            skipped.append(f"{path.name}: not exported: {err}")
            continue
        paths.append(path)
    return paths, tensors, skipped


def benchmark_width(paths: list[Path], tensors: list[np.ndarray], precisions: tuple[str, ...], repeats: int,
                    threads: int | None) -> tuple[list[Row], list[str]]:
    engines: list[InferenceEngine] = []
    skipped: list[str] = []
    for path in paths:
        found, why = engines_for(path, precisions, threads)
        engines += found
        skipped += [f"{path.name}: {w}" for w in why]
    files = [engine.metadata.precision for engine in engines]
    # Files exported from the same weights (fp32 and int8 of one checkpoint) are one model, whose
    # reference is ONNX Runtime's CPU kernels on its fp32 file (or on the one file it has).
    keys = [_model_key(engine) for engine in engines]
    cpu = [i for i, e in enumerate(engines) if e.provider == "CPUExecutionProvider"]
    references = {}
    for key in dict.fromkeys(keys):
        own = [i for i in cpu if keys[i] == key]
        index = next((i for i in own if files[i] == "fp32"), own[0])
        references[key] = (index, [engines[index].run(tensor)[0] for tensor in tensors])
    times = time_interleaved(engines, tensors, repeats)
    base = statistics.median(times[references[keys[0]][0]])
    image = f"{tensors[0].shape[1]}x{tensors[0].shape[2]}"
    rows = []
    for engine, key, file, ms in zip(engines, keys, files, times):
        median = statistics.median(ms)
        rows.append(Row(image, engine.metadata.architecture, file, engine.provider.replace("ExecutionProvider", ""),
                        engine.precision, median, float(np.percentile(ms, 90)), base / median,
                        label_agreement([engine.run(t)[0] for t in tensors], references[key][1], tensors)))
    return rows, skipped


def _model_key(engine: InferenceEngine) -> str:
    meta = engine.metadata
    return json.dumps([meta.architecture, meta.training_data, meta.checkpoint], sort_keys=True)


def format_table(rows: list[Row]) -> str:
    lines = [f"{'image':>8} {'model':<16} {'file':<5} {'provider':<10} {'runs in':<7} {'median ms':>10} {'p90 ms':>8} "
             f"{'x ref':>7} {'agreement':>10}"]
    for r in rows:
        lines.append(f"{r.image:>8} {r.model:<16} {r.file:<5} {r.provider:<10} {r.precision:<7} {r.median_ms:10.1f} "
                     f"{r.p90_ms:8.1f} {r.speedup:7.2f} {100 * r.agreement:9.2f}%")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=Path, required=True, help="SemanticKITTI-layout sequence folder (scans 0-5)")
    parser.add_argument("--widths", default="512,2048", help="image widths of the random-init models (default 512,2048)")
    parser.add_argument("--archs", default="fast_fmvnet",
                        help="architectures of the random-init models, the first the reference (default fast_fmvnet)")
    parser.add_argument("--files", default="fp32", help="precisions of the random-init model files: fp32, fp16, int8")
    parser.add_argument("--precisions", default="fp32,bf16,fp16", help="runtime precisions to try on fp32 files")
    parser.add_argument("--model", type=Path, nargs="+", help="time these model files instead of random-init ones")
    parser.add_argument("--repeats", type=positive, default=10, help="timed rounds (default 10)")
    parser.add_argument("--threads", type=int, default=None, help="inference threads (default: the runtime's)")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args(argv)
    try:
        widths = parse_widths(args.widths)
    except DataError as err:
        parser.error(str(err))
    files = [f for f in args.files.split(",") if f]
    precisions = tuple(p for p in args.precisions.split(",") if p)
    if bad := sorted(set(files) - set(FILE_PRECISIONS)):
        parser.error(f"--files: unknown precision {', '.join(bad)} (have {', '.join(FILE_PRECISIONS)})")
    archs = [a for a in args.archs.split(",") if a]
    if args.model is None:
        from fmvnet_core.models import ARCHITECTURES  # torch: only where models are made, as in random_models

        if bad := sorted(set(archs) - set(ARCHITECTURES)):
            parser.error(f"--archs: unknown architecture {', '.join(bad)} (have {', '.join(ARCHITECTURES)})")
    logging.getLogger("fmvnet_core.inference.engine").setLevel(logging.ERROR)  # the skipped ones are listed below
    models = ", ".join(map(str, args.model)) if args.model else ", ".join(archs) + " random init"
    header = (f"machine: {cpu_description()}; onnxruntime {ort.__version__}; {models}, "
              f"batch 1, median of {args.repeats} interleaved rounds, threads {args.threads or 'default'}")
    rows, skipped = [], []
    try:
        with tempfile.TemporaryDirectory(prefix="fmvnet-bench-") as tmp:
            if args.model is not None:
                meta = read_metadata(args.model[0])
                _, tensors = scan_tensors(args.scans, PipelineConfig.from_dict(meta.pipeline), "0-2", meta.dataset)
                found, why = benchmark_width(args.model, tensors, precisions, args.repeats, args.threads)
                rows, skipped = found, why
            for width in widths if args.model is None else ():
                paths = []
                for arch in archs:
                    arch_paths, tensors, why = random_models(Path(tmp), width, files, args.scans, arch)
                    paths += arch_paths
                    skipped += why
                if paths:
                    found, why = benchmark_width(paths, tensors, precisions, args.repeats, args.threads)
                    rows += found
                    skipped += why
    except FmvnetError as err:  # a missing or malformed scan folder or model file, a failed export
        print(f"benchmarks.inference: {err}")
        return 1
    if not rows:
        print(f"benchmarks.inference: nothing to time: {'; '.join(skipped)}")
        return 1
    if args.json:
        print(json.dumps({"header": header, "rows": [asdict(r) for r in rows], "skipped": skipped}, indent=2))
        return 0
    print(header)
    print(format_table(rows))
    for reason in skipped:
        print(f"not timed: {reason}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
