"""``fmvnet bench`` on the six real scans: pre-processing side by side, the node path, JSON and PNG."""

from __future__ import annotations

import json

from bag_helpers import TEST_WIDTH, random_model
from fmvnet_core.benchmarks.preprocess import PREPROCESSINGS, STAGES
from fmvnet_ros.cli import main as fmvnet
from helpers import png_size

STATS = ("n", "min", "median", "p90", "p99", "max")
NODE_STAGES = ("convert", "project", "knni", "inference", "nla", "publish", "total")


def _check_stats(figures: dict, n: int) -> None:
    assert tuple(figures) == STATS
    assert figures["n"] == n
    assert 0 < figures["min"] <= figures["median"] <= figures["p90"] <= figures["p99"] <= figures["max"] < 60_000


def test_bench_json_without_inference(kitti_sequence, tmp_path, capsys):
    png = tmp_path / "hist.png"
    assert fmvnet(["bench", "--kitti", str(kitti_sequence), "--repeat", "2", "--width", "1024", "--json",
                   "--no-inference", "--png", str(png)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["scans"] == 6 and result["repeat"] == 2
    assert result["preprocess_size"] == "64x1024"
    assert result["allocator"].startswith("allocator: blocks up to 32 MB from the heap")
    assert result["points_median"] > 120_000
    assert set(result["preprocess"]) == set(PREPROCESSINGS)
    for figures in (*result["preprocess"].values(), *result["preprocess_stages"].values()):
        _check_stats(figures, 12)
    assert set(result["preprocess_stages"]) == set(STAGES)
    assert result["inference_timed"] is False
    assert result["inference_not_timed_because"] == "--no-inference"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_json_with_a_model(kitti_sequence, tmp_path_factory, tmp_path, capsys):
    model = random_model(tmp_path_factory, kitti_sequence)
    png = tmp_path / "hist.png"
    assert fmvnet(["bench", "--kitti", str(kitti_sequence), "--scans", "0-1", "--repeat", "1", "--json",
                   "--model", str(model), "--providers", "cpu", "--png", str(png), "-p", "max_points:=200000"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["inference_timed"] is True
    assert result["model_size"] == result["preprocess_size"] == f"64x{TEST_WIDTH}"
    assert result["providers"] == ["CPUExecutionProvider"]
    assert tuple(result["node"]) == NODE_STAGES
    for figures in result["node"].values():
        _check_stats(figures, 2)
    node = result["node"]
    parts = sum(node[s]["median"] for s in NODE_STAGES[:-1])
    assert node["inference"]["median"] < node["total"]["median"] <= 1.5 * parts
    assert png_size(png) == (640, 240)  # histogram_png's default size


def test_bench_reads_bags_too(kitti_sequence, tmp_path, capsys):
    bag = tmp_path / "bag"
    assert fmvnet(["kitti2bag", str(kitti_sequence), str(bag), "--scans", "4-5"]) == 0
    capsys.readouterr()
    assert fmvnet(["bench", "--bag", str(bag), "--repeat", "1", "--no-inference"]) == 0
    report = capsys.readouterr().out
    assert "2 scans x 1" in report and "su++_knni" in report and "inference NOT timed" in report
