"""Every parameter of ``fmvnet_node``, once: the fields of the node's settings tree.

:class:`NodeSettings` is a tree of frozen dataclasses, one section per concern (model, sensor,
input, filtered output, skewing, QoS, diagnostics); each field that is a node parameter is made
by :func:`parameter`, which gives its ROS name, default, description, range and whether it is
live (when a new value takes effect) or read-only (why). Its choices are its ``Literal`` type.
Everything else is read from those fields: :data:`PARAMETERS` (what the node declares, with
``ParameterDescriptor`` ranges, and what ``ros2 param describe`` shows), ``config/fmvnet_node.yaml``
and the README's parameter table (:mod:`fmvnet_core.runtime.parameter_file`; a test fails when
either differs from what it writes). Values are typed by the settings loader
(:func:`fmvnet_core.config.loader.typed`); a live parameter's new value is checked by the same
:meth:`NodeSettings.from_values` as at start-up.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, is_dataclass
from typing import Any, Literal, get_args, get_origin, get_type_hints

import numpy as np

from fmvnet_core.config import SensorProfile, model_family, sensor_profiles
from fmvnet_core.config.loader import require_range, typed
from fmvnet_core.errors import ConfigError
from fmvnet_core.inference.precision import Precision
from fmvnet_core.scan.ring_order import RingOrderMode
from fmvnet_core.scan.ring_source import MissingRing

#: The node's name, hence its topics' namespace (``/fmvnet_node/...``).
NODE_NAME = "fmvnet_node"
#: ``model_path`` naming the shipped CPU family (config/models.yaml, fmvnet_core.runtime.model_choice).
AUTO_MODEL = "auto"
#: The offline commands' default model, which keep no rate: the family's most accurate. The
#: 64x2048 Fast FMVNet (models/fast_fmvnet_semantickitti.onnx) is for robots with a GPU provider.
SHIPPED_MODEL = model_family().candidates[0]
Reliability = Literal["best_effort", "reliable"]
COORDINATES = ("x", "y", "z")

_NEXT_SCAN = "the next scan"
_NEXT_REPORT = "the next /diagnostics report"


@dataclass(frozen=True)
class ParameterSpec:
    """One node parameter as the node declares it, read from its settings field."""

    name: str
    default: object  # as ROS and YAML give it: str | int | float | bool | list
    description: str
    hint: Any  # the field's type: the loader types values by it
    range: tuple[float, float] | None = None  # inclusive, for int and float parameters
    choices: tuple[str, ...] | None = None  # allowed values of a string parameter (its Literal)
    takes_effect: str | None = None  # live: when a new value applies; None: read-only
    read_only: str | None = None  # why it is read-only: what the node builds from it at start-up

    @property
    def live(self) -> bool:
        return self.takes_effect is not None


@dataclass(frozen=True)
class _Parameter:
    """What :func:`parameter` puts in a field's metadata."""

    name: str
    description: str
    range: tuple[float, float] | None
    takes_effect: str | None
    read_only: str | None


def parameter(name: str, default: Any, description: str, *, range: tuple[float, float] | None = None,
              live: str | None = None, read_only: str | None = None) -> Any:
    """A settings field that is the node parameter ``name``: live (``live`` says when a new value
    takes effect) or read-only (``read_only`` says why), never both."""
    assert (live is None) != (read_only is None), f"{name}: live or read-only, with its reason"
    return field(default=default, metadata={"parameter": _Parameter(name, description, range, live, read_only)})


_MODEL = "the model is loaded and warmed up with it"
_SENSOR = "the range-image pipeline and the warm-up scan are built for this sensor"
_LAYOUT = "it describes the driver's cloud layout, which does not change while the driver runs"
_INPUT_QOS = "the input subscription is created with this QoS"
_OUTPUT_QOS = "the output publishers are created with this QoS"


class ParameterValueError(ConfigError):
    """A parameter has a value the node cannot use; the message names the parameter."""


@dataclass(frozen=True)
class ModelSettings:
    path: str = parameter("model_path", AUTO_MODEL,
        "ONNX model written by `fmvnet export` (its metadata gives classes, colours and the "
        "range-image pipeline). A relative path is looked up in the working directory, then in "
        "the source tree, then in share/fmvnet_ros/ of the install. auto = the shipped CPU family "
        "(config/models.yaml): at start-up each is timed through the whole per-scan path and the "
        "most accurate whose scan time leaves 15 % of the sensor's period free is kept (logged, "
        "and in /diagnostics); a named file is kept as it is.", read_only=_MODEL)
    scan_rate_hz: float = parameter("scan_rate_hz", 0.0,
        "Scans per second the node must keep up with, for model_path auto; 0 = the sensor's "
        "(sensor_profile's scan period; empty: the model's training sensor, 10 Hz for HDL-64E).",
        range=(0.0, 1000.0), read_only="model_path auto chooses the model for this rate at start-up")
    providers: tuple[str, ...] = parameter("providers", ("auto",),
        "ONNX Runtime execution providers in order of preference, full or short names (tensorrt, "
        "cuda, openvino, cpu), CPU always last; [auto] with precision auto times every provider and "
        "precision that runs the model here on the warm-up input and keeps the fastest; named "
        "providers keep the first that runs it. An unknown name stops the node.", read_only=_MODEL)
    precision: Precision = parameter("precision", "auto",
        "Inference precision of an fp32 model: fp32, bf16 (OpenVINO on CPUs with bf16), fp16 "
        "(TensorRT; OpenVINO emulates it on CPUs); auto considers fp32 and each faster precision "
        "whose labels agreed with fp32 on >= 99 % of real-scan pixels at export, and keeps the "
        "fastest on the warm-up input.", read_only=_MODEL)
    threads: int = parameter("threads", 0,
        "Inference threads (ONNX Runtime intra-op, OpenVINO's); 0 = the runtime's default.",
        range=(0, 256), read_only=_MODEL)

    def __post_init__(self) -> None:
        if not self.path.strip():
            raise ParameterValueError(
                f"parameter model_path is empty; pass -p model_path:=/path/to/model.onnx "
                f"(or leave it out for the shipped family: {AUTO_MODEL})"
            )


@dataclass(frozen=True)
class SensorSettings:
    profile: str = parameter("sensor_profile", "",
        "Sensor name in config/sensors.yaml; empty = the sensor the model was trained for.", read_only=_SENSOR)
    num_rings: int = parameter("num_rings", 0,
        "Lasers of the sensor (16, 32, 64, 128 ...); 0 = those of sensor_profile (empty: of the "
        "model's training sensor). With scan unfolding (SU++) it must equal the model's height.",
        range=(0, 1024), read_only=_SENSOR)
    fov_up_deg: float = parameter("fov_up_deg", 0.0,
        "Upper vertical field of view, used only by spherical projection; fov_up_deg = "
        "fov_down_deg = 0 takes it from sensor_profile (empty: the model's training sensor).",
        range=(-90.0, 90.0), read_only=_SENSOR)
    fov_down_deg: float = parameter("fov_down_deg", 0.0, "Lower vertical field of view (see fov_up_deg).",
                                    range=(-90.0, 90.0), read_only=_SENSOR)
    ring_order: RingOrderMode = parameter("ring_order", "auto",
        "How ring values map to range-image rows (top beam in row 0): auto learns each ring's "
        "elevation from the first scans (top-first, bottom-first and laser-id numbering alike) and "
        "re-checks it; top_first / bottom_first pin the numbering; by_elevation learns it on every scan.",
        read_only="the ring order is learned from the first scans under it")

    def __post_init__(self) -> None:
        if self.fov_deg is not None and self.fov_up_deg <= self.fov_down_deg:
            raise ParameterValueError(
                f"parameters fov_up_deg {self.fov_up_deg:g} and fov_down_deg {self.fov_down_deg:g}: up must be above down"
            )

    @property
    def fov_deg(self) -> tuple[float, float] | None:
        """(up, down) as given; None (both 0) = the profile's."""
        return (self.fov_up_deg, self.fov_down_deg) if self.fov_up_deg or self.fov_down_deg else None


@dataclass(frozen=True)
class InputSettings:
    """How the node reads the fields of its input clouds: its input parameters, then what the
    sensor and skewing add (:meth:`for_sensor`, :meth:`NodeSettings.from_values`) before
    :func:`fmvnet_core.runtime.scan_input.read_scan` takes them."""

    ring_field: str = parameter("ring_field", "ring",
        "Name of the per-point laser index field (Velodyne/Ouster: ring, Hesai/nebula: channel, "
        "others: laser_id). Must differ from intensity_field and from x, y, z.",
        read_only=_LAYOUT + " (and the learned ring order belongs to this field)")
    intensity_field: str = parameter("intensity_field", "intensity",
        "Name of the intensity field (kitti2bag: i, Ouster: intensity or reflectivity).", read_only=_LAYOUT)
    intensity_scale: float = parameter("intensity_scale", 1.0,
        "Multiplies the intensity field before the model. The model expects the range of its "
        "training data (SemanticKITTI remission: 0-1), so a 0-255 driver needs 0.00392156862745098. "
        "Never guessed: the value used is logged at start-up.", range=(0.0, 1.0e6), live=_NEXT_SCAN)
    missing_ring: MissingRing = parameter("missing_ring", "rig",
        "What to do with an unorganised cloud that has no ring field: rig = Ring Indices "
        "Generation (Alg. 1, clouds in sensor order such as KITTI), sp = spherical projection, "
        "reject = skip the scan. Organised clouds use their row as ring.",
        read_only="the warm-up prepares the path it chooses for clouds without rings")
    min_points: int = parameter("min_points", 100,
        "Scans with fewer points (width x height, missing returns included) are skipped.",
        range=(1, 100_000_000), live=_NEXT_SCAN)
    max_points: int = parameter("max_points", 0,
        "Scans with more points are skipped; 0 = 2 x rings x max_ring_points of the sensor profile.",
        range=(0, 100_000_000), live=_NEXT_SCAN)
    time_field: str = ""  # skew.time_field while skewing is on; "" = no per-point time field is used
    time_scale: float = 1.0  # skew.time_scale: multiplies the time field to give seconds
    num_rings: int = 0  # the sensor's (for_sensor)
    max_ring_points: int = 0  # RIG validation rule (Alg. 1), the sensor's (for_sensor)
    read_rings: bool = True  # False for models on spherical projection, which need no rings

    def __post_init__(self) -> None:
        if self.intensity_field in COORDINATES or self.ring_field in (*COORDINATES, self.intensity_field):
            raise ParameterValueError(
                f"parameters ring_field '{self.ring_field}' and intensity_field '{self.intensity_field}' must "
                "name two different fields, neither of them x, y or z"
            )

    def for_sensor(self, sensor: SensorProfile, read_rings: bool) -> InputSettings:
        """These settings for ``sensor``: its rings and RIG bound, ``max_points`` 0 made twice
        the points the sensor can give."""
        return dataclasses.replace(
            self, num_rings=sensor.num_rings, max_ring_points=sensor.max_ring_points, read_rings=read_rings,
            max_points=self.max_points or 2 * sensor.num_rings * sensor.max_ring_points,
        )


@dataclass(frozen=True)
class FilterSettings:
    classes: tuple[str, ...] = parameter("filtered_classes", ("unlabeled",),
        "Class names (model metadata) removed from ~/output/filtered; points without a label "
        "(missing returns) have class 0, 'unlabeled' in SemanticKITTI.", live=_NEXT_SCAN)
    crop_box_values: tuple[float, ...] = parameter("filtered_crop_box", (0.0,) * 6,
        "[x_min, y_min, z_min, x_max, y_max, z_max] in the cloud's frame: points inside are also "
        "removed from ~/output/filtered (the robot's own body); all zeros = no box.", live=_NEXT_SCAN)

    def __post_init__(self) -> None:
        values = self.crop_box_values
        if len(values) != 6:
            raise ParameterValueError(f"parameter filtered_crop_box: expected 6 numbers, got {len(values)}")
        if any(values) and any(low >= high for low, high in zip(values[:3], values[3:])):
            raise ParameterValueError(
                f"parameter filtered_crop_box: minimum {list(values[:3])} not below maximum {list(values[3:])}"
            )

    @property
    def crop_box(self) -> tuple[float, ...] | None:
        """(x_min, y_min, z_min, x_max, y_max, z_max); None = no box."""
        return self.crop_box_values if any(self.crop_box_values) else None


@dataclass(frozen=True)
class SkewSettings:
    odometry_topic: str = parameter("skew.odometry_topic", "",
        "nav_msgs/Odometry topic whose twist skews deskewed (motion-compensated) input back "
        "before projection (Sec. IV-B); empty = off.", read_only="the odometry subscription is created for this topic")
    time_field: str = parameter("skew.time_field", "time",
        "Per-point time field used for skewing; when the cloud lacks it, time comes from the "
        "azimuth and the sensor's scan period.", read_only=_LAYOUT)
    time_scale: float = parameter("skew.time_scale", 1.0,
        "Multiplies the time field to give seconds (Ouster t in ns: 1e-9).", range=(0.0, 1.0e6), read_only=_LAYOUT)


@dataclass(frozen=True)
class InputQos:
    reliability: Reliability = parameter("qos.input.reliability", "best_effort",
        "Input QoS reliability: best_effort (sensor-data QoS, what drivers publish) or reliable.", read_only=_INPUT_QOS)
    depth: int = parameter("qos.input.depth", 1, "Input QoS history depth.", range=(1, 100), read_only=_INPUT_QOS)


@dataclass(frozen=True)
class OutputQos:
    reliability: Reliability = parameter("qos.output.reliability", "reliable",
        "QoS reliability of every output topic: reliable or best_effort.", read_only=_OUTPUT_QOS)
    depth: int = parameter("qos.output.depth", 1, "QoS history depth of every output topic.", range=(1, 100),
                           read_only=_OUTPUT_QOS)


@dataclass(frozen=True)
class DiagnosticsSettings:
    max_processing_ms: float = parameter("diagnostics.max_processing_ms", 100.0,
        "Processing-time budget per scan; /diagnostics warns above it and errors above twice it.",
        range=(0.1, 100_000.0), live=_NEXT_REPORT)
    max_drop_ratio: float = parameter("diagnostics.max_drop_ratio", 0.2,
        "/diagnostics warns when more than this fraction of the scans of a period (received or lost "
        "in transit) were dropped (a newer scan arrived first), malformed or lost in transit.",
        range=(0.0, 1.0), live=_NEXT_REPORT)
    period_s: float = parameter("diagnostics.period_s", 1.0, "Period of /diagnostics messages.", range=(0.1, 60.0),
                                read_only="the /diagnostics timer is created with this period")


@dataclass(frozen=True)
class NodeSettings:
    """Every parameter of the node, validated and grouped; built once by :meth:`from_values`."""

    model: ModelSettings = field(default_factory=ModelSettings)
    sensor: SensorSettings = field(default_factory=SensorSettings)
    input: InputSettings = field(default_factory=InputSettings)  # without the sensor's values (for_sensor)
    filtered: FilterSettings = field(default_factory=FilterSettings)
    skew: SkewSettings = field(default_factory=SkewSettings)
    input_qos: InputQos = field(default_factory=InputQos)
    output_qos: OutputQos = field(default_factory=OutputQos)
    diagnostics: DiagnosticsSettings = field(default_factory=DiagnosticsSettings)
    publish_timings: bool = parameter("debug.publish_timings", True,
        "Publish ~/debug/processing_time/<stage>_ms and ~/debug/pipeline_latency_ms.",
        read_only="the timing publishers are created, or not, at start-up")
    strict_parameters: bool = parameter("strict_parameters", False,
        "An override of a parameter the node does not have (a typo such as knni_window) stops the "
        "node instead of only being warned about.", read_only="it judges the overrides given at start-up")

    @classmethod
    def from_values(cls, values: Mapping[str, Any], warn: Callable[[str], object]) -> NodeSettings:
        """Settings from {parameter name: value} (defaults for the names missing).

        Names that are not parameters are passed to ``warn``, or, under ``strict_parameters``,
        raised. Raises :class:`ParameterValueError` naming the parameter for a value of the wrong
        type, range or choice, or for parameters that contradict each other.
        """
        unknown = unknown_parameters(values)
        if unknown:
            message = (f"{', '.join(unknown)}: not parameter(s) of {NODE_NAME} (see config/fmvnet_node.yaml)")
            if values.get("strict_parameters") is True:
                raise ParameterValueError(f"{message}; remove them, or set strict_parameters:=false to only warn")
            warn(f"{message}, ignored; strict_parameters:=true makes this an error")
        checked = {spec.name: check_value(spec, values.get(spec.name, spec.default)) for spec in PARAMETERS}
        settings = _section(cls, checked)
        # The cloud's time field is read only while skewing is on.
        reading = dataclasses.replace(settings.input, time_field=settings.skew.time_field if settings.skew.odometry_topic
                                      else "", time_scale=settings.skew.time_scale)
        return dataclasses.replace(settings, input=reading)

    def with_model(self, path: str) -> NodeSettings:
        return dataclasses.replace(self, model=dataclasses.replace(self.model, path=path))


def _section(cls: type[Any], checked: Mapping[str, Any]) -> Any:
    """``cls``, a section of the tree, from the checked parameter values (its other fields: their defaults)."""
    hints = get_type_hints(cls)
    values = {}
    for f in fields(cls):
        meta = f.metadata.get("parameter")
        if meta is not None:
            values[f.name] = checked[meta.name]
        elif isinstance(hints[f.name], type) and is_dataclass(hints[f.name]):
            values[f.name] = _section(hints[f.name], checked)
    return cls(**values)


def _parameter_specs(cls: type[Any]) -> Iterator[ParameterSpec]:
    """The parameters of the tree under ``cls``, in field order (the parameter file's)."""
    hints = get_type_hints(cls)
    for f in fields(cls):
        hint, meta = hints[f.name], f.metadata.get("parameter")
        if meta is not None:
            yield ParameterSpec(
                name=meta.name, default=list(f.default) if isinstance(f.default, tuple) else f.default,
                description=meta.description, hint=hint, range=meta.range,
                choices=get_args(hint) if get_origin(hint) is Literal else None,
                takes_effect=meta.takes_effect, read_only=meta.read_only,
            )
        elif isinstance(hint, type) and is_dataclass(hint):
            yield from _parameter_specs(hint)


PARAMETERS: tuple[ParameterSpec, ...] = tuple(_parameter_specs(NodeSettings))
SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}
#: The parameters that may change while the node runs: each scan (each /diagnostics report) reads
#: them anew, so a new value applies from the next one.
LIVE_PARAMETERS = tuple(spec.name for spec in PARAMETERS if spec.live)


def described(spec: ParameterSpec) -> str:
    """``spec.description``, for ``sensor_profile`` with the sensor names of config/sensors.yaml:
    what both the parameter file and ``ros2 param describe`` begin with."""
    if spec.name == "sensor_profile":
        return f"{spec.description} Sensors: {', '.join(sensor_profiles())}."
    return spec.description


def descriptor_text(spec: ParameterSpec) -> str:
    """What ``ros2 param describe`` shows: the description, then whether and how it may change."""
    if spec.live:
        return (f"{described(spec)} Live: a new value applies from {spec.takes_effect}, checked as at start-up "
                "(an invalid one is refused with the reason and the old one stays).")
    return f"{described(spec)} Read-only: {spec.read_only}; restart the node to change it."


def class_ids(names: Iterable[str], class_names: Sequence[str]) -> np.ndarray:
    """The model's class ids of ``filtered_classes`` (empty names skipped), or
    :class:`ParameterValueError` naming those the model does not have."""
    names = [name for name in names if name]
    unknown = [name for name in names if name not in class_names]
    if unknown:
        raise ParameterValueError(
            f"parameter filtered_classes: unknown class(es) {', '.join(unknown)}; the model's classes are "
            + ", ".join(class_names)
        )
    return np.array([list(class_names).index(name) for name in names], dtype=np.int64)


def check_value(spec: ParameterSpec, value: Any) -> Any:
    """``value`` in the parameter's type (:func:`fmvnet_core.config.loader.typed`: an int is a
    float where a float is due, lists become tuples, a Literal takes its choices), or
    :class:`ParameterValueError` when its type, range or choice is wrong."""
    where = f"parameter {spec.name}"
    try:
        checked = typed(value, spec.hint, where)
        if spec.range is not None:
            require_range(checked, *spec.range, where)
    except ConfigError as err:
        raise ParameterValueError(err.message) from err
    return checked


def unknown_parameters(names: Iterable[str]) -> list[str]:
    """The names that are not parameters of the node, each with the nearest real one if any."""
    unknown = []
    for name in names:
        if name not in SPECS:
            near = difflib.get_close_matches(name, SPECS, n=1)
            unknown.append(f"{name} (did you mean {near[0]}?)" if near else name)
    return unknown
