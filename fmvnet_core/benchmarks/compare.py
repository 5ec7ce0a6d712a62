"""Interleaved A/B of the pre-processing: this checkout's pipeline against another checkout's.

    python -m fmvnet_core.benchmarks.compare --kitti SEQUENCE_DIR --other CHECKOUT
        [--width 2048] [--repeats 40] [--scans A-B]

Machines like the development VM change speed from one minute to the next (by up to 1.7x
there), by more than most code changes: two versions timed in separate runs compare the
minutes, not the code. This loads the other checkout's ``fmvnet_core`` under another name
(``git worktree add /tmp/old REV`` makes one) and times the two ``Pipeline.preprocess`` on the
same scans call by call, alternating, at the dataset's setting (SU++, KNNI-A). It says whether
the two give the same network input. Pin it to one core (``taskset -c 1 python -m ...``).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any, Callable

import numpy as np

from ..support.allocator import retain_freed_memory
from ..datasets.semantickitti import SemanticKittiSequence
from ..projection.pipeline import Pipeline, PipelineConfig
from ..errors import DataError
from ..support.timing import cpu_description

OTHER_PACKAGE = "fmvnet_core_other"
# Where a checkout keeps the pipeline: since the layout of issue 19, and before it.
PIPELINE_MODULES = ("projection.pipeline", "pipeline")


def load_other_pipeline(checkout: Path) -> ModuleType:
    """``fmvnet_core.projection.pipeline`` of another checkout (``fmvnet_core.pipeline`` in one from
    before the sub-packages), imported as ``fmvnet_core_other.projection.pipeline`` (or ``.pipeline``;
    its modules import each other relatively, so they stay within that checkout)."""
    package = Path(checkout) / "fmvnet_core"
    found = [name for name in PIPELINE_MODULES if (package / f"{name.replace('.', '/')}.py").is_file()]
    if not found:
        raise DataError(f"{checkout}: no fmvnet_core/projection/pipeline.py (expected a checkout of this repository)")
    spec = importlib.util.spec_from_file_location(
        OTHER_PACKAGE, package / "__init__.py", submodule_search_locations=[str(package)]
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[OTHER_PACKAGE] = module
    spec.loader.exec_module(module)
    return importlib.import_module(f"{OTHER_PACKAGE}.{found[0]}")


def interleaved_ms(calls: dict[str, Callable[[Any], Any]], inputs: list, repeats: int) -> dict[str, list[float]]:
    """ms of every call on every input, ``repeats`` times, the calls alternating input by input,
    their order reversed every round: the call that runs second on an input finds it in the
    cache, which is worth 10-15 % here. Warm the calls up first."""
    times: dict[str, list[float]] = {name: [] for name in calls}
    order = list(calls.items())
    for _ in range(repeats):
        for item in inputs:
            for name, call in order:
                start = time.perf_counter()
                call(item)
                times[name].append((time.perf_counter() - start) * 1e3)
        order.reverse()
    return times


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmvnet_core.benchmarks.compare", description=__doc__.splitlines()[0])
    parser.add_argument("--kitti", required=True, help="SemanticKITTI sequence folder")
    parser.add_argument("--other", required=True, type=Path, help="the other checkout (its root folder)")
    parser.add_argument("--width", type=int, default=2048)
    parser.add_argument("--repeats", type=int, default=40)
    parser.add_argument("--scans", help="scan range A-B, default all")
    args = parser.parse_args(argv)
    try:
        sequence = SemanticKittiSequence(args.kitti, scans=args.scans)
        scans = [sequence[i].points for i in range(len(sequence))]
        other = load_other_pipeline(args.other)
    except DataError as err:
        print(f"compare: {err}", file=sys.stderr)
        return 1
    retain_freed_memory()
    this = Pipeline(PipelineConfig.from_dataset(sequence.dataset, width=args.width))
    that = other.Pipeline(other.PipelineConfig.from_dataset(sequence.dataset, width=args.width))
    # Also the warm-up: every kernel of both is compiled (or loaded) before the timing.
    same = all([np.array_equal(this.preprocess(p).tensor, that.preprocess(p).tensor) for p in scans])
    times = interleaved_ms({"this": this.preprocess, "other": that.preprocess}, scans, args.repeats)
    mine, theirs = (float(np.median(times[name])) for name in ("this", "other"))
    height = this.config.height
    print(f"SU++ +KNNI-A at {height}x{args.width}, {len(scans)} scans x {args.repeats}, interleaved, on "
          f"{cpu_description()}; median ms per scan:")
    print(f"  this checkout   {mine:8.3f}")
    print(f"  {str(args.other):<15} {theirs:8.3f}")
    print(f"  this / other    {mine / theirs:8.3f}")
    print("  network input: " + ("identical on every scan" if same else "DIFFERS between the two"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
