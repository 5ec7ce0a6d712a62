"""Per-class statistics of labelled scans (fmvnet_core.evaluation.class_stats) and ``fmvnet simstats``,
which prints real labelled scans' beside the simulator's."""

import json

import numpy as np
import pytest

from fmvnet_core.evaluation.class_stats import class_statistics, gap, scan_features


def test_class_statistics_of_a_known_scan():
    names = ("unlabeled", "road", "car", "terrain")
    # road at z = -1.7 (the ground), a car 1 m above it, 10 m away; one unlabelled point is left out
    points = np.array([[5, 0, -1.7, 0.2], [0, 5, -1.7, 0.4], [10, 0, -0.7, 0.1], [1, 1, 1, 1]], dtype=np.float32)
    stats = class_statistics(scan_features(points, np.array([1, 1, 2, 0]), names), names)
    assert stats["road"]["points"] == 2 and stats["road"]["share"] == pytest.approx(200 / 3)
    assert stats["car"]["height_quantiles"] == pytest.approx([1.0] * 3, abs=1e-6)
    assert stats["car"]["range_quantiles"][1] == pytest.approx(np.hypot(10, 0.7), abs=1e-5)
    assert stats["road"]["remission_mean"] == pytest.approx(0.3)
    assert stats["terrain"] == {"points": 0, "share": 0.0}
    assert gap(stats, stats)["share_tv_pct"] == 0.0 and gap(stats, stats)["remission_histogram_tv_pct"] == 0.0


def test_simstats_measures_real_and_simulated_scans(kitti_sequence, capsys):
    from fmvnet_ros.cli import main as fmvnet

    assert fmvnet(["simstats", str(kitti_sequence), "--scans", "0-1", "--seeds", "1000-1001", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    real, simulated = result["real"], result["simulated"]
    assert sum(real[n]["points"] for n in real) > 200_000  # two HDL-64E sweeps' labelled points
    assert sum(entry["share"] for entry in real.values()) == pytest.approx(100.0)
    assert sum(entry["share"] for entry in simulated.values()) == pytest.approx(100.0)
    # 00/000000-1's road: its points within a few cm of the ground they define, remission ~0.25
    assert real["road"]["height_quantiles"][1] == pytest.approx(0.0, abs=0.02)
    assert 0.2 < real["road"]["remission_mean"] < 0.3
    # buildings stand above it, and their histograms are shares of their points
    assert real["building"]["height_quantiles"][1] > 1.0
    assert sum(real["building"]["remission_histogram"]) == pytest.approx(100.0)
    assert set(result["gap"]) >= {"share_tv_pct", "remission_histogram_tv_pct", "classes_missing"}
    assert fmvnet(["simstats", str(kitti_sequence), "--scans", "0-0", "--seeds", "1000-1000"]) == 0
    table = capsys.readouterr().out
    assert "traffic-sign" in table and "gap:" in table
