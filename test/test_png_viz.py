"""The PNG encoder (Pillow; decoded back with Pillow) and ``fmvnet viz`` on a real scan."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from fmvnet_core.config import dataset_config
from fmvnet_core.support.images import encode_png
from fmvnet_ros.cli import main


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
