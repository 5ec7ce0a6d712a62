"""Range images as pictures: a scan's range images as the paper's Fig. 1 shows them
(:func:`range_images`, which ``fmvnet viz`` and ``fmvnet demo`` draw), range through a colour
map, labels in their class colours, and PNG files of them (Pillow, imported when one is written)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..projection.pipeline import PipelineConfig
from ..projection.projection import scan_unfolding, spherical_projection
from ..projection.range_image import RangeImage, build_range_image, knni
from . import outputs

#: The views of :func:`range_images`: SP, SU++, SU++ filled by KNNI.
VIEWS = ("sp", "su", "su_knni")

#: Anchor colours of the range colour map, near (t = 0) to far (t = 1): yellow, orange,
#: magenta, violet, dark blue.
_RANGE_ANCHORS = np.array(
    [[252, 255, 164], [250, 140, 10], [190, 55, 82], [100, 20, 110], [20, 10, 60]], dtype=np.float32
)
#: Ranges beyond this many metres share the farthest colour.
MAX_RANGE_M = 80.0


def range_images(
    points: np.ndarray,
    ring_index: np.ndarray,
    pipeline: PipelineConfig,
    labels: np.ndarray | None = None,
    views: tuple[str, ...] = VIEWS,
) -> dict[str, RangeImage]:
    """A scan's range images at the pipeline's size, each carrying ``labels`` (per-point train
    ids) per pixel when given, keyed by view in :data:`VIEWS` order: ``"sp"`` the spherical projection (the
    pipeline's vertical FOV), ``"su"`` SU++ of the rings ``ring_index``, ``"su_knni"`` SU++ filled
    by the pipeline's KNNI (window and variant; left out when its variant is ``"none"``)."""
    unknown = [view for view in views if view not in VIEWS]
    if unknown:
        raise ValueError(f"range_images: unknown views {unknown}; known: {', '.join(VIEWS)}")
    height, width = pipeline.height, pipeline.width
    images: dict[str, RangeImage] = {}
    if "sp" in views:
        sp = spherical_projection(points, height, width, pipeline.fov_up_deg, pipeline.fov_down_deg)
        images["sp"] = build_range_image(points, sp, labels)
    if "su" in views or "su_knni" in views:
        su = build_range_image(points, scan_unfolding(points, ring_index, height, width), labels)
        if "su" in views:
            images["su"] = su
        if "su_knni" in views and pipeline.knni_variant != "none":
            images["su_knni"] = knni(su, pipeline.knni_window, pipeline.knni_variant)
    return images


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
