"""Range images as pictures: range through a colour map, labels in their class colours."""

from __future__ import annotations

import numpy as np

from .range_image import RangeImage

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
