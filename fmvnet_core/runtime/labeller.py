"""The node's per-scan work without ROS: parameter values + model -> labels for a cloud buffer.

``fmvnet_node`` wraps a :class:`ScanLabeller` in subscriptions and publishers; ``fmvnet replay``
(offline) and ``fmvnet bench`` call the same object on clouds read from bags or KITTI files,
so all three label a scan in exactly one way. Nothing here imports rclpy or torch.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.lib.recfunctions import repack_fields

from fmvnet_core.config import SensorProfile, sensor_profile, share_candidates
from fmvnet_core.errors import ConfigError, FmvnetError
from fmvnet_core.inference.engine import InferenceEngine
from fmvnet_core.inference.metadata import ModelError, ModelMetadata
from fmvnet_core.inference.providers import ProviderUnavailable
from fmvnet_core.projection.pipeline import Pipeline, PipelineConfig, Prepared
from fmvnet_core.runtime.parameters import ModelSettings, NodeSettings, SensorSettings
from fmvnet_core.runtime.scan_input import InputScan, ScanRejected, read_scan
from fmvnet_core.runtime.scan_io import write_labelled
from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.scan import skew as skewing
from fmvnet_core.scan.ring_order import RingOrder
from fmvnet_core.support.timing import labeller_timings

#: Range (m) of the synthetic scan that :meth:`ScanLabeller.warm_up` labels.
WARM_UP_RANGE_M = 10.0



class StartupError(FmvnetError, RuntimeError):
    """The node cannot start; the message says which parameter or file is wrong."""


class Log(Protocol):
    """What the labeller needs of a logger: rclpy's and :mod:`logging`'s both fit."""

    def info(self, message: str) -> object: ...

    def warning(self, message: str) -> object: ...


def resolve_model_path(
    value: str,
    setting: str = "parameter model_path",
    remedy: str = "pass -p model_path:=/path/to/model.onnx",
) -> Path:
    """The model file: absolute, or relative to cwd, then to the source tree and the install's
    share/fmvnet_ros (:func:`fmvnet_core.config.share_candidates`).

    ``setting`` names where the value came from and ``remedy`` how to give another, for the
    error message (the node's parameter by default; the CLI passes its own option).
    """
    path = Path(value).expanduser()
    if path.is_absolute():
        candidates = [path]
    else:
        candidates = [Path.cwd() / path, *share_candidates(path)]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise StartupError(
        f"{setting}: model file {value!r} not found (looked in: "
        + ", ".join(str(c) for c in candidates)
        + f"). Export one with `fmvnet export` and {remedy}"
    )


def resolve_sensor(settings: SensorSettings, config: PipelineConfig, meta: ModelMetadata, log: Log) -> SensorProfile:
    """The sensor from ``sensor_profile`` (else the model's training sensor), with ``num_rings``
    and ``fov_*_deg`` applied when set, checked against the model (a fixed-size SU++ model needs
    one row per ring; a dynamic-shape one takes the sensor's ring count as its height)."""
    trained_on = sensor_profile(meta.training_sensor)
    if settings.profile:
        try:
            profile = sensor_profile(settings.profile)
        except ConfigError as err:
            raise StartupError(f"parameter sensor_profile: {err}") from err
        source = f"sensor_profile {profile.name}"
    else:
        profile, source = trained_on, f"the model's training sensor {trained_on.name}"
    num_rings = settings.num_rings or profile.num_rings
    if settings.num_rings:
        source += f", num_rings {num_rings}"
    fov = settings.fov_deg or (profile.fov_up_deg, profile.fov_down_deg)
    height = num_rings if meta.dynamic_shape and config.projection == "su++" else config.height
    log.info(
        f"sensor: {num_rings} rings, vertical FOV {fov[0]:g}..{fov[1]:g} deg (from {source}); "
        f"range image {height}x{config.width}"
    )
    if config.projection == "su++" and num_rings != height:
        raise StartupError(
            f"parameters sensor_profile/num_rings: the model needs {config.height}-row range images and "
            f"scan unfolding gives one row per ring, but the sensor has {num_rings} rings; use a model "
            f"exported for this sensor (fmvnet export --sensor {profile.name} ...)"
        )
    if num_rings != trained_on.num_rings:
        log.warning(
            f"the model was trained on {trained_on.name} ({trained_on.num_rings} rings) and now sees a "
            f"{num_rings}-ring sensor: expect lower accuracy than on its training data"
        )
    return dataclasses.replace(profile, num_rings=num_rings, fov_up_deg=fov[0], fov_down_deg=fov[1])


def open_engine(model_path: Path, settings: ModelSettings, log: Log) -> InferenceEngine:
    """The model on the fastest runtime that runs it (``providers``/``precision`` auto) or the first
    one named that does, each failure a StartupError naming the parameter to change; what was
    chosen, timed and skipped is logged."""
    try:
        engine = InferenceEngine(model_path, list(settings.providers), settings.threads or None, settings.precision)
    except ValueError as err:
        raise StartupError(f"parameter providers: {err}") from err
    except ProviderUnavailable as err:
        raise StartupError(f"parameters providers/precision: {err}") from err
    except ModelError as err:
        raise StartupError(f"parameter model_path: {err}") from err
    meta, config = engine.metadata, engine.pipeline_config
    log.info(
        f"model {model_path} ({meta.architecture}, {meta.precision}, "
        f"{'trained: ' + meta.training_data if meta.trained else 'UNTRAINED (random weights)'}) "
        f"on {engine.provider} in {engine.precision}; {meta.num_classes} classes from {meta.dataset}; "
        f"pipeline {config.projection} {config.height}x{config.width}, KNNI {config.knni_variant}, "
        f"{config.postprocess} {config.nla_window}x{config.nla_window}"
    )
    for reason in engine.skipped:
        log.info(f"execution provider skipped: {reason}")
    if engine.passed_over:
        log.info(f"precision auto passed over {'; '.join(engine.passed_over)}")
    if len(engine.timings) > 1:
        log.info(f"runtimes timed on the warm-up input: {'; '.join(t.describe() for t in engine.timings)}")
    if not meta.trained:
        log.warning(f"{model_path.name} has random weights ({meta.training_data}): its labels mean nothing")
    return engine


@dataclass(frozen=True)
class LabelledScan:
    """One scan after the model: the cloud as it came, the accepted input, per-point and per-pixel
    predictions."""

    cloud: pc.CloudBuffer  # as label() was given it: the labelled output keeps its width, height, is_dense
    scan: InputScan
    prepared: Prepared
    label_image: np.ndarray  # (H, W) uint16
    labels: np.ndarray  # (M,) uint16, one per valid point of ``scan``
    confidence: np.ndarray  # (M,) float32
    timings_ms: dict[str, float]  # timing.LABELLER_STAGES


class ScanLabeller:
    """Model, sensor, pipelines and input settings built once from the node's parameter values."""

    def __init__(self, settings: NodeSettings, log: Log) -> None:
        self._log = log
        model_path = resolve_model_path(settings.model.path)
        self.engine = open_engine(model_path, settings.model, log)
        meta = self.engine.metadata
        config = self.engine.pipeline_config
        self.model_path = model_path
        self._min_confidence = np.float32(0.9 / meta.num_classes)  # margin for bf16 rounding
        self.class_names = meta.class_names
        self.colors = meta.colors_array
        self.packed_colors = pc.pack_rgb(self.colors)

        self.sensor = resolve_sensor(settings.sensor, config, meta, log)
        if meta.dynamic_shape and config.projection == "su++":
            config = dataclasses.replace(config, height=self.sensor.num_rings)
        # Spherical projection, in the sensor's field of view: every cloud of a model trained on
        # SP, and clouds without rings under missing_ring: sp.
        self.sp_pipeline = Pipeline(
            dataclasses.replace(config, projection="sp", fov_up_deg=self.sensor.fov_up_deg,
                                fov_down_deg=self.sensor.fov_down_deg)
        )
        self.pipeline = self.sp_pipeline if config.projection == "sp" else Pipeline(config)
        self._skewing_on = bool(settings.skew.odometry_topic)
        self.settings = settings.input.for_sensor(self.sensor, read_rings=config.projection == "su++")
        intensity_range = meta.training_intensity_range
        self._train_intensity_max = float(intensity_range[1])
        self._intensity_warned = False
        self._ring_mode = settings.sensor.ring_order
        self._ring_order: RingOrder | None = None
        self._warming = False
        log.info(
            f"intensity: field '{self.settings.intensity_field}' x intensity_scale {self.settings.intensity_scale:g} "
            f"(the model was trained on {meta.dataset} intensities in {list(intensity_range)}); rings: field "
            f"'{self.settings.ring_field}', else the row of organised clouds, else missing_ring: "
            f"{self.settings.missing_ring}; points per scan {self.settings.min_points}..{self.settings.max_points}"
        )

    def retune(self, settings: NodeSettings) -> None:
        """Take the live input parameters of ``settings`` (intensity_scale, min_points,
        max_points) from the next scan on; the others were fixed at construction."""
        given = settings.input.for_sensor(self.sensor, self.settings.read_rings)
        tuned = dataclasses.replace(self.settings, **{
            name: getattr(given, name) for name in ("intensity_scale", "min_points", "max_points")})
        if tuned.intensity_scale != self.settings.intensity_scale:
            self._intensity_warned = False  # the check of the first scan's intensities starts over
        self.settings = tuned

    def label(self, cloud: pc.CloudBuffer, twist: tuple[np.ndarray, np.ndarray] | None = None) -> LabelledScan:
        """One cloud buffer -> labels; raises ``scan_input.ScanRejected`` for scans to skip.

        ``twist`` = (angular, linear velocity in the LiDAR frame) skews deskewed input back
        (Sec. IV-B) before projection.
        """
        scan, pipeline, prepared, convert_ms = self._prepare(cloud, twist)
        inferred_start = time.perf_counter()
        label_image, confidence_image = self.engine.run(prepared.tensor)
        inferred = time.perf_counter()
        labels, confidence = pipeline.postprocess(prepared, label_image, confidence_image)
        assigned = time.perf_counter()
        assert confidence is not None  # the engine gives confidences
        # A softmax maximum lies in [1/C, 1]; NaN weights give NaN on ONNX Runtime's CPU kernels
        # but 0 on OpenVINO's, so both count.
        if confidence.size and not confidence.min() >= self._min_confidence:  # NaN propagates, compares False
            broken = ~(confidence >= self._min_confidence)
            raise ScanRejected(
                "non_finite_output",
                f"the model gave non-finite or impossible confidences (outside [1/{self.engine.metadata.num_classes}, "
                f"1]) for {int(broken.sum())} of {confidence.size} points; labels not published (input beyond "
                f"what {self.model_path.name} can represent, or a broken model file)",
            )
        timings = labeller_timings(convert_ms, prepared.timings_ms, (inferred - inferred_start) * 1e3,
                                   (assigned - inferred) * 1e3)
        return LabelledScan(cloud, scan, prepared, label_image, labels, confidence, timings)

    def labelled_cloud(self, result: LabelledScan) -> pc.CloudBuffer:
        """The labelled output of ``result`` (:func:`scan_io.write_labelled`), in this model's colours."""
        return write_labelled(result.cloud, result.scan, result.labels, result.confidence, self.packed_colors)

    def _prepare(
        self, cloud: pc.CloudBuffer, twist: tuple[np.ndarray, np.ndarray] | None
    ) -> tuple[InputScan, Pipeline, Prepared, float]:
        """:meth:`label` up to the network input: (scan, its pipeline, prepared, convert ms)."""
        start = time.perf_counter()
        settings = self.settings  # one scan, one set of live parameters (retune swaps them whole)
        scan = read_scan(cloud, settings, self._ring_mode, self._ring_order, self.model_path.name)
        self._keep_ring_order(scan.ring_order)
        self._check_intensity(scan, settings.intensity_scale)
        points = scan.points if twist is None else self._skewed(scan, twist)
        # read_scan resolved the rows (RIG, or the ring order): the pipeline's rings stage, not convert.
        convert_ms = (time.perf_counter() - start) * 1e3 - scan.rings_ms
        pipeline = self.pipeline if scan.rows is not None else self.sp_pipeline
        # RIG's azimuths are those of the points as received, not of skewed ones.
        prepared = pipeline.preprocess(points, scan.rows, azimuth=scan.azimuth if twist is None else None)
        prepared.timings_ms["rings"] += scan.rings_ms
        return scan, pipeline, prepared, convert_ms

    def warm_up(self) -> float:
        """Label one synthetic scan, so that the first real one pays for neither compiling (or
        loading from numba's cache) the per-point loops nor ONNX Runtime's first run.

        The scan: one ring per sensor ring, one point per image column, on a cylinder, in the
        configured field names; skewed by a small twist when skewing is on; its ring order is
        learned, then checked on it again, as a sensor's would be. Unless ring-less
        clouds are rejected, the same scan without its ring field is then made ready for the
        model too, down the path such clouds take (RIG or SP). Returns the seconds it took.
        """
        start = time.perf_counter()
        settings = self.settings
        cloud = self._cylinder(self.pipeline.config.width)
        names = ("x", "y", "z", settings.intensity_field)
        twist = (np.array([0.0, 0.0, 0.1]), np.array([1.0, 0.0, 0.0])) if self._skewing_on else None
        try:
            with self.synthetic_scans():
                self.labelled_cloud(self.label(pc.CloudBuffer.of_array(cloud), twist))
                self._prepare(pc.CloudBuffer.of_array(cloud), twist)  # with the order learned, as every later scan
                if settings.missing_ring != "reject":
                    self._prepare(pc.CloudBuffer.of_array(repack_fields(cloud[list(names)])), twist)
        except (ScanRejected, ModelError) as err:  # a graph whose size disagrees with its metadata, NaN weights
            raise StartupError(f"parameter model_path: {self.model_path.name} failed on the warm-up scan: {err}") from err
        return time.perf_counter() - start

    @contextmanager
    def synthetic_scans(self) -> Iterator[None]:
        """Label synthetic scans (:meth:`warm_up`'s, :meth:`timing_cloud`) inside: their ring order
        is not the sensor's, so it is neither logged nor kept."""
        self._warming = True
        try:
            yield
        finally:
            self._warming, self._ring_order = False, None

    def timing_cloud(self) -> pc.CloudBuffer:
        """A sensor-sized scan (one point per ring and sensor column, as :meth:`warm_up`'s) to time
        the per-scan path on (inside :meth:`synthetic_scans`): per-point stages cost what a real
        scan of the sensor costs."""
        return pc.CloudBuffer.of_array(self._cylinder(self.sensor.width))

    def _cylinder(self, columns: int) -> np.ndarray:
        """``columns`` points per ring (as many as the scan-size bounds allow) on a cylinder of
        :data:`WARM_UP_RANGE_M`, in the configured field names, ring field included."""
        settings = self.settings
        rings = self.sensor.num_rings
        columns = max(1, min(columns, settings.max_points // rings, settings.max_ring_points))
        azimuth = np.tile(np.linspace(0.0, 2.0 * np.pi, columns, endpoint=False), rings)
        elevation = np.repeat(np.radians(np.linspace(self.sensor.fov_up_deg, self.sensor.fov_down_deg, rings)), columns)
        names = ("x", "y", "z", settings.intensity_field)
        cloud = np.zeros(rings * columns, dtype=[(name, "<f4") for name in names] + [(settings.ring_field, "<u2")])
        cloud["x"] = WARM_UP_RANGE_M * np.cos(elevation) * np.cos(azimuth)
        cloud["y"] = WARM_UP_RANGE_M * np.cos(elevation) * np.sin(azimuth)
        cloud["z"] = WARM_UP_RANGE_M * np.sin(elevation)
        cloud[settings.ring_field] = np.repeat(np.arange(rings), columns)
        return cloud

    def _keep_ring_order(self, order: RingOrder | None) -> None:
        """Keep the ring order a scan's rows were put in for the next scan (RIG's and ring-less
        scans have none and leave it); log it when it was learned, and under ``auto`` when it
        was relearned differently, unless the scan is synthetic."""
        previous = self._ring_order
        if order is None or order is previous:
            return
        self._ring_order = order
        if self._warming:
            return
        if previous is None:
            self._log.info(f"{order.describe()} (ring_order: {self._ring_mode})")
        elif not np.array_equal(previous.lut, order.lut) and self._ring_mode == "auto":
            self._log.warning(f"the rings' elevations changed: now {order.describe()}")

    def _check_intensity(self, scan: InputScan, scale: float) -> None:
        """Warn once (again after a new intensity_scale) when the scaled intensities lie far
        outside the model's training range, either way, with the intensity_scale that maps them onto it."""
        if self._intensity_warned or scan.points.size == 0:
            return
        peak, trained = scan.peak_intensity, self._train_intensity_max
        if peak > 2 * trained:
            problem = "above"
        elif 0 < peak < trained / 20:
            problem = "far below"
        else:
            return
        # The driver's likely full scale: the first common one (float 0-1, 8 bit, 16 bit) it fits.
        raw_max = next((m for m in (1.0, 255.0, 65535.0) if peak / scale <= m), peak / scale)
        self._intensity_warned = True
        self._log.warning(
            f"intensity reaches {peak:g} after intensity_scale {scale:g}, {problem} the model's training range "
            f"0..{trained:g}: if the driver's intensities run 0..{raw_max:g}, set intensity_scale:="
            f"{trained / raw_max:.10g}"
        )

    def _skewed(self, scan: InputScan, twist: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        period = self.sensor.scan_period_s
        if scan.rel_time is not None:
            rel_time = skewing.relative_time_from_field(scan.rel_time, period)
        else:
            rel_time = skewing.relative_time_from_azimuth(scan.points, period)
        return skewing.skew(scan.points, rel_time, *twist)
