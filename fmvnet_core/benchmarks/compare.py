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
import ast
import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import CodeType, ModuleType
from typing import Any

import numpy as np
from numba.core import config as _numba_config

from ..datasets.semantickitti import SemanticKittiSequence
from ..errors import DataError
from ..projection.pipeline import Pipeline, PipelineConfig
from ..support.allocator import retain_freed_memory
from ..support.timing import cpu_description, interleaved_ms
from .options import positive

#: The project's packages, and the suffix their copies from another checkout are imported under.
PACKAGES = ("fmvnet_core", "fmvnet_ros")
OTHER_SUFFIX = "_other"
#: numba's settings, set at run time (mypy sees none of them).
numba_config: Any = _numba_config
#: numba's cache of the other checkout's kernels (under it, a folder per source folder).
OTHER_NUMBA_CACHE = Path(tempfile.gettempdir()) / "fmvnet-other-checkout-numba-cache"


def _other_name(name: str) -> str | None:
    """``fmvnet_core.runtime.scan_io`` -> ``fmvnet_core_other.runtime.scan_io``; None for other modules."""
    top, dot, rest = name.partition(".")
    return f"{top}{OTHER_SUFFIX}{dot}{rest}" if top in PACKAGES else None


class _OtherLoader(importlib.machinery.SourceFileLoader):
    """A module of the other checkout, its absolute imports of the project's packages renamed
    (``from fmvnet_core import x`` -> ``from fmvnet_core_other import x``). No bytecode is read
    or written: the cached one is of the unrenamed source."""

    def get_code(self, fullname: str) -> CodeType:
        tree = ast.parse(self.get_data(self.path), self.path)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                node.module = _other_name(node.module) or node.module
            elif isinstance(node, ast.Import) and any(_other_name(alias.name) for alias in node.names):
                raise DataError(f"{self.path}:{node.lineno}: `import fmvnet_...` cannot be renamed; use `from ... import`")
        return compile(tree, self.path, "exec", dont_inherit=True)


class _OtherFinder(importlib.abc.MetaPathFinder):
    """Finds ``fmvnet_core_other.*`` and ``fmvnet_ros_other.*`` in the other checkout."""

    def __init__(self, checkout: Path) -> None:
        self.checkout = checkout

    def find_spec(self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None) -> Any:
        top, _, rest = fullname.partition(".")
        if not top.endswith(OTHER_SUFFIX) or top[: -len(OTHER_SUFFIX)] not in PACKAGES:
            return None
        base = self.checkout / top[: -len(OTHER_SUFFIX)] / Path(*rest.split(".")) if rest else self.checkout / top[: -len(OTHER_SUFFIX)]
        package = base / "__init__.py"
        source = package if package.is_file() else base.with_suffix(".py")
        if not source.is_file():
            return None
        return importlib.util.spec_from_file_location(
            fullname, source, loader=_OtherLoader(fullname, str(source)),
            submodule_search_locations=[str(base)] if source == package else None,
        )


def import_other(checkout: Path, modules: Sequence[str]) -> dict[str, ModuleType]:
    """``modules`` of another checkout of this repository (``fmvnet_core.runtime.labeller``, ...), imported
    as ``fmvnet_core_other.runtime.labeller`` and so on, with that checkout's ``fmvnet_core`` and
    ``fmvnet_ros`` behind them; keyed by the names asked for.

    Under their own names because numba names each compiled kernel after its module: two
    ``fmvnet_core.scan.rings._to_degrees`` in one process would resolve to one of them (and crash, or
    quietly run the other's code). For the same reason their kernels are cached apart
    (:data:`OTHER_NUMBA_CACHE`): numba's cache is keyed by file, not module name, so a checkout
    compared with itself would otherwise leave kernels named ``fmvnet_core_other`` in its own.
    """
    checkout = Path(checkout).resolve()
    for package in {name.split(".")[0] for name in modules}:
        if not (checkout / package / "__init__.py").is_file():
            raise DataError(f"{checkout}: no {package}/__init__.py (expected a checkout of this repository)")
    if not any(isinstance(finder, _OtherFinder) for finder in sys.meta_path):
        sys.meta_path.insert(0, _OtherFinder(checkout))
    elif next(f for f in sys.meta_path if isinstance(f, _OtherFinder)).checkout != checkout:
        raise DataError(f"{checkout}: another checkout is imported already in this process")
    # numba reads the cache folder where each kernel is decorated, i.e. while its module is imported.
    own_cache = numba_config.CACHE_DIR
    numba_config.CACHE_DIR = str(OTHER_NUMBA_CACHE)
    try:
        return {name: importlib.import_module(_other_name(name) or name) for name in modules}
    finally:
        numba_config.CACHE_DIR = own_cache


def load_other_pipeline(checkout: Path) -> ModuleType:
    """``fmvnet_core.projection.pipeline`` of another checkout (``fmvnet_core.pipeline`` in one from
    before the sub-packages of issue 19), imported as ``fmvnet_core_other.projection.pipeline``."""
    found = [name for name in PIPELINE_MODULES if (Path(checkout) / f"{name.replace('.', '/')}.py").is_file()]
    if not found:
        raise DataError(f"{checkout}: no fmvnet_core/projection/pipeline.py (expected a checkout of this repository)")
    return import_other(checkout, [found[0]])[found[0]]


#: Where a checkout keeps the pipeline: since the layout of issue 19, and before it.
PIPELINE_MODULES = ("fmvnet_core.projection.pipeline", "fmvnet_core.pipeline")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmvnet_core.benchmarks.compare", description=__doc__.splitlines()[0])
    parser.add_argument("--kitti", required=True, help="SemanticKITTI sequence folder")
    parser.add_argument("--other", required=True, type=Path, help="the other checkout (its root folder)")
    parser.add_argument("--width", type=positive, default=2048)
    parser.add_argument("--repeats", type=positive, default=40)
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
    mine, theirs = (float(np.median(ms)) for ms in interleaved_ms([this.preprocess, that.preprocess], scans,
                                                                   args.repeats * len(scans)))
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
