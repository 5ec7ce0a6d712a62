"""Every parameter of ``fmvnet_node``: name, default, meaning and allowed range, in one table.

The node declares them from this table (with ``ParameterDescriptor`` ranges) and validates the
values with the settings loader (:mod:`fmvnet_core.config.loader`); ``config/fmvnet_node.yaml`` is
written from it (:mod:`fmvnet_core.runtime.parameter_file`; a test keeps the file as written). The
:data:`LIVE_PARAMETERS` may change while the node runs, each new value checked by the same
:meth:`NodeSettings.from_values` as at start-up; the others are read-only, for the reason in
:data:`READ_ONLY_BECAUSE`.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import GenericAlias
from typing import Any

import numpy as np

from fmvnet_core.config import model_family, sensor_profiles
from fmvnet_core.config.loader import require_choice, require_range, typed
from fmvnet_core.errors import ConfigError
from fmvnet_core.inference.precision import PRECISION_CHOICES
from fmvnet_core.runtime.scan_input import MISSING_RING_POLICIES, InputSettings
from fmvnet_core.scan.ring_order import RING_ORDERS

#: The node's name, hence its topics' namespace (``/fmvnet_node/...``).
NODE_NAME = "fmvnet_node"
#: ``model_path`` naming the shipped CPU family (config/models.yaml, fmvnet_core.runtime.model_choice).
AUTO_MODEL = "auto"
#: The offline commands' default model, which keep no rate: the family's most accurate. The
#: 64x2048 Fast FMVNet (models/fast_fmvnet_semantickitti.onnx) is for robots with a GPU provider.
SHIPPED_MODEL = model_family().candidates[0]
RELIABILITIES = ("best_effort", "reliable")


@dataclass(frozen=True)
class ParameterSpec:
    name: str
    default: object  # str | int | float | bool | list[str]
    description: str
    range: tuple[float, float] | None = None  # inclusive, for int and float parameters
    choices: tuple[str, ...] | None = None  # allowed values of a string parameter


PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("model_path", AUTO_MODEL,
        "ONNX model written by `fmvnet export` (its metadata gives classes, colours and the "
        "range-image pipeline). A relative path is looked up in the working directory, then in "
        "the source tree, then in share/fmvnet_ros/ of the install. auto = the shipped CPU family "
        "(config/models.yaml): at start-up each is timed through the whole per-scan path and the "
        "most accurate whose scan time leaves 15 % of the sensor's period free is kept (logged, "
        "and in /diagnostics); a named file is kept as it is."),
    ParameterSpec("scan_rate_hz", 0.0,
        "Scans per second the node must keep up with, for model_path auto; 0 = the sensor's "
        "(sensor_profile's scan period; empty: the model's training sensor, 10 Hz for HDL-64E).",
        (0.0, 1000.0)),
    ParameterSpec("providers", ["auto"],
        "ONNX Runtime execution providers in order of preference, full or short names (tensorrt, "
        "cuda, openvino, cpu), CPU always last; [auto] with precision auto times every provider and "
        "precision that runs the model here on the warm-up input and keeps the fastest; named "
        "providers keep the first that runs it. An unknown name stops the node."),
    ParameterSpec("precision", "auto",
        "Inference precision of an fp32 model: fp32, bf16 (OpenVINO on CPUs with bf16), fp16 "
        "(TensorRT; OpenVINO emulates it on CPUs); auto considers fp32 and each faster precision "
        "whose labels agreed with fp32 on >= 99 % of real-scan pixels at export, and keeps the "
        "fastest on the warm-up input.",
        choices=PRECISION_CHOICES),
    ParameterSpec("threads", 0, "Inference threads (ONNX Runtime intra-op, OpenVINO's); 0 = the runtime's default.", (0, 256)),
    ParameterSpec("sensor_profile", "",
        "Sensor name in config/sensors.yaml; empty = the sensor the model was trained for."),
    ParameterSpec("num_rings", 0,
        "Lasers of the sensor (16, 32, 64, 128 ...); 0 = those of sensor_profile (empty: of the "
        "model's training sensor). With scan unfolding (SU++) it must equal the model's height.",
        (0, 1024)),
    ParameterSpec("fov_up_deg", 0.0,
        "Upper vertical field of view, used only by spherical projection; fov_up_deg = "
        "fov_down_deg = 0 takes it from sensor_profile (empty: the model's training sensor).",
        (-90.0, 90.0)),
    ParameterSpec("fov_down_deg", 0.0, "Lower vertical field of view (see fov_up_deg).", (-90.0, 90.0)),
    ParameterSpec("ring_order", "auto",
        "How ring values map to range-image rows (top beam in row 0): auto learns each ring's "
        "elevation from the first scans (top-first, bottom-first and laser-id numbering alike) and "
        "re-checks it; top_first / bottom_first pin the numbering; by_elevation learns it on every scan.",
        choices=RING_ORDERS),
    ParameterSpec("ring_field", "ring",
        "Name of the per-point laser index field (Velodyne/Ouster: ring, Hesai/nebula: channel, "
        "others: laser_id). Must differ from intensity_field and from x, y, z."),
    ParameterSpec("intensity_field", "intensity",
        "Name of the intensity field (kitti2bag: i, Ouster: intensity or reflectivity)."),
    ParameterSpec("intensity_scale", 1.0,
        "Multiplies the intensity field before the model. The model expects the range of its "
        "training data (SemanticKITTI remission: 0-1), so a 0-255 driver needs 0.00392156862745098. "
        "Never guessed: the value used is logged at start-up.",
        (0.0, 1.0e6)),
    ParameterSpec("missing_ring", "rig",
        "What to do with an unorganised cloud that has no ring field: rig = Ring Indices "
        "Generation (Alg. 1, clouds in sensor order such as KITTI), sp = spherical projection, "
        "reject = skip the scan. Organised clouds use their row as ring.",
        choices=MISSING_RING_POLICIES),
    ParameterSpec("min_points", 100, "Scans with fewer points (width x height, missing returns included) are skipped.", (1, 100_000_000)),
    ParameterSpec("max_points", 0,
        "Scans with more points are skipped; 0 = 2 x rings x max_ring_points of the sensor profile.",
        (0, 100_000_000)),
    ParameterSpec("filtered_classes", ["unlabeled"],
        "Class names (model metadata) removed from ~/output/filtered; points without a label "
        "(missing returns) have class 0, 'unlabeled' in SemanticKITTI."),
    ParameterSpec("filtered_crop_box", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        "[x_min, y_min, z_min, x_max, y_max, z_max] in the cloud's frame: points inside are also "
        "removed from ~/output/filtered (the robot's own body); all zeros = no box."),
    ParameterSpec("skew.odometry_topic", "",
        "nav_msgs/Odometry topic whose twist skews deskewed (motion-compensated) input back "
        "before projection (Sec. IV-B); empty = off."),
    ParameterSpec("skew.time_field", "time",
        "Per-point time field used for skewing; when the cloud lacks it, time comes from the "
        "azimuth and the sensor's scan period."),
    ParameterSpec("skew.time_scale", 1.0,
        "Multiplies the time field to give seconds (Ouster t in ns: 1e-9).",
        (0.0, 1.0e6)),
    ParameterSpec("qos.input.reliability", "best_effort",
        "Input QoS reliability: best_effort (sensor-data QoS, what drivers publish) or reliable.",
        choices=RELIABILITIES),
    ParameterSpec("qos.input.depth", 1, "Input QoS history depth.", (1, 100)),
    ParameterSpec("qos.output.reliability", "reliable",
        "QoS reliability of every output topic: reliable or best_effort.",
        choices=RELIABILITIES),
    ParameterSpec("qos.output.depth", 1, "QoS history depth of every output topic.", (1, 100)),
    ParameterSpec("diagnostics.max_processing_ms", 100.0,
        "Processing-time budget per scan; /diagnostics warns above it and errors above twice it.",
        (0.1, 100_000.0)),
    ParameterSpec("diagnostics.max_drop_ratio", 0.2,
        "/diagnostics warns when more than this fraction of the scans of a period (received or lost "
        "in transit) were dropped (a newer scan arrived first), malformed or lost in transit.",
        (0.0, 1.0)),
    ParameterSpec("diagnostics.period_s", 1.0, "Period of /diagnostics messages.", (0.1, 60.0)),
    ParameterSpec("debug.publish_timings", True,
        "Publish ~/debug/processing_time/<stage>_ms and ~/debug/pipeline_latency_ms."),
    ParameterSpec("strict_parameters", False,
        "An override of a parameter the node does not have (a typo such as knni_window) stops the "
        "node instead of only being warned about."),
)


#: The parameters that may change while the node runs: each scan (each /diagnostics report) reads
#: them anew, so a new value applies from the next one.
LIVE_PARAMETERS = (
    "intensity_scale", "min_points", "max_points", "filtered_classes", "filtered_crop_box",
    "diagnostics.max_processing_ms", "diagnostics.max_drop_ratio",
)
_MODEL = "the model is loaded and warmed up with it"
_SENSOR = "the range-image pipeline and the warm-up scan are built for this sensor"
_LAYOUT = "it describes the driver's cloud layout, which does not change while the driver runs"
#: Why each of the other parameters is read-only: what the node builds from it at start-up.
READ_ONLY_BECAUSE = {
    "model_path": _MODEL,
    "scan_rate_hz": "model_path auto chooses the model for this rate at start-up",
    "providers": _MODEL,
    "precision": _MODEL,
    "threads": _MODEL,
    "sensor_profile": _SENSOR,
    "num_rings": _SENSOR,
    "fov_up_deg": _SENSOR,
    "fov_down_deg": _SENSOR,
    "ring_order": "the ring order is learned from the first scans under it",
    "ring_field": _LAYOUT + " (and the learned ring order belongs to this field)",
    "intensity_field": _LAYOUT,
    "missing_ring": "the warm-up prepares the path it chooses for clouds without rings",
    "skew.odometry_topic": "the odometry subscription is created for this topic",
    "skew.time_field": _LAYOUT,
    "skew.time_scale": _LAYOUT,
    "qos.input.reliability": "the input subscription is created with this QoS",
    "qos.input.depth": "the input subscription is created with this QoS",
    "qos.output.reliability": "the output publishers are created with this QoS",
    "qos.output.depth": "the output publishers are created with this QoS",
    "diagnostics.period_s": "the /diagnostics timer is created with this period",
    "debug.publish_timings": "the timing publishers are created, or not, at start-up",
    "strict_parameters": "it judges the overrides given at start-up",
}


class ParameterValueError(ConfigError):
    """A parameter has a value the node cannot use; the message names the parameter."""


SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}


def is_live(name: str) -> bool:
    return name in LIVE_PARAMETERS


def described(spec: ParameterSpec) -> str:
    """``spec.description``, for ``sensor_profile`` with the sensor names of config/sensors.yaml:
    what both the parameter file and ``ros2 param describe`` begin with."""
    if spec.name == "sensor_profile":
        return f"{spec.description} Sensors: {', '.join(sensor_profiles())}."
    return spec.description


def takes_effect(spec: ParameterSpec) -> str:
    """When a new value of the live parameter ``spec`` applies: the diagnostics thresholds at the
    next ``/diagnostics`` report, the others with the next scan."""
    return "the next /diagnostics report" if spec.name.startswith("diagnostics.") else "the next scan"


def descriptor_text(spec: ParameterSpec) -> str:
    """What ``ros2 param describe`` shows: the description, then whether and how it may change."""
    if is_live(spec.name):
        return (f"{described(spec)} Live: a new value applies from {takes_effect(spec)}, checked as at start-up "
                "(an invalid one is refused with the reason and the old one stays).")
    return f"{described(spec)} Read-only: {READ_ONLY_BECAUSE[spec.name]}; restart the node to change it."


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
    """``value`` in the spec's type (:func:`fmvnet_core.config.loader.typed`: an int is a float where a
    float is due, lists become tuples), or :class:`ParameterValueError` when its type, range or
    choice is wrong."""
    where = f"parameter {spec.name}"
    default = spec.default
    hint: object = type(default)
    if isinstance(default, list):
        hint = GenericAlias(tuple, (type(default[0]), ...))  # tuple[ITEM, ...]
    try:
        checked = typed(value, hint, where)
        if spec.choices is not None:
            require_choice(checked, spec.choices, where)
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


@dataclass(frozen=True)
class ModelSettings:
    path: str
    providers: tuple[str, ...]
    precision: str
    threads: int  # 0 = the runtime's default


@dataclass(frozen=True)
class SensorSettings:
    profile: str  # "" = the model's training sensor
    num_rings: int  # 0 = the profile's
    fov_deg: tuple[float, float] | None  # (up, down); None = the profile's
    ring_order: str


@dataclass(frozen=True)
class FilterSettings:
    classes: tuple[str, ...]
    crop_box: tuple[float, ...] | None  # (x_min, y_min, z_min, x_max, y_max, z_max); None = no box


@dataclass(frozen=True)
class SkewSettings:
    odometry_topic: str  # "" = skewing off
    time_field: str
    time_scale: float


@dataclass(frozen=True)
class QosSettings:
    reliability: str
    depth: int


@dataclass(frozen=True)
class DiagnosticsSettings:
    max_processing_ms: float
    max_drop_ratio: float
    period_s: float


@dataclass(frozen=True)
class NodeSettings:
    """Every parameter of the node, validated and grouped; built once by :meth:`from_values`."""

    model: ModelSettings
    sensor: SensorSettings
    input: InputSettings  # without the sensor's values (InputSettings.for_sensor adds them)
    filtered: FilterSettings
    skew: SkewSettings
    input_qos: QosSettings
    output_qos: QosSettings
    diagnostics: DiagnosticsSettings
    publish_timings: bool
    strict_parameters: bool
    scan_rate_hz: float  # 0 = the sensor's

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
        v = {spec.name: check_value(spec, values.get(spec.name, spec.default)) for spec in PARAMETERS}
        if not v["model_path"].strip():
            raise ParameterValueError(
                f"parameter model_path is empty; pass -p model_path:=/path/to/model.onnx "
                f"(or leave it out for the shipped family: {AUTO_MODEL})"
            )
        fov = (v["fov_up_deg"], v["fov_down_deg"])
        if any(fov) and fov[0] <= fov[1]:
            raise ParameterValueError(
                f"parameters fov_up_deg {fov[0]:g} and fov_down_deg {fov[1]:g}: up must be above down"
            )
        if v["intensity_field"] in COORDINATES or v["ring_field"] in (*COORDINATES, v["intensity_field"]):
            raise ParameterValueError(
                f"parameters ring_field '{v['ring_field']}' and intensity_field '{v['intensity_field']}' must "
                "name two different fields, neither of them x, y or z"
            )
        return cls(
            model=ModelSettings(v["model_path"], v["providers"], v["precision"], v["threads"]),
            sensor=SensorSettings(v["sensor_profile"], v["num_rings"], fov if any(fov) else None, v["ring_order"]),
            input=InputSettings(v["ring_field"], v["intensity_field"], v["intensity_scale"], v["missing_ring"],
                                v["min_points"], v["max_points"],
                                v["skew.time_field"] if v["skew.odometry_topic"] else "", v["skew.time_scale"]),
            filtered=FilterSettings(v["filtered_classes"], _crop_box(v["filtered_crop_box"])),
            skew=SkewSettings(v["skew.odometry_topic"], v["skew.time_field"], v["skew.time_scale"]),
            input_qos=QosSettings(v["qos.input.reliability"], v["qos.input.depth"]),
            output_qos=QosSettings(v["qos.output.reliability"], v["qos.output.depth"]),
            diagnostics=DiagnosticsSettings(v["diagnostics.max_processing_ms"], v["diagnostics.max_drop_ratio"],
                                            v["diagnostics.period_s"]),
            publish_timings=v["debug.publish_timings"],
            strict_parameters=v["strict_parameters"],
            scan_rate_hz=v["scan_rate_hz"],
        )

    def with_model(self, path: str) -> NodeSettings:
        return dataclasses.replace(self, model=dataclasses.replace(self.model, path=path))


COORDINATES = ("x", "y", "z")


def _crop_box(values: tuple[float, ...]) -> tuple[float, ...] | None:
    if len(values) != 6:
        raise ParameterValueError(f"parameter filtered_crop_box: expected 6 numbers, got {len(values)}")
    if not any(values):
        return None
    if any(low >= high for low, high in zip(values[:3], values[3:])):
        raise ParameterValueError(
            f"parameter filtered_crop_box: minimum {list(values[:3])} not below maximum {list(values[3:])}"
        )
    return values
