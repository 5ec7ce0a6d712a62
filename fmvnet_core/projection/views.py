"""A scan's range images as the paper's Fig. 1 shows them: SP, SU++, and SU++ filled by KNNI
(what ``fmvnet viz`` and ``fmvnet demo`` draw)."""

from __future__ import annotations

import numpy as np

from .pipeline import PipelineConfig
from .projection import scan_unfolding, spherical_projection
from .range_image import RangeImage, build_range_image, knni

#: The views of :func:`range_images`: SP, SU++, SU++ filled by KNNI.
VIEWS = ("sp", "su", "su_knni")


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
