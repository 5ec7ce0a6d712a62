"""Dataset adapters, one per file, behind one interface: a sequence of :class:`Scan`.

An adapter knows a dataset's folder layout and file formats and nothing about training; the
training code (``fmvnet_core.training``), ``fmvnet stats``, ``fmvnet kitti2bag`` and the
benchmarks all read scans through these adapters. Adapters that store rings give them as rows,
top beam first, so every consumer projects the same image whatever the source's ring numbering:
nuScenes numbers its rings bottom-first and goes through :func:`fmvnet_core.scan.ring_order.top_first_rows`;
SemanticPOSS's tag layout and the simulator number them top-first already.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from ..errors import DataError


@dataclass(frozen=True)
class Scan:
    """One LiDAR sweep as stored by a dataset."""

    scan_id: str
    points: np.ndarray  # (N, 4) float32 x, y, z, intensity (the dataset's own scale)
    # (N,) int32 when the dataset stores rings, else None: the range-image row of each point, top
    # beam in row 0, whatever the dataset's own numbering (see the module docstring)
    ring_index: np.ndarray | None
    labels: np.ndarray | None  # (N,) uint32 raw labels (semantic in the low 16 bits) or None
    stamp: float | None  # seconds since the start of the sequence, where known


class ScanSequence(Protocol):
    """What every adapter offers: indexed scans, their ids, their files, the dataset config name."""

    dataset: str  # name of config/datasets/<dataset>.yaml

    @property
    def scan_ids(self) -> Sequence[str]: ...

    def __len__(self) -> int: ...

    def __getitem__(self, index: int) -> Scan: ...

    def source_files(self, index: int) -> list[Path]:
        """The existing files scan ``index`` is made from (points, labels, rings, poses, ...)."""
        ...


def parse_inclusive_range(text: str | int, option: str, what: str = "scan numbers") -> tuple[int, int]:
    """``"A-B"`` (inclusive), ``"A"`` or an int -> (A, B); ``option`` and ``what`` name the text
    and its numbers in the error messages."""
    first, _, last = str(text).partition("-")
    try:
        return int(first), int(last or first)
    except ValueError as err:
        raise DataError(f"{option} {text!r}: expected A-B with integer {what}") from err


def parse_scan_range(text: str | None, numbers: Sequence[int], option: str = "--scans") -> list[int]:
    """Positions in ``numbers`` (the available scan numbers) of those in ``"A-B"`` (inclusive)
    or ``"A"``; None -> all. ``option`` names where the text came from, for the error messages."""
    if text is None:
        return list(range(len(numbers)))
    lo, hi = parse_inclusive_range(text, option)
    chosen = [i for i, number in enumerate(numbers) if lo <= number <= hi]
    if not chosen:
        raise DataError(f"{option} {text!r}: no scans in that range (have {numbers[0]}..{numbers[-1]})")
    return chosen
