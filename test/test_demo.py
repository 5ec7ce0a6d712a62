"""``fmvnet demo``: simulated sequence -> bag -> live node -> labelled bag, latency, IoU, PNGs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from fmvnet_core.data.bags import bag_topics, read_clouds
from fmvnet_core.inference.engine import read_metadata
from fmvnet_core.runtime.parameters import SHIPPED_MODEL
from fmvnet_core.runtime.topics import OUTPUT_TOPIC
from fmvnet_core.support.images import PANEL_TOP, panel_left

from bag_helpers import random_model
from helpers import png_size
from ros_helpers import REPO, domain_id


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("which", ["random_init", "shipped"])
def test_demo_runs_end_to_end(tmp_path_factory, kitti_sequence, tmp_path, which):
    if which == "shipped":
        model_args, width = [], int(read_metadata(REPO / SHIPPED_MODEL).pipeline["width"])
    else:
        model_args, width = ["--model", str(random_model(tmp_path_factory, kitti_sequence)), "-p", "max_points:=200000"], 256
    out = tmp_path / "demo"
    # As a user runs it: the CLI in its own process, from the source tree (finds the shipped model).
    result = subprocess.run(
        [sys.executable, "-m", "fmvnet_ros.cli", "demo", "--out", str(out), "--scans", "3",
         "--domain-id", str(domain_id()), *model_args],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((out / "latency.json").read_text())
    assert (summary["published"], summary["received"], summary["dropped"]) == (3, 3, 0)
    latency = summary["latency_ms"]  # reported, not judged: speed is the benchmarks' business
    assert latency["n"] == 3
    assert 0 < latency["min"] <= latency["median"] <= latency["p90"] <= latency["p99"] <= latency["max"], latency
    topics = bag_topics(out / "labelled_bag")
    assert topics[OUTPUT_TOPIC] == ("sensor_msgs/msg/PointCloud2", 3)
    assert topics["/velodyne_points"][1] == 3 and topics["/tf"][1] == 3
    for labelled, source in zip(read_clouds(out / "labelled_bag", OUTPUT_TOPIC), read_clouds(out / "input_bag")):
        assert len(labelled.cloud) == len(source.cloud) > 100_000
        assert (labelled.cloud["ring"] == source.cloud["ring"]).all()
    for name in ("range", "predicted_labels", "ground_truth"):
        assert png_size(out / f"{name}.png") == (width, 64 * 4)
    panel_width, panel_height = png_size(out / "comparison.png")  # truth | prediction | errors, then the legend
    assert panel_width == panel_left(3, width) - (panel_left(1, width) - width) and panel_height > PANEL_TOP + 64 * 4
    assert "mIoU" in (out / "iou.txt").read_text()
    for text in ("labelled bag:", "latency table:", "image:", "end-to-end"):
        assert text in result.stdout


def test_demo_without_the_shipped_model_says_so(tmp_path, monkeypatch, capsys):
    from fmvnet_core.runtime import offline
    from fmvnet_ros.cli import main as fmvnet

    # An install whose shipped model is missing: point the default at a file nobody has.
    absent = "models/not_shipped.onnx"
    monkeypatch.setattr(offline, "SHIPPED_MODEL", absent)
    monkeypatch.chdir(tmp_path)
    assert fmvnet(["demo", "--out", str(tmp_path / "demo")]) == 1
    err = capsys.readouterr().err
    assert f"the shipped model: model file {absent!r} not found" in err and "--model" in err
    assert not (tmp_path / "demo").exists()
