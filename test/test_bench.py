"""``fmvnet bench`` on the six real scans: pre-processing side by side, the node path, JSON and PNG;
the interleaved comparison of two checkouts."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

from fmvnet_core.benchmarks.preprocess import PREPROCESSINGS, STAGES
from fmvnet_ros.cli import main as fmvnet

from bag_helpers import TEST_WIDTH, random_model
from helpers import png_size
from ros_helpers import REPO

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
    assert (result["provider"], result["precision"]) == ("CPUExecutionProvider", "fp32")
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


def _compare(kitti_sequence, other) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "fmvnet_core.benchmarks.compare", "--kitti", str(kitti_sequence),
               "--other", str(other), "--scans", "0-0", "--width", "512", "--repeats", "2"]
    return subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=300)


def test_compare_times_two_checkouts_interleaved_and_says_whether_their_inputs_agree(kitti_sequence, tmp_path):
    same = _compare(kitti_sequence, REPO)
    assert same.returncode == 0, same.stderr
    assert "interleaved" in same.stdout and "network input: identical on every scan" in same.stdout
    ratio = float(same.stdout.split("this / other")[1].split()[0])
    assert 0.2 < ratio < 5
    # another "checkout" whose KITTI normalisation differs: its network input must differ
    other = tmp_path / "other"
    shutil.copytree(REPO / "fmvnet_core", other / "fmvnet_core", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(REPO / "config", other / "config")
    kitti = other / "config" / "datasets" / "semantickitti.yaml"
    text = kitti.read_text()
    assert "means: [12.12," in text
    kitti.write_text(text.replace("means: [12.12,", "means: [13.12,"))
    changed = _compare(kitti_sequence, other)
    assert changed.returncode == 0, changed.stderr
    assert "network input: DIFFERS between the two" in changed.stdout
    missing = _compare(kitti_sequence, tmp_path)
    assert missing.returncode == 1 and "no fmvnet_core/projection/pipeline.py" in missing.stderr


def _compare_node(kitti_sequence, model, other) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "fmvnet_ros.benchmarks.compare_node", "--model", str(model), "--kitti", str(kitti_sequence),
               "--other", str(other), "--scans", "0-0", "--repeats", "1", "--clock", "cpu"]
    return subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=600)


def test_compare_node_times_the_node_stages_of_two_checkouts_and_checks_their_clouds(kitti_sequence, tmp_path_factory,
                                                                                   tmp_path):
    model = random_model(tmp_path_factory, kitti_sequence)
    same = _compare_node(kitti_sequence, model, REPO)
    assert same.returncode == 0, same.stderr
    assert "interleaved, cpu clock" in same.stdout and "byte-identical on every scan" in same.stdout
    assert all(f" {stage} " in same.stdout for stage in ("convert", "project", "knni", "nla", "publish", "overhead"))
    # another "checkout" that colours every point one step off: its clouds must differ
    other = tmp_path / "other"
    for folder in ("fmvnet_core", "fmvnet_ros", "config"):
        shutil.copytree(REPO / folder, other / folder, ignore=shutil.ignore_patterns("__pycache__"))
    scan_io = other / "fmvnet_core" / "runtime" / "scan_io.py"
    text = scan_io.read_text()
    assert "rgb[i] = packed_colors[label]" in text
    scan_io.write_text(text.replace("rgb[i] = packed_colors[label]", "rgb[i] = packed_colors[label] + 1"))
    changed = _compare_node(kitti_sequence, model, other)
    assert changed.returncode == 0, changed.stderr
    assert "labelled clouds: DIFFER" in changed.stdout
    missing = _compare_node(kitti_sequence, model, tmp_path / "nothing")
    assert missing.returncode == 1 and "/__init__.py (expected a checkout of this repository)" in missing.stderr
