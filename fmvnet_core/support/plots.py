"""Latency charts of ``fmvnet bench --png``, drawn with matplotlib (``pip install 'fmvnet_ros[plots]'``).

:func:`latency_histogram`: the per-scan latencies with axes, the median, p90 and p99 marked and
labelled in the legend. :func:`stage_breakdown`: one bar per stage (the median, a whisker to
p90, the median written beside it), in ms per scan. :func:`latency_chart` and :func:`stage_chart`
are their figures, unsaved. matplotlib is imported when a chart is drawn, never by the
node or the other commands.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DataError
from . import outputs

#: Percentiles marked on the histogram: (percentile, legend name, colour, line style).
MARKS = ((50, "median", "#d62728", "-"), (90, "p90", "#ff7f0e", "--"), (99, "p99", "#7b3fb5", ":"))
BAR_COLOR = "#3c6ec8"
DPI = 100


def _save(figure: Any, path: Path) -> Path:
    """``figure`` as a PNG at ``path``, whole or not at all (:func:`fmvnet_core.support.outputs.write_bytes`)."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return outputs.write_bytes(path, buffer.getvalue(), "chart")


def _figure(size: tuple[int, int]) -> Any:
    """A matplotlib Figure of ``size`` = (height, width) pixels (no pyplot, no GUI backend)."""
    try:
        from matplotlib.figure import Figure
    except ImportError as err:
        raise DataError("--png draws with matplotlib, which is not installed: pip install 'fmvnet_ros[plots]'") from err
    height, width = size
    return Figure(figsize=(width / DPI, height / DPI), dpi=DPI, layout="constrained")


def latency_histogram(values_ms: Sequence[float], path: Path, title: str = "", bins: int = 40,
                      size: tuple[int, int] = (240, 640)) -> Path:
    """:func:`latency_chart` as a PNG of ``size`` (height, width) pixels at ``path``; returns ``path``."""
    return _save(latency_chart(values_ms, title, bins, size), path)


def latency_chart(values_ms: Sequence[float], title: str = "", bins: int = 40, size: tuple[int, int] = (240, 640)) -> Any:
    """The matplotlib Figure of a histogram of ``values_ms`` with the median, p90 and p99 marked:
    ms per scan across, whole numbers of scans up."""
    from matplotlib.ticker import MaxNLocator

    values = np.asarray(values_ms, dtype=np.float64)
    if values.size == 0:
        raise DataError("no latencies to draw")
    figure = _figure(size)
    axes = figure.add_subplot()
    axes.hist(values, bins=bins, color=BAR_COLOR, edgecolor="white", linewidth=0.5)
    for percentile, name, color, style in MARKS:
        value = float(np.percentile(values, percentile))
        axes.axvline(value, color=color, linestyle=style, linewidth=1.5, label=f"{name} {value:.2f} ms")
    axes.set_xlabel("latency per scan (ms)")
    axes.set_ylabel("scans")
    axes.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts: no half scans
    axes.set_title(f"{title} ({values.size} scans)" if title else f"{values.size} scans", fontsize=9)
    axes.legend(fontsize=8, loc="best")
    return figure


def stage_breakdown(stages: Mapping[str, Mapping[str, float]], path: Path, title: str = "",
                    size: tuple[int, int] | None = None) -> Path:
    """:func:`stage_chart` as a PNG at ``path`` (``size``: height, width in pixels); returns ``path``."""
    return _save(stage_chart(stages, title, size), path)


def stage_chart(stages: Mapping[str, Mapping[str, float]], title: str = "", size: tuple[int, int] | None = None) -> Any:
    """The matplotlib Figure of horizontal bars, one per stage of ``stages`` (name -> figures with
    ``median`` and ``p90``, as :func:`fmvnet_core.support.timing.stats` gives them): the median, a
    whisker up to p90, in ms per scan. A logarithmic axis when the stages differ by more than 50x
    (inference next to the rest)."""
    names = list(stages)
    if not names:
        raise DataError("no stages to draw")
    medians = np.array([stages[n]["median"] for n in names], dtype=np.float64)
    p90 = np.array([stages[n]["p90"] for n in names], dtype=np.float64)
    figure = _figure(size or (90 + 26 * len(names), 640))
    axes = figure.add_subplot()
    rows = np.arange(len(names))
    axes.barh(rows, medians, xerr=[np.zeros_like(medians), np.maximum(p90 - medians, 0)], color=BAR_COLOR,
              capsize=3, error_kw={"elinewidth": 1, "ecolor": "#444444"})
    for row, value, whisker in zip(rows, medians, np.maximum(p90, medians)):
        axes.annotate(f"{value:.2f} ms", (whisker, row), xytext=(4, 0), textcoords="offset points", va="center", fontsize=8)
    positive = medians[medians > 0]
    log = bool(positive.size and positive.max() / positive.min() > 50)
    if log:
        axes.set_xscale("log")
    axes.set_yticks(rows, names)
    axes.invert_yaxis()  # in pipeline order, top to bottom
    axes.set_ylabel("stage")
    axes.set_xlabel(f"ms per scan in the stage (bar: median, whisker: p90{'; log scale' if log else ''})")
    axes.set_title(title, fontsize=9)
    axes.margins(x=0.15)
    return figure
