"""The range-image pipeline around a segmentation model: points -> network input -> point labels.

One :class:`PipelineConfig` says how a model's images are made (projection, size, KNNI,
normalisation, back-projection); it travels inside exported models so that the ROS node, the
bag replay, training and the benchmarks all build exactly the images the model was trained on.
:class:`Pipeline` composes the pure functions of ``projection``, ``range_image`` and
``postprocess`` from that config and times each stage.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

import numpy as np

from ..config import Normalization, SensorProfile, dataset_config, sensor_profile
from ..config.loader import load, require, require_literals
from ..errors import DataError, odd_window_problem
from ..scan.rings import ring_indices
from ..support.timing import POSTPROCESS_STAGE, PREPROCESS_STAGES, stage_ms
from .postprocess import knn_vote, lut_pixels, nla_pixels, read_pixels
from .projection import Projection, scan_unfolding, spherical_projection
from .range_image import KnniVariant, knni_fill, network_input, pixel_labels

#: "su++" (scan unfolding++, needs rings) or "sp" (spherical projection)
ProjectionKind = Literal["su++", "sp"]
#: Labels from range-image pixels back to points: NLA (Sec. III-D), the pixel's own, a KNN vote.
PostProcess = Literal["nla", "lut", "knn"]
#: KNN post-processing with the paper's 7x7 window uses CENet's settings (k = search = 7).
KNN_SIGMA = 1.0
KNN_CUTOFF = 2.0


@dataclass(frozen=True, kw_only=True)
class PipelineConfig:
    """How range images are made for one model and how its predictions go back to points."""

    projection: ProjectionKind
    height: int
    width: int
    fov_up_deg: float  # used by "sp" only
    fov_down_deg: float  # used by "sp" only
    knni_variant: Literal[KnniVariant, "none"]
    normalization: Normalization
    postprocess: PostProcess = "nla"
    knni_window: int = 3
    nla_window: int = 7  # window of NLA and of the KNN vote

    def __post_init__(self) -> None:  # the types are the loader's (from_dict) or the caller's
        require_literals(self, "pipeline")
        for key in ("height", "width"):
            value = getattr(self, key)
            require(isinstance(value, int) and value >= 1, f"pipeline.{key}", "an integer >= 1", value)
        for key, window, minimum in (("knni_window", self.knni_window, 3), ("nla_window", self.nla_window, 1)):
            problem = odd_window_problem(window, minimum)
            require(problem is None, f"pipeline.{key}", str(problem), window)
        require(isinstance(self.normalization, Normalization), "pipeline.normalization",  # which checks its values
                "a fmvnet_core.config.Normalization", self.normalization)

    @classmethod
    def from_dataset(cls, name: str, width: int | None = None, sensor: str | None = None) -> PipelineConfig:
        """The paper's setting for a dataset: SU++ at the sensor's size, KNNI-A, NLA 7x7.

        ``sensor`` names a profile of config/sensors.yaml whose geometry (rings, width, FOV)
        replaces that of the dataset's own sensor; the normalisation stays the dataset's.
        """
        dataset = dataset_config(name)
        profile = dataset.sensor if sensor is None else sensor_profile(sensor)
        return cls(projection="su++", knni_variant="A", normalization=dataset.normalization, **_geometry(profile, width))

    def with_sensor(self, profile: SensorProfile, width: int | None = None) -> PipelineConfig:
        """This config at a sensor's geometry: one row per ring (SU++), the profile's width
        unless ``width`` is given, its vertical FOV (SP)."""
        return replace(self, **_geometry(profile, width))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values (normalisation as ``{"means": [...], "stds": [...], "limits": [[low, high], ...]}``)."""
        data = asdict(self)
        data["normalization"] = {
            "means": [float(m) for m in self.normalization.means],
            "stds": [float(s) for s in self.normalization.stds],
        }
        if self.normalization.limits is not None:
            data["normalization"]["limits"] = [[float(v) for v in pair] for pair in self.normalization.limits]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PipelineConfig:
        """Inverse of :meth:`to_dict` (a model's metadata), read by the settings loader: unknown,
        missing or mistyped keys are errors naming them (``pipeline.height``); models exported
        before ``normalization.limits`` existed have none."""
        return load(cls, data, "pipeline")


def _geometry(profile: SensorProfile, width: int | None) -> dict[str, Any]:
    """The :class:`PipelineConfig` fields a sensor profile decides."""
    return {
        "height": profile.num_rings,
        "width": profile.width if width is None else int(width),
        "fov_up_deg": profile.fov_up_deg,
        "fov_down_deg": profile.fov_down_deg,
    }


@dataclass(frozen=True)
class Prepared:
    """One scan made ready for the model, plus what is needed to map predictions back."""

    projection: Projection
    tensor: np.ndarray  # (6, H, W) float32 network input (its channel 5 is the mask)
    range_image: np.ndarray  # (H, W) float32 range of each pixel's point after KNNI, 0 where none
    filled: np.ndarray  # (H, W) bool: KNNI filled the pixel in
    labels: np.ndarray | None  # (H, W) uint16 train ids through KNNI, when labels were given
    timings_ms: dict[str, float] = field(default_factory=dict)


class Pipeline:
    """Pre- and post-processing of one model, built from its :class:`PipelineConfig`."""

    def __init__(self, config: PipelineConfig):
        self.config = config

    def _project(self, points: np.ndarray, rows: np.ndarray | None, azimuth: np.ndarray | None) -> Projection:
        config = self.config
        if config.projection == "sp":
            return spherical_projection(points, config.height, config.width, config.fov_up_deg, config.fov_down_deg)
        assert rows is not None, "SU++ projects rows (preprocess runs RIG without them)"
        return scan_unfolding(points, rows, config.height, config.width, azimuth)

    def preprocess(
        self,
        points: np.ndarray,
        rows: np.ndarray | None = None,
        labels: np.ndarray | None = None,
        azimuth: np.ndarray | None = None,
    ) -> Prepared:
        """(N, 4) finite float32 points (x, y, z, intensity) -> the network input.

        ``rows`` is the range-image row of each point, top beam in row 0 (Eq. (7)): a dataset
        adapter's ``Scan.ring_index``, or a cloud's as :func:`fmvnet_core.scan.ring_source.resolve_rings`
        decided it. For SU++ without them the rows are generated by RIG (Alg. 1), which needs the
        points in sensor order. ``labels`` are per-point train ids, carried into
        ``Prepared.labels`` (and through KNNI) for training. ``azimuth`` is ``azimuth_deg(points)``
        when the caller has it already (a ``RingReport`` of these very points; not of points
        moved since, e.g. skewed), so SU++ does not compute it again.
        ``timings_ms`` gets :data:`~fmvnet_core.support.timing.PREPROCESS_STAGES`: ``rings`` (RIG;
        0 when the scan has its rows, to which a caller that resolved them adds its time), ``project``
        (LUT, and the label image if labels are given), ``knni`` (Alg. 2 on the LUT) and ``tensor``
        (the network input and range image, gathered from the points).
        """
        config = self.config
        start = rings_done = time.perf_counter()
        if config.projection == "su++" and rows is None:  # KITTI-style scans in sensor order: RIG (Alg. 1)
            rings = ring_indices(points, max_rings=config.height)
            rows, azimuth = rings.ring_index, rings.azimuth
            rings_done = time.perf_counter()
        projection = self._project(points, rows, azimuth)
        label_image = None if labels is None else pixel_labels(projection, labels)
        projected = time.perf_counter()
        fill = None
        if config.knni_variant != "none":
            fill = knni_fill(projection, config.knni_window, config.knni_variant, label_image)
        knni_done = time.perf_counter()
        tensor, range_image = network_input(points, projection, config.normalization, fill)
        done = time.perf_counter()
        filled = fill.filled if fill is not None else np.zeros((config.height, config.width), dtype=bool)
        timings = stage_ms(PREPROCESS_STAGES, (start, rings_done, projected, knni_done, done))
        return Prepared(projection, tensor, range_image, filled, label_image, timings)

    def postprocess(
        self,
        prepared: Prepared,
        label_image: np.ndarray,
        confidence_image: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Per-pixel predictions -> ((N,) uint16 labels, (N,) float32 confidences or None).

        Adds ``timings_ms["postprocess"]`` to ``prepared``.
        """
        start = time.perf_counter()
        config = self.config
        projection = prepared.projection
        size = (projection.height, projection.width)
        for name, image in (("label image", label_image), ("confidence image", confidence_image)):
            if image is not None and image.shape != size:
                raise DataError(f"Pipeline.postprocess: {name} has shape {image.shape}, the range image is {size}")
        range_image = prepared.range_image
        if config.postprocess == "knn":
            labels = knn_vote(
                range_image,
                label_image,
                projection,
                num_classes=int(label_image.max()) + 1,
                k=config.nla_window,
                search=config.nla_window,
                sigma=KNN_SIGMA,
                cutoff=KNN_CUTOFF,
            )
            pixels = lut_pixels(projection)
        else:
            if config.postprocess == "nla":
                pixels = nla_pixels(range_image, projection, config.nla_window)
            else:
                pixels = lut_pixels(projection)
            labels = read_pixels(label_image, pixels, np.uint16)
        confidence = None
        if confidence_image is not None:
            confidence = read_pixels(confidence_image, pixels, np.float32)
        prepared.timings_ms[POSTPROCESS_STAGE] = (time.perf_counter() - start) * 1e3
        return labels, confidence
