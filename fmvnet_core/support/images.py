"""Range images as pictures a person can read: range through a colour map, labels in their class
colours, where prediction and truth differ, a legend of the classes shown, and PNG files of
them (Pillow, imported when a picture is drawn or written). Pure functions of (H, W) arrays: the
range images themselves, as the paper's Fig. 1 shows them, are
:func:`fmvnet_core.projection.views.range_images` (``support`` depends on no pipeline stage).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import outputs

if TYPE_CHECKING:
    from PIL import ImageFont

#: Anchor colours of the range colour map, near (t = 0) to far (t = 1): yellow, orange,
#: magenta, violet, dark blue.
_RANGE_ANCHORS = np.array(
    [[252, 255, 164], [250, 140, 10], [190, 55, 82], [100, 20, 110], [20, 10, 60]], dtype=np.float32
)
#: Ranges beyond this many metres share the farthest colour.
MAX_RANGE_M = 80.0
#: The error panel: a wrong pixel white (no class's colour: red is a traffic sign's), a right one
#: dark grey; empty pixels and pixels of the ignored class (train id 0, not scored) black.
ERROR_COLOR = (255, 255, 255)
CORRECT_COLOR = (80, 80, 80)
#: Layout of :func:`comparison_panel` and :func:`legend`, in pixels.
FONT_SIZE = 16
_MARGIN = 8
_SWATCH = 14
_LINE = FONT_SIZE + 8
#: The first row of the panels' pixels in a :func:`comparison_panel` (below the title and captions).
PANEL_TOP = 2 * _LINE


def range_colors(ranges: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: ``ranges`` in metres, log-scaled, through the colour map; pixels outside
    ``mask`` black."""
    t = np.log1p(np.clip(ranges, 0, MAX_RANGE_M)) / np.log1p(MAX_RANGE_M)
    position = t * (len(_RANGE_ANCHORS) - 1)
    low = np.minimum(position.astype(np.int64), len(_RANGE_ANCHORS) - 2)
    frac = (position - low)[..., None]
    rgb = _RANGE_ANCHORS[low] * (1 - frac) + _RANGE_ANCHORS[low + 1] * frac
    rgb[~mask] = 0
    return rgb.astype(np.uint8)


def label_colors(labels: np.ndarray, mask: np.ndarray, colors: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 class ``colors`` of the pixel ``labels`` (train ids); pixels outside ``mask`` black."""
    rgb = colors[labels]
    rgb[~mask] = 0
    return rgb


def error_colors(truth: np.ndarray, predicted: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: :data:`ERROR_COLOR` where ``predicted`` differs from ``truth`` (pixel train
    ids), :data:`CORRECT_COLOR` where they agree, black where empty or the truth is ignored (0)."""
    scored = mask & (truth != 0)
    rgb = np.zeros((*truth.shape, 3), np.uint8)
    rgb[scored & (truth == predicted)] = CORRECT_COLOR
    rgb[scored & (truth != predicted)] = ERROR_COLOR
    return rgb


def present_classes(mask: np.ndarray, *label_images: np.ndarray) -> list[int]:
    """The train ids (ignored class 0 left out) that ``label_images`` show within ``mask``, in order."""
    shown = np.unique(np.concatenate([labels[mask].ravel() for labels in label_images]))
    return [int(c) for c in shown if c != 0]


def legend(classes: Sequence[int], colors: np.ndarray, names: Sequence[str], width: int) -> np.ndarray:
    """(h, ``width``, 3) uint8 strip, white: a swatch of each class's colour and its name, in rows
    as wide as ``width``."""
    from PIL import Image, ImageDraw

    font = _font()
    entries, x, y = [], _MARGIN, _MARGIN
    for c in classes:
        step = _SWATCH + 6 + int(font.getlength(names[c])) + 2 * _MARGIN
        if x > _MARGIN and x + step > width:
            x, y = _MARGIN, y + _LINE
        entries.append((c, x, y))
        x += step
    image = Image.new("RGB", (width, y + _LINE + _MARGIN), "white")
    draw = ImageDraw.Draw(image)
    for c, x, y in entries:
        draw.rectangle((x, y + 2, x + _SWATCH - 1, y + 2 + _SWATCH - 1), fill=tuple(int(v) for v in colors[c]),
                       outline="black")
        draw.text((x + _SWATCH + 6, y), names[c], fill="black", font=font)
    return np.asarray(image)


def comparison_panel(truth: np.ndarray, predicted: np.ndarray, mask: np.ndarray, colors: np.ndarray,
                     names: Sequence[str], scan: str, accuracy: float, miou: float, row_scale: int = 1) -> np.ndarray:
    """(h, 3 W + gaps, 3) uint8: a title naming ``scan`` and its (per-point) ``accuracy`` and
    ``miou`` (fractions), above ground truth | prediction | errors (:func:`error_colors`) of its
    range image's pixel train ids, each captioned, rows repeated ``row_scale`` times, and the
    :func:`legend` of the classes either shows below."""
    from PIL import Image, ImageDraw

    panels = [label_colors(truth, mask, colors), label_colors(predicted, mask, colors), error_colors(truth, predicted, mask)]
    captions = ["ground truth", "prediction", "errors: white where prediction and truth differ, grey where they agree"]
    height, width = truth.shape[0] * row_scale, truth.shape[1]
    image = Image.new("RGB", (panel_left(3, width) - _MARGIN, PANEL_TOP + height), "white")
    draw = ImageDraw.Draw(image)
    font = _font()
    title = f"{scan}: accuracy {100 * accuracy:.1f} %, mIoU {100 * miou:.1f} % (over the classes in its ground truth)"
    draw.text((0, 0), title, fill="black", font=font)
    for i, (panel, caption) in enumerate(zip(panels, captions, strict=True)):
        left = panel_left(i, width)
        draw.text((left, _LINE), caption, fill="black", font=font)
        image.paste(Image.fromarray(np.repeat(panel, row_scale, axis=0)), (left, PANEL_TOP))
    key = legend(present_classes(mask, truth, predicted), colors, names, image.width)
    return np.concatenate([np.asarray(image), key], axis=0)


def panel_left(index: int, width: int) -> int:
    """The first column of panel ``index`` (0 truth, 1 prediction, 2 errors) of a
    :func:`comparison_panel` of ``width``-pixel-wide range images."""
    return index * (width + _MARGIN)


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


def _font() -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    from PIL import ImageFont

    return ImageFont.load_default(size=FONT_SIZE)  # Pillow's own font: no system fonts needed
