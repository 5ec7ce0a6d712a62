"""The PNG encoder (Pillow; decoded back with Pillow), the pictures of labels (comparison panel,
legend) and ``fmvnet viz`` on a real scan."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from fmvnet_core.config import dataset_config
from fmvnet_core.runtime.parameters import SHIPPED_MODEL
from fmvnet_core.scan.readers import read_kitti_labels
from fmvnet_core.support.images import (
    CORRECT_COLOR,
    ERROR_COLOR,
    PANEL_TOP,
    comparison_panel,
    encode_png,
    label_colors,
    panel_left,
    present_classes,
)
from fmvnet_ros.cli import main

from ros_helpers import REPO

CLASSES = dataset_config("semantickitti").classes


def _decode(data: bytes) -> tuple[int, np.ndarray]:
    """Colour type (IHDR: 0 grey, 2 RGB) and pixels of an 8-bit PNG."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    depth, colour = data[24], data[25]
    assert depth == 8
    with Image.open(io.BytesIO(data)) as image:
        pixels = np.asarray(image)
    return colour, pixels


def test_png_round_trip_rgb_and_grey():
    rgb = np.random.default_rng(1).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    colour, pixels = _decode(encode_png(rgb))
    assert colour == 2 and (pixels == rgb).all()
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
    colour, pixels = _decode(encode_png(grey))
    assert colour == 0 and (pixels == grey).all()
    with pytest.raises(ValueError, match="uint8"):
        encode_png(grey.astype(np.float32))
    with pytest.raises(ValueError, match=r"\(H, W\) or \(H, W, 3\)"):
        encode_png(np.zeros((2, 2, 4), np.uint8))


def _palette_in(strip: np.ndarray) -> set[int]:
    """The classes (not the ignored 0, black like the text) whose colour some pixel of ``strip`` has."""
    shown = {tuple(p) for p in strip.reshape(-1, 3)}
    return {c for c in range(1, CLASSES.num_classes) if tuple(CLASSES.colors[c]) in shown}


def _panels(panel: np.ndarray, height: int, width: int) -> list[np.ndarray]:
    return [panel[PANEL_TOP:PANEL_TOP + height, panel_left(i, width):panel_left(i, width) + width] for i in range(3)]


def test_comparison_panel_shows_truth_prediction_errors_and_a_legend_of_the_classes_shown():
    car, road, building, pole = (CLASSES.names.index(n) for n in ("car", "road", "building", "pole"))
    truth = np.full((4, 10), road, np.uint16)
    truth[0, :5] = car
    truth[3, 9] = 0  # ignored: not scored, left black in the error panel
    predicted = truth.copy()
    predicted[1, 2] = building  # the one wrong pixel
    mask = np.ones((4, 10), bool)
    mask[2, 7] = False  # an empty pixel, whatever its labels say
    predicted[2, 7] = pole  # so pole is shown nowhere
    panel = comparison_panel(truth, predicted, mask, CLASSES.colors, CLASSES.names, "scan 7", 0.9, 0.5, row_scale=2)
    assert panel.shape[1] == 3 * 10 + 2 * (panel_left(1, 10) - 10)  # three panels' width and two gaps
    shown_truth, shown_predicted, errors = _panels(panel, 8, 10)
    assert (shown_truth == np.repeat(label_colors(truth, mask, CLASSES.colors), 2, axis=0)).all()
    assert (shown_predicted == np.repeat(label_colors(predicted, mask, CLASSES.colors), 2, axis=0)).all()
    assert (errors[2:4, 2] == ERROR_COLOR).all()  # rows 1 of the scan, repeated twice
    assert (errors[[4, 5, 6, 7], 9] == [CORRECT_COLOR, CORRECT_COLOR, (0, 0, 0), (0, 0, 0)]).all()
    assert (errors[4:6, 7] == 0).all()  # the empty pixel
    assert {tuple(p) for p in errors.reshape(-1, 3)} == {ERROR_COLOR, CORRECT_COLOR, (0, 0, 0)}
    assert np.count_nonzero((errors == ERROR_COLOR).all(axis=2)) == 2
    assert present_classes(mask, truth, predicted) == [car, road, building]
    assert _palette_in(panel[PANEL_TOP + 8:]) == {car, road, building}  # the legend: no pole, no other class
    assert _palette_in(panel[:PANEL_TOP]) == set()  # title and captions: black text on white


def test_viz_writes_range_and_label_images(kitti_sequence, tmp_path, capsys):
    scan = kitti_sequence / "velodyne" / "000000.bin"
    labels = kitti_sequence / "labels" / "000000.label"
    out = tmp_path / "viz"
    assert main(["viz", str(scan), "--labels", str(labels), "--out", str(out), "--width", "512", "--row-scale", "2"]) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {f"{a}_{b}.png" for a in ("sp", "su", "su_knni") for b in ("range", "labels")} | {"overview.png"}
    colors = dataset_config("semantickitti").classes.colors
    _, su_labels = _decode((out / "su_labels.png").read_bytes())
    _, sp_labels = _decode((out / "sp_labels.png").read_bytes())
    assert su_labels.shape == (128, 512, 3)
    # every pixel is black (empty / unlabeled) or a class colour; SU++ has fewer black pixels
    palette = {tuple(c) for c in colors}
    assert {tuple(p) for p in su_labels.reshape(-1, 3)} <= palette
    black = lambda img: (img == 0).all(axis=2).mean()  # noqa: E731
    assert black(su_labels) < black(sp_labels)
    _, su_knni_range = _decode((out / "su_knni_range.png").read_bytes())
    _, su_range = _decode((out / "su_range.png").read_bytes())
    assert black(su_knni_range) <= black(su_range)
    assert main(["viz", str(tmp_path / "missing.bin"), "--out", str(out)]) == 1
    assert "no such file" in capsys.readouterr().err
    _, overview = _decode((out / "overview.png").read_bytes())
    truth = CLASSES.to_train(read_kitti_labels(labels))
    stacked = 6 * 128 + 5 * 4  # six images and the white gaps between them
    assert _palette_in(overview[stacked:]) == set(np.unique(truth)) - {0}  # the legend: exactly the scan's classes


def test_viz_compares_a_model_with_the_ground_truth(kitti_sequence, tmp_path, capsys):
    scan = kitti_sequence / "velodyne" / "000000.bin"
    labels = kitti_sequence / "labels" / "000000.label"
    out = tmp_path / "viz"
    assert main(["viz", str(scan), "--labels", str(labels), "--model", str(REPO / SHIPPED_MODEL), "--out", str(out),
                 "--row-scale", "1"]) == 0
    _, panel = _decode((out / "comparison.png").read_bytes())
    truth, predicted, errors = _panels(panel, 64, 512)  # the shipped model's 64 x 512 range image
    assert panel.shape[1] == panel_left(3, 512) - (panel_left(1, 512) - 512)
    differ = (truth != predicted).any(axis=2) & truth.any(axis=2)  # black truth: empty or ignored
    assert 0.02 < differ.mean() < 0.3  # a trained model: mostly right, not everywhere
    assert ((errors == ERROR_COLOR).all(axis=2) == differ).all()
    assert _palette_in(panel[PANEL_TOP + 64:]) == _palette_in(truth) | _palette_in(predicted)
    assert main(["viz", str(scan), "--model", str(REPO / SHIPPED_MODEL), "--out", str(tmp_path / "x")]) == 2
    assert "needs --labels" in capsys.readouterr().err
