"""``python -m fmvnet_core.benchmarks.gpu``: argument handling, and its code paths run on the CPU."""

from __future__ import annotations

import json

import pytest
import torch

from fmvnet_core.benchmarks import gpu


def test_bad_dtype_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        gpu.main(["--dtype", "int8"])
    assert exit_info.value.code == 2
    assert "invalid choice: 'int8'" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--train-batch", "1"], ["--repeats", "0"], ["--width", "x"]])
def test_bad_sizes_are_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        gpu.main(argv)
    assert exit_info.value.code == 2
    assert "usage:" in capsys.readouterr().err


def test_without_cuda_it_stops_with_status_2(monkeypatch, capsys):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert gpu.main(["--repeats", "2"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip()
    assert "\n" not in err and "no CUDA device" in err and "--device cpu" in err


def test_cpu_run_times_inference_and_a_training_step(capsys):
    assert gpu.main(["--device", "cpu", "--height", "8", "--width", "64", "--repeats", "2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["device"].startswith("CPU")
    assert result["size"] == "8x64" and result["dtype"] == "bf16" and result["cuda_graphs"] is False
    assert result["channels_last"] is True and result["torch"] == torch.__version__
    assert result["paper"]["latency_ms"] == 20.8 and result["paper"]["card"] == "NVIDIA A100"
    for key in ("inference", "train_step"):
        figures = result[key]
        assert figures["n"] == 2
        assert 0 < figures["min_ms"] <= figures["median_ms"] <= figures["p90_ms"] <= figures["max_ms"]
    assert result["inference"]["fps"] > 0 and result["inference"]["batch"] == 1
    assert result["train_step"]["autocast"] is True and result["train_step"]["grad_scaler"] is False


def test_report_names_the_card_and_the_paper_figure():
    result = {"device": "NVIDIA H100 80GB HBM3", "torch": "2.x", "cuda": "12.8", "cudnn": 91000,
              "model": "fast_fmvnet", "size": "64x2048", "dtype": "fp16", "channels_last": True,
              "cuda_graphs": True, "repeats": 100, "warmup": 10, "paper": gpu.PAPER,
              "inference": {"batch": 1, "median_ms": 3.0, "p90_ms": 3.2, "fps": 333.3},
              "train_step": {"batch": 8, "autocast": True, "grad_scaler": True, "median_ms": 40.0, "p90_ms": 41.0}}
    text = gpu.format_report(result)
    assert "device: NVIDIA H100 80GB HBM3" in text
    assert "paper: 20.8 ms" in text and "NVIDIA A100" in text
    assert "training step (batch 8" in text
