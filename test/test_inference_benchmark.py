"""``python -m fmvnet_core.benchmarks.inference``: every provider x precision on real scans, interleaved."""

from __future__ import annotations

import json

import pytest

from fmvnet_core.benchmarks.inference import main as benchmark
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.inference.precision import precision_problem
from fmvnet_core.inference.providers import provider, provider_problem
from fmvnet_core.support.timing import cpu_description

from bag_helpers import random_model
from ros_helpers import export_random_model


@pytest.mark.slow
def test_model_rows_cover_each_runnable_provider_and_precision(kitti_sequence, tmp_path_factory, capsys):
    model = random_model(tmp_path_factory, kitti_sequence)
    assert benchmark(["--scans", str(kitti_sequence), "--model", str(model), "--repeats", "2", "--threads", "1",
                      "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = {(r["provider"], r["precision"]): r for r in result["rows"]}
    reference = rows[("CPU", "fp32")]
    assert reference["speedup"] == 1.0 and reference["agreement"] == 1.0
    for row in rows.values():
        assert 0 < row["median_ms"] <= row["p90_ms"] and 0.9 < row["agreement"] <= 1.0
    skipped = " ".join(result["skipped"])
    assert "tensorrt fp16" in skipped and "cuda fp32" in skipped  # no GPU build here: said, not timed
    if problem := provider_problem(provider("openvino")):  # what this machine reports, not what is installed
        assert set(rows) == {("CPU", "fp32")}
        assert any(f"openvino fp32: OpenVINOExecutionProvider: {problem}" in s for s in result["skipped"])
        return
    expected = {("OpenVINO", "fp32"), ("OpenVINO", "fp16"), ("CPU", "fp32")}
    if precision_problem(provider("openvino"), "bf16") is None:
        expected.add(("OpenVINO", "bf16"))
    assert set(rows) == expected


@pytest.mark.slow
def test_the_family_is_timed_in_one_interleaved_run_each_model_against_its_own_fp32(
        kitti_sequence, tmp_path_factory, tmp_path, capsys):
    reference = random_model(tmp_path_factory, kitti_sequence)  # Fast FMVNet, 64 x 256
    scan = SemanticKittiSequence(kitti_sequence, "0-0")[0]
    small = export_random_model(tmp_path / "u32.onnx", "semantickitti", 64, 256, [scan.points], [None],
                                arch="cpu_fmvnet_u32")
    assert benchmark(["--scans", str(kitti_sequence), "--model", str(reference), str(small), "--repeats", "3",
                      "--threads", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = {(r["model"], r["provider"], r["precision"]): r for r in result["rows"]}
    assert rows[("fast_fmvnet", "CPU", "fp32")]["speedup"] == 1.0
    assert rows[("fast_fmvnet", "CPU", "fp32")]["agreement"] == rows[("cpu_fmvnet_u32", "CPU", "fp32")]["agreement"] == 1.0
    # 2 of Fast FMVNet's 47 G MACs: faster in the same rounds, whatever this machine's speed.
    assert rows[("cpu_fmvnet_u32", "CPU", "fp32")]["speedup"] > 2
    assert result["header"].startswith(f"machine: {cpu_description()};")


def test_bad_arguments_are_usage_errors(kitti_sequence):
    with pytest.raises(SystemExit) as exit_info:
        benchmark(["--scans", str(kitti_sequence), "--files", "fp8"])
    assert exit_info.value.code == 2
    with pytest.raises(SystemExit) as exit_info:
        benchmark(["--scans", str(kitti_sequence), "--repeats", "0"])
    assert exit_info.value.code == 2
    with pytest.raises(SystemExit) as exit_info:
        benchmark(["--scans", str(kitti_sequence), "--archs", "fast_fmvnet,resnet50"])
    assert exit_info.value.code == 2
