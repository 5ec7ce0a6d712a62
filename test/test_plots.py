"""The charts of ``fmvnet bench --png`` as a person reads them: axes named with their units,
stages named in pipeline order, whole numbers of scans."""

from __future__ import annotations

import pytest

pytest.importorskip("matplotlib")

from fmvnet_core.support.plots import latency_chart, stage_breakdown, stage_chart  # noqa: E402

from helpers import png_size  # noqa: E402

STAGES = {"convert": {"median": 7.1, "p90": 9.0}, "project": {"median": 7.2, "p90": 8.0},
          "knni": {"median": 0.16, "p90": 0.2}, "inference": {"median": 843.5, "p90": 850.0}}


def test_stage_chart_names_each_stage_and_labels_its_axes_in_ms_per_stage():
    (axes,) = stage_chart(STAGES, "node path").axes
    assert [label.get_text() for label in axes.get_yticklabels()] == list(STAGES)
    assert axes.get_ylabel() == "stage"
    assert axes.get_xlabel() == "ms per scan in the stage (bar: median, whisker: p90; log scale)"  # 843 / 0.16 > 50
    assert [text.get_text() for text in axes.texts] == ["7.10 ms", "7.20 ms", "0.16 ms", "843.50 ms"]
    (axes,) = stage_chart({name: STAGES[name] for name in ("convert", "project")}).axes
    assert axes.get_xscale() == "linear" and "log" not in axes.get_xlabel()


def test_latency_chart_counts_whole_scans(tmp_path):
    (axes,) = latency_chart([855.0, 893.0, 894.0, 899.0, 1039.0, 1040.0], "end to end").axes
    assert (axes.get_xlabel(), axes.get_ylabel()) == ("latency per scan (ms)", "scans")
    ticks = axes.get_yticks()
    assert len(ticks) >= 2 and all(float(tick).is_integer() for tick in ticks)
    assert [text.get_text() for text in axes.get_legend().get_texts()] == [
        "median 896.50 ms", "p90 1039.50 ms", "p99 1039.95 ms"]
    assert png_size(stage_breakdown(STAGES, tmp_path / "stages.png")) == (640, 90 + 26 * len(STAGES))
