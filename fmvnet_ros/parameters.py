"""Every parameter of ``fmvnet_node``: name, default, meaning and allowed range, in one table.

The node declares them from this table (with ``ParameterDescriptor`` ranges) and validates the
values; ``config/fmvnet_node.yaml`` documents the same set (a test keeps the two equal).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fmvnet_core.engine import PRECISION_CHOICES
from fmvnet_core.errors import FmvnetError
from fmvnet_ros.scan_io import MISSING_RING_POLICIES

# The CPU-sized model: Fast FMVNet at 64x512. The 64x2048 one (models/fast_fmvnet_semantickitti.onnx)
# is for robots with a GPU execution provider.
SHIPPED_MODEL = "models/fast_fmvnet_semantickitti_64x512.onnx"
RELIABILITIES = ("best_effort", "reliable")


@dataclass(frozen=True)
class ParameterSpec:
    name: str
    default: object  # str | int | float | bool | list[str]
    description: str
    range: tuple[float, float] | None = None  # inclusive, for int and float parameters
    choices: tuple[str, ...] | None = None  # allowed values of a string parameter


PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "model_path",
        SHIPPED_MODEL,
        "ONNX model written by `fmvnet export` (its metadata gives classes, colours and the "
        "range-image pipeline). A relative path is looked up in the working directory, then in "
        "share/fmvnet_ros/ of the install, then in the source tree.",
    ),
    ParameterSpec(
        "providers",
        ["auto"],
        "ONNX Runtime execution providers in order of preference, full or short names (tensorrt, "
        "cuda, openvino, cpu), CPU always last; [auto] tries TensorRT, CUDA, OpenVINO, CPU and "
        "keeps the first that runs the model. An unknown name stops the node.",
    ),
    ParameterSpec(
        "precision",
        "auto",
        "Inference precision of an fp32 model: fp32, bf16 (OpenVINO on CPUs with bf16), fp16 "
        "(TensorRT; OpenVINO emulates it on CPUs); auto takes the provider's fastest precision "
        "whose labels agreed with fp32 on >= 99 % of real-scan pixels at export, else fp32.",
        choices=PRECISION_CHOICES,
    ),
    ParameterSpec("threads", 0, "Inference threads (ONNX Runtime intra-op, OpenVINO's); 0 = the runtime's default.", (0, 256)),
    ParameterSpec(
        "sensor_profile",
        "",
        "Sensor name in config/sensors.yaml (hdl64e, hdl32e, vlp16, vlp32c, os128, pandora40); "
        "empty = the sensor of the model's training data.",
    ),
    ParameterSpec(
        "num_rings",
        0,
        "Lasers of the sensor (16, 32, 64, 128 ...); 0 = those of sensor_profile (empty: of the "
        "model's training sensor). With scan unfolding (SU++) it must equal the model's height.",
        (0, 1024),
    ),
    ParameterSpec(
        "fov_up_deg",
        0.0,
        "Upper vertical field of view, used only by spherical projection; fov_up_deg = "
        "fov_down_deg = 0 takes it from sensor_profile (empty: the model's training sensor).",
        (-90.0, 90.0),
    ),
    ParameterSpec("fov_down_deg", 0.0, "Lower vertical field of view (see fov_up_deg).", (-90.0, 90.0)),
    ParameterSpec(
        "ring_field",
        "ring",
        "Name of the per-point laser index field (Velodyne/Ouster: ring, Hesai/nebula: channel, "
        "others: laser_id). Must differ from intensity_field and from x, y, z.",
    ),
    ParameterSpec(
        "intensity_field",
        "intensity",
        "Name of the intensity field (kitti2bag: i, Ouster: intensity or reflectivity).",
    ),
    ParameterSpec(
        "intensity_scale",
        1.0,
        "Multiplies the intensity field before the model. The model expects the range of its "
        "training data (SemanticKITTI remission: 0-1), so a 0-255 driver needs 0.00392156862745098. "
        "Never guessed: the value used is logged at start-up.",
        (0.0, 1.0e6),
    ),
    ParameterSpec(
        "missing_ring",
        "rig",
        "What to do with an unorganised cloud that has no ring field: rig = Ring Indices "
        "Generation (Alg. 1, clouds in sensor order such as KITTI), sp = spherical projection, "
        "reject = skip the scan. Organised clouds use their row as ring.",
        choices=MISSING_RING_POLICIES,
    ),
    ParameterSpec("min_points", 100, "Scans with fewer points (width x height, missing returns included) are skipped.", (1, 100_000_000)),
    ParameterSpec(
        "max_points",
        0,
        "Scans with more points are skipped; 0 = 2 x rings x max_ring_points of the sensor profile.",
        (0, 100_000_000),
    ),
    ParameterSpec(
        "filtered_classes",
        ["unlabeled"],
        "Class names (model metadata) removed from ~/output/filtered; points without a label "
        "(missing returns) have class 0, 'unlabeled' in SemanticKITTI.",
    ),
    ParameterSpec(
        "filtered_crop_box",
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        "[x_min, y_min, z_min, x_max, y_max, z_max] in the cloud's frame: points inside are also "
        "removed from ~/output/filtered (the robot's own body); all zeros = no box.",
    ),
    ParameterSpec(
        "skew.odometry_topic",
        "",
        "nav_msgs/Odometry topic whose twist skews deskewed (motion-compensated) input back "
        "before projection (sec. skew the deskewing scans); empty = off.",
    ),
    ParameterSpec(
        "skew.time_field",
        "time",
        "Per-point time field used for skewing; when the cloud lacks it, time comes from the "
        "azimuth and the sensor's scan period.",
    ),
    ParameterSpec(
        "skew.time_scale",
        1.0,
        "Multiplies the time field to give seconds (Ouster t in ns: 1e-9).",
        (0.0, 1.0e6),
    ),
    ParameterSpec(
        "qos.input.reliability",
        "best_effort",
        "Input QoS reliability: best_effort (sensor-data QoS, what drivers publish) or reliable.",
        choices=RELIABILITIES,
    ),
    ParameterSpec("qos.input.depth", 1, "Input QoS history depth.", (1, 100)),
    ParameterSpec(
        "qos.output.reliability",
        "reliable",
        "QoS reliability of every output topic: reliable or best_effort.",
        choices=RELIABILITIES,
    ),
    ParameterSpec("qos.output.depth", 1, "QoS history depth of every output topic.", (1, 100)),
    ParameterSpec(
        "diagnostics.max_processing_ms",
        100.0,
        "Processing-time budget per scan; /diagnostics warns above it and errors above twice it.",
        (0.1, 100_000.0),
    ),
    ParameterSpec(
        "diagnostics.max_drop_ratio",
        0.2,
        "/diagnostics warns when more than this fraction of the scans received in a period were "
        "dropped (a newer scan arrived first) or malformed.",
        (0.0, 1.0),
    ),
    ParameterSpec("diagnostics.period_s", 1.0, "Period of /diagnostics messages.", (0.1, 60.0)),
    ParameterSpec(
        "debug.publish_timings",
        True,
        "Publish ~/debug/processing_time/<stage>_ms and ~/debug/pipeline_latency_ms.",
    ),
)


class ParameterValueError(FmvnetError, ValueError):
    """A parameter has a value the node cannot use; the message names the parameter."""


def check_value(spec: ParameterSpec, value: Any) -> None:
    """Raise :class:`ParameterValueError` when ``value`` is outside the spec's range or choices."""
    if spec.choices is not None and value not in spec.choices:
        raise ParameterValueError(
            f"parameter {spec.name}: {value!r} is not one of {', '.join(spec.choices)}"
        )
    if spec.range is not None and not spec.range[0] <= value <= spec.range[1]:
        raise ParameterValueError(
            f"parameter {spec.name}: {value!r} is outside [{spec.range[0]}, {spec.range[1]}]"
        )
