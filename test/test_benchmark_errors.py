"""Every benchmark answers a bad option or a missing input with one line and no traceback: an
argparse usage error (exit 2) or one ``NAME: what is wrong`` line (exit 1), as the ``fmvnet``
commands do. In-process, on main(); real scans only where the check needs a valid folder."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from fmvnet_core.benchmarks import compare, complexity, inference, preprocess
from fmvnet_core.inference.export import ExportError
from fmvnet_ros.benchmarks import compare_node, node_stages, soak


def _one_line(main: Callable[[list[str]], int], argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """(exit status, the one line printed) of ``main(argv)``, which must not raise."""
    try:
        status = main(argv)
    except SystemExit as stop:  # argparse's usage error: usage lines, then one error line
        status = int(stop.code or 0)
        assert status == 2
        return status, capsys.readouterr().err.strip().splitlines()[-1]
    captured = capsys.readouterr()
    lines = (captured.out + captured.err).strip().splitlines()
    assert len(lines) == 1, lines
    return status, lines[0]


@pytest.mark.parametrize(("main", "argv", "says"), [
    (complexity.main, ["--width", "0"], "--width: expected an integer >= 1, got 0"),
    (complexity.main, ["--dataset", "nope"], "unknown dataset 'nope'"),
    (preprocess.main, ["--kitti", "/nonexistent"], "not a KITTI sequence folder"),
    (preprocess.main, ["--kitti", "/nonexistent", "--repeats", "0"], "--repeats: expected an integer >= 1, got 0"),
    (compare.main, ["--kitti", "/nonexistent", "--other", ".", "--width", "0"], "--width: expected an integer >= 1"),
    (inference.main, ["--scans", "/nonexistent"], "not a KITTI sequence folder"),
    (inference.main, ["--scans", "/nonexistent", "--widths", "0"], "expected positive widths"),
    (inference.main, ["--scans", "/nonexistent", "--archs", "nope"], "--archs: unknown architecture nope"),
    (inference.main, ["--scans", "/nonexistent", "--model", "/nonexistent.onnx"], "/nonexistent.onnx"),
    (soak.main, ["--minutes", "0"], "--minutes must be > 0"),
    (node_stages.main, ["--model", "m.onnx", "--kitti", ".", "--rate", "-1"], "--rate must be >= 0"),
    (compare_node.main, ["--model", "m.onnx", "--kitti", ".", "--other", ".", "--repeats", "x"], "expected an integer"),
    (compare_node.main, ["--model", "m.onnx", "--kitti", ".", "--other", ".", "--repeats", "0"],
     "--repeats: expected an integer >= 1, got 0"),
    (node_stages.main, ["--kitti", ".", "--repeats", "0"], "--repeats: expected an integer >= 1, got 0"),
    (node_stages.main, ["--kitti", "/nonexistent"], "node_stages: "),
], ids=lambda value: value.__module__.rpartition(".")[2] if callable(value) else None)
def test_a_bad_option_or_input_is_one_line(main, argv, says, capsys):
    status, line = _one_line(main, argv, capsys)
    assert status in (1, 2) and says in line, line


def test_a_model_file_that_fails_its_export_check_is_skipped_with_its_reason(kitti_sequence: Path, monkeypatch, capsys):
    """The issue's case: a random-init int8 file may agree with fp32 on too few pixels to be
    written; the benchmark says so in one line instead of ending in the ExportError."""

    def failing_export(*args: object, **kwargs: object) -> None:
        raise ExportError("ONNX model disagrees with torch: argmax agreement 80.0 % (thresholds ...)")

    monkeypatch.setattr("fmvnet_core.inference.export.export_model", failing_export)
    argv = ["--scans", str(kitti_sequence), "--archs", "cpu_fmvnet_r16", "--widths", "32", "--files", "int8"]
    status, line = _one_line(inference.main, argv, capsys)
    assert status == 1
    assert line.startswith("benchmarks.inference: nothing to time: cpu_fmvnet_r16_64x32_int8.onnx: not exported: "
                           "ONNX model disagrees with torch: argmax agreement 80.0 %"), line
