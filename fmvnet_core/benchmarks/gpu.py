"""Fast FMVNet on a GPU in torch: inference latency and one mixed-precision training step.

    python -m fmvnet_core.benchmarks.gpu [--dtype fp16|bf16|fp32] [--no-channels-last]
        [--no-cuda-graphs] [--height 64] [--width 2048] [--batch 1] [--train-batch 8]
        [--repeats 100] [--warmup N] [--no-train] [--json] [--device cuda|cpu]

Inference: the model without its auxiliary heads in eval mode, its weights and input cast to
``--dtype`` (no autocast), channels-last unless ``--no-channels-last``, and replayed as one CUDA
graph unless ``--no-cuda-graphs``; each timed call is one forward pass up to the logits
followed by ``torch.cuda.synchronize`` (wall time, perf_counter), so launch overhead counts.
Training: one step as the trainer takes it (``fmvnet_core.training.trainer``): the model with
its auxiliary heads in train mode under autocast to ``--dtype`` (fp16 with a GradScaler, bf16
without, fp32 without autocast), the training loss of Eq. (14)
(:class:`~fmvnet_core.training.losses.SegmentationLoss`, computed in fp32) on random labels,
backward and an AdamW step; it runs eagerly (the Lovasz term has data-dependent shapes, so it
cannot be captured as a graph). Weights are random (latency does not depend on them).

The figures are medians and 90th percentiles over ``--repeats`` calls after ``--warmup``
untimed ones; the report names the card, torch, CUDA and cuDNN, and puts the paper's figure
(Table XV: Fast FMVNet 20.8 ms, 48.1 FPS at 64x2048, on the A100s the paper used) beside
the measured one. Without CUDA the script stops with exit status 2, unless ``--device cpu``:
then the same code runs on the CPU (no CUDA graphs; bf16 and one warm-up call unless told
otherwise) at the given size, which only exercises it: its figures are no GPU's.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from ..config import dataset_config
from ..models import create_model
from ..support.timing import cpu_description, stats
from ..training.losses import SegmentationLoss, class_weights
from .options import int_at_least, non_negative, positive
from .preprocess import time_call

ARCH = "fast_fmvnet"
DATASET = "semantickitti"
PAPER = {"latency_ms": 20.8, "fps": 48.1, "size": "64x2048", "card": "NVIDIA A100",
         "source": ("Table XV (Fast FMVNet); the paper trained on 4 A100s, the table does not "
                    "state precision or batch")}
DTYPES = {"fp16": torch.float16, "bf16": torch.bfloat16, "fp32": torch.float32}


def _stats(times: list[float]) -> dict[str, float]:
    figures = stats(times)
    return {"n": figures.pop("n"), **{f"{key}_ms": value for key, value in figures.items()}}


def _sync(device: torch.device) -> Callable[[], None]:
    return torch.cuda.synchronize if device.type == "cuda" else (lambda: None)


def inference_step(model: torch.nn.Module, x: torch.Tensor, cuda_graph: bool) -> Callable[[], torch.Tensor]:
    """A call that runs one forward pass of ``model`` on ``x`` (replaying a CUDA graph of it
    when ``cuda_graph``; the graph reads ``x`` in place, so refill ``x`` to change the input)."""
    def forward() -> torch.Tensor:
        with torch.inference_mode():
            return model(x)

    if not cuda_graph:
        return forward
    side = torch.cuda.Stream()
    side.wait_stream(torch.cuda.current_stream())
    with torch.cuda.stream(side):  # warm-up off the capture (cuDNN picks its algorithms here)
        for _ in range(3):
            forward()
    torch.cuda.current_stream().wait_stream(side)
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph):
        out = forward()

    def replay() -> torch.Tensor:
        graph.replay()
        return out

    return replay


def train_step(model: torch.nn.Module, criterion: SegmentationLoss, optimizer: torch.optim.Optimizer,
               scaler: torch.amp.GradScaler, x: torch.Tensor, labels: torch.Tensor,
               dtype: torch.dtype) -> Callable[[], float]:
    """A call that takes one optimiser step of ``model`` on (``x``, ``labels``) as the trainer does."""
    def step() -> float:
        with torch.autocast(x.device.type, dtype=dtype, enabled=dtype != torch.float32):
            logits, aux = model(x)
        loss, _ = criterion(logits, aux, labels)
        optimizer.zero_grad(set_to_none=True)
        scaler.scale(loss).backward()
        scaler.step(optimizer)
        scaler.update()
        return float(loss.detach())

    return step


def time_inference(args: argparse.Namespace, device: torch.device, dtype: torch.dtype,
                   memory_format: torch.memory_format, cuda_graph: bool, num_classes: int,
                   generator: torch.Generator) -> dict[str, Any]:
    model = create_model(ARCH, num_classes, aux_heads=False).eval()
    model.to(device, dtype, memory_format=memory_format)  # type: ignore[call-overload]
    x = torch.randn(args.batch, 6, args.height, args.width, generator=generator)
    x = x.to(device=device, dtype=dtype).contiguous(memory_format=memory_format)
    forward = inference_step(model, x, cuda_graph)
    sync = _sync(device)
    times = time_call(lambda: (forward(), sync()), args.repeats, warmup=args.warmup)
    return {"batch": args.batch, **_stats(times), "fps": 1e3 * args.batch / statistics.median(times)}


def time_training(args: argparse.Namespace, device: torch.device, dtype: torch.dtype,
                  memory_format: torch.memory_format, num_classes: int,
                  generator: torch.Generator) -> dict[str, Any]:
    model = create_model(ARCH, num_classes).train()
    model.to(device, memory_format=memory_format)  # type: ignore[call-overload]
    criterion = SegmentationLoss(class_weights(np.ones(num_classes))).to(device)
    optimizer = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=1e-4)
    scaler = torch.amp.GradScaler(device.type, enabled=dtype == torch.float16)
    x = torch.randn(args.train_batch, 6, args.height, args.width, generator=generator)
    x = x.to(device).contiguous(memory_format=memory_format)
    labels = torch.randint(0, num_classes, (args.train_batch, args.height, args.width), generator=generator)
    step = train_step(model, criterion, optimizer, scaler, x, labels.to(device), dtype)
    sync = _sync(device)
    times = time_call(lambda: (step(), sync()), args.repeats, warmup=args.warmup)
    return {"batch": args.train_batch, "autocast": dtype != torch.float32,
            "grad_scaler": scaler.is_enabled(), **_stats(times)}


def run(args: argparse.Namespace) -> dict[str, Any]:
    device = torch.device(args.device)
    dtype = DTYPES[args.dtype]
    memory_format = torch.channels_last if args.channels_last else torch.contiguous_format
    cuda_graph = args.cuda_graphs and device.type == "cuda"
    if device.type == "cuda":
        torch.backends.cudnn.benchmark = True
    num_classes = dataset_config(DATASET).classes.num_classes
    generator = torch.Generator().manual_seed(0)
    torch.manual_seed(0)
    result: dict[str, Any] = {
        "device": torch.cuda.get_device_name(device) if device.type == "cuda" else f"CPU: {cpu_description()}",
        "torch": torch.__version__, "cuda": torch.version.cuda,
        "cudnn": torch.backends.cudnn.version() if device.type == "cuda" else None,
        "model": ARCH, "size": f"{args.height}x{args.width}", "dtype": args.dtype,
        "channels_last": args.channels_last, "cuda_graphs": cuda_graph,
        "repeats": args.repeats, "warmup": args.warmup, "paper": PAPER,
    }

    result["inference"] = time_inference(args, device, dtype, memory_format, cuda_graph, num_classes, generator)
    if args.train:
        result["train_step"] = time_training(args, device, dtype, memory_format, num_classes, generator)
    if device.type == "cuda":
        result["max_memory_allocated_mib"] = torch.cuda.max_memory_allocated(device) / 2**20
    return result


def format_report(result: dict[str, Any]) -> str:
    inf = result["inference"]
    paper = result["paper"]
    lines = [
        f"device: {result['device']}; torch {result['torch']}, CUDA {result['cuda']}, cuDNN {result['cudnn']}",
        (f"{result['model']} {result['size']}, {result['dtype']}, channels-last {result['channels_last']}, "
         f"CUDA graphs {result['cuda_graphs']}, random weights; {result['repeats']} timed calls after "
         f"{result['warmup']} warm-up"),
        (f"inference (batch {inf['batch']}): median {inf['median_ms']:.2f} ms, p90 {inf['p90_ms']:.2f} ms, "
         f"{inf['fps']:.1f} FPS  [paper: {paper['latency_ms']} ms, {paper['fps']} FPS at {paper['size']} "
         f"on {paper['card']}; measured here on {result['device']}]"),
    ]
    if "train_step" in result:
        tr = result["train_step"]
        lines.append(f"training step (batch {tr['batch']}, autocast {tr['autocast']}, GradScaler "
                     f"{tr['grad_scaler']}): median {tr['median_ms']:.1f} ms, p90 {tr['p90_ms']:.1f} ms")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m fmvnet_core.benchmarks.gpu",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--device", choices=["cuda", "cpu"], default="cuda",
                        help="cpu only exercises the code (no CUDA graphs); default cuda")
    parser.add_argument("--dtype", choices=list(DTYPES), default=None,
                        help="inference weights/input and training autocast dtype (default fp16 on "
                             "cuda, bf16 on cpu, where torch has no fast fp16 convolutions)")
    parser.add_argument("--channels-last", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--cuda-graphs", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--height", type=positive, default=64)
    parser.add_argument("--width", type=positive, default=2048)
    parser.add_argument("--batch", type=positive, default=1, help="inference batch (default 1)")
    parser.add_argument("--train-batch", type=int_at_least(2), default=8,
                        help="training batch, >= 2 for the BatchNorm after the PPM's pooling (default 8)")
    parser.add_argument("--repeats", type=positive, default=100)
    parser.add_argument("--warmup", type=non_negative, default=None,
                        help="untimed calls before the timed ones (default 10 on cuda, 1 on cpu)")
    parser.add_argument("--train", action=argparse.BooleanOptionalAction, default=True,
                        help="also time one training step (default on)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cuda = args.device == "cuda"
    args.dtype = args.dtype or ("fp16" if cuda else "bf16")
    args.warmup = (10 if cuda else 1) if args.warmup is None else args.warmup
    if cuda and not torch.cuda.is_available():
        print(f"fmvnet gpu benchmark: no CUDA device (torch {torch.__version__}, built with CUDA "
              f"{torch.version.cuda}); pass --device cpu to exercise the code on the CPU", file=sys.stderr)
        return 2
    result = run(args)
    print(json.dumps(result, indent=2) if args.json else format_report(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
