"""Range images as pictures: range through a colour map, labels in their class colours, and PNG
files of them (Pillow, imported when one is written). The images themselves, as the paper's
Fig. 1 shows them, are :func:`fmvnet_core.projection.views.range_images`."""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import outputs

if TYPE_CHECKING:  # only the type: support/ depends on no pipeline stage
    from ..projection.range_image import RangeImage

#: Anchor colours of the range colour map, near (t = 0) to far (t = 1): yellow, orange,
#: magenta, violet, dark blue.
_RANGE_ANCHORS = np.array(
    [[252, 255, 164], [250, 140, 10], [190, 55, 82], [100, 20, 110], [20, 10, 60]], dtype=np.float32
)
#: Ranges beyond this many metres share the farthest colour.
MAX_RANGE_M = 80.0


def range_colors(image: RangeImage) -> np.ndarray:
    """(H, W, 3) uint8: log-scaled range through the colour map; empty pixels black."""
    t = np.log1p(np.clip(image.values[0], 0, MAX_RANGE_M)) / np.log1p(MAX_RANGE_M)
    position = t * (len(_RANGE_ANCHORS) - 1)
    low = np.minimum(position.astype(np.int64), len(_RANGE_ANCHORS) - 2)
    frac = (position - low)[..., None]
    rgb = _RANGE_ANCHORS[low] * (1 - frac) + _RANGE_ANCHORS[low + 1] * frac
    rgb[~image.mask] = 0
    return rgb.astype(np.uint8)


def label_colors(image: RangeImage, colors: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 class colours of the pixel labels; empty pixels black."""
    rgb = colors[image.labels]
    rgb[~image.mask] = 0
    return rgb


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an (H, W) grey or (H, W, 3) RGB uint8 image."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"encode_png: expected uint8 pixels, got {image.dtype}")
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise ValueError(f"encode_png: expected an (H, W) or (H, W, 3) image, got shape {image.shape}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"encode_png: empty image {image.shape}")
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buffer, format="PNG")
    return buffer.getvalue()


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Write ``image`` (see :func:`encode_png`) to ``path``, whole or not at all
    (:func:`fmvnet_core.support.outputs.write_bytes`); returns the path."""
    return outputs.write_bytes(path, encode_png(image), "PNG")
