"""Parameters and MACs of every variant and stem vs the paper, then of every named architecture
(the CPU family included) at the image size given: ``python -m fmvnet_core.benchmarks.complexity --width 512``."""

from __future__ import annotations

import argparse
import sys

from fmvnet_core.benchmarks.options import positive
from fmvnet_core.config import dataset_config
from fmvnet_core.errors import FmvnetError
from fmvnet_core.models import model_names
from fmvnet_core.models.complexity import PAPER_FIGURES, count_macs, parameter_count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--dataset", default="semantickitti")
    parser.add_argument("--height", type=positive, default=64)
    parser.add_argument("--width", type=positive, default=2048)
    args = parser.parse_args(argv)
    try:
        num_classes = dataset_config(args.dataset).classes.num_classes
    except FmvnetError as err:  # an unknown dataset, a malformed class map
        print(f"complexity: {err}", file=sys.stderr)
        return 1
    shape = (6, args.height, args.width)
    print(f"{num_classes} classes, input {shape[0]}x{shape[1]}x{shape[2]}; MACs of convolutions and matmuls")
    print(f"{'model':<12} {'stem':<9} {'params M':>9} {'paper M':>8} {'diff':>7} {'GMACs':>9} {'GFLOPs':>9} "
          f"{'paper G':>8} {'diff':>7}")
    for (name, stem), (paper_m, paper_g) in PAPER_FIGURES.items():
        params = parameter_count(name, num_classes, stem) / 1e6
        gmacs = count_macs(name, num_classes, shape, stem) / 1e9
        g_paper = f"{paper_g:8.2f} {100 * (gmacs / paper_g - 1):+6.2f}%" if paper_g else f"{'-':>8} {'-':>7}"
        print(f"{name:<12} {stem:<9} {params:9.3f} {paper_m:8.2f} {100 * (params / paper_m - 1):+6.2f}% "
              f"{gmacs:9.2f} {2 * gmacs:9.2f} {g_paper}")
    print("The paper's 'FLOPs' match MACs (multiply-accumulates), not 2 x MACs.")
    reference = count_macs("fast_fmvnet", num_classes, shape)
    print(f"\nevery architecture, FMVNet-Stem, input {shape[0]}x{shape[1]}x{shape[2]}:")
    print(f"{'model':<16} {'params M':>9} {'GMACs':>9} {'/ Fast FMVNet':>14}")
    for name in model_names():
        macs = count_macs(name, num_classes, shape)
        print(f"{name:<16} {parameter_count(name, num_classes) / 1e6:9.3f} {macs / 1e9:9.2f} {macs / reference:14.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
