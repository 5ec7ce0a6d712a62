"""ONNX Runtime inference of an exported FMVNet model (numpy + onnxruntime only: the runtime path).

An exported model is self-describing: everything the pipeline and the ROS node need (class
names, colours, raw ids, input normalisation, range-image geometry, KNNI/NLA settings, what the
model was trained on) is stored as JSON under the ``fmvnet`` key of the ONNX ``metadata_props``.

The graph has one input ``range_image`` (B, 6, H, W) float32 and three outputs: ``label``
(B, H, W) int32 argmax, ``confidence`` (B, H, W) float32 max softmax, and ``logits``
(B, C, H, W) float32 (used by the export self-check; the engine does not fetch it).
"""

from __future__ import annotations

import importlib
import json
import logging
import os
import statistics
import time
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np
import onnxruntime as ort

from fmvnet_core.config import dataset_config, input_limits
from fmvnet_core.errors import FmvnetError
from fmvnet_core.projection.pipeline import PipelineConfig
from fmvnet_core.projection.range_image import INPUT_CHANNELS

log = logging.getLogger(__name__)

METADATA_KEY = "fmvnet"
METADATA_FORMAT = 1
INPUT_NAME = "range_image"
OUTPUT_NAMES = ("label", "confidence", "logits")

class ModelError(FmvnetError, RuntimeError):
    """A model file is missing, is not ONNX, lacks fmvnet metadata, or cannot run the input."""


@dataclass(frozen=True)
class ModelMetadata:
    """What an exported model says about itself (stored as JSON in the ONNX file)."""

    architecture: str  # "fmvnet" | "fmvnet_bn" | "fast_fmvnet"
    stem: str
    dataset: str  # config/datasets/<dataset>.yaml the class map came from
    num_classes: int
    class_names: tuple[str, ...]
    colors: tuple[tuple[int, int, int], ...]  # train id -> RGB
    raw_ids: tuple[int, ...]  # train id -> raw label id
    input_means: tuple[float, ...]  # of INPUT_CHANNELS[:5]; the mask is not normalised
    input_stds: tuple[float, ...]
    pipeline: dict[str, Any]  # PipelineConfig.to_dict()
    trained: bool  # False: random initialisation (tests, benchmarks) -- never a real model
    training_data: str  # what it was trained on (sequences, epochs) or why it is untrained
    precision: str  # "fp32" | "fp16" | "int8"
    dynamic_shape: bool  # the graph accepts any H, W (else exactly pipeline height x width)
    fmvnet_version: str
    input_channels: tuple[str, ...] = INPUT_CHANNELS
    checkpoint: dict[str, Any] = field(default_factory=dict)  # epoch, step, source file
    verification: dict[str, Any] = field(default_factory=dict)  # export self-check figures
    format_version: int = METADATA_FORMAT
    # Files written before these fields were added read as their dataset's (training_sensor,
    # training_intensity_range): their images had the dataset sensor's geometry.
    sensor: str | None = None  # config/sensors.yaml profile the range images were made for
    intensity_range: tuple[float, float] | None = None  # intensities the model was trained on

    def __post_init__(self) -> None:
        n = self.num_classes
        problems = [
            f"{name} has {len(value)} entries, expected {n}"
            for name, value in (("class_names", self.class_names), ("colors", self.colors), ("raw_ids", self.raw_ids))
            if len(value) != n
        ]
        if len(self.input_means) != 5 or len(self.input_stds) != 5:
            problems.append("input_means and input_stds need 5 values (range, x, y, z, intensity)")
        norm = self.pipeline.get("normalization", {})
        in_pipeline = (tuple(map(float, norm.get("means", ()))), tuple(map(float, norm.get("stds", ()))))
        if in_pipeline != (tuple(map(float, self.input_means)), tuple(map(float, self.input_stds))):
            problems.append("input_means/input_stds differ from the pipeline's normalization")
        if self.precision not in ("fp32", "fp16", "int8"):
            problems.append(f"precision {self.precision!r} is not fp32, fp16 or int8")
        if problems:
            raise ModelError("invalid model metadata: " + "; ".join(problems))

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> ModelMetadata:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ModelError(f"model metadata is not valid JSON: {err}") from err
        if not isinstance(data, dict):
            raise ModelError("model metadata must be a JSON object")
        if data.get("format_version") != METADATA_FORMAT:
            raise ModelError(
                f"model metadata format {data.get('format_version')!r} is not supported (expected {METADATA_FORMAT})"
            )
        known = {f.name for f in fields(cls)}
        required = [f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING]
        missing = [name for name in required if name not in data]
        if missing:
            raise ModelError(f"model metadata lacks: {', '.join(missing)}")
        unknown = sorted(set(data) - known)
        if unknown:
            raise ModelError(f"model metadata has unknown keys: {', '.join(unknown)}")
        for name in ("class_names", "raw_ids", "input_means", "input_stds", "input_channels", "intensity_range"):
            if data.get(name) is not None:
                data[name] = tuple(data[name])
        data["colors"] = tuple(tuple(int(c) for c in rgb) for rgb in data["colors"])
        return cls(**data)

    @property
    def training_sensor(self) -> str:
        """The sensor profile the model's images were made for."""
        return self.sensor if self.sensor is not None else dataset_config(self.dataset).sensor.name

    @property
    def training_intensity_range(self) -> tuple[float, float]:
        """The range of the intensities the model was trained on."""
        if self.intensity_range is not None:
            return self.intensity_range
        low, high = dataset_config(self.dataset).intensity_range
        return float(low), float(high)

    @property
    def colors_array(self) -> np.ndarray:
        """(num_classes, 3) uint8 RGB palette."""
        return np.asarray(self.colors, dtype=np.uint8).reshape(self.num_classes, 3)



def read_metadata(path: str | os.PathLike) -> ModelMetadata:
    """The metadata of an ONNX model file, without building an inference engine."""
    path = Path(path)
    return _checked_metadata(path, _load(path, lambda source: ort.InferenceSession(
        source, providers=["CPUExecutionProvider"])))


def _load(path: Path, make: Callable[[str], ort.InferenceSession]) -> ort.InferenceSession:
    if not path.is_file():
        raise ModelError(f"model file not found: {path}")
    try:
        return make(str(path))
    except (ProviderUnavailable, ValueError):  # the provider, or the caller's settings: not the file
        raise
    except Exception as err:  # onnxruntime raises its own exception types (InvalidProtobuf, Fail...)
        raise ModelError(f"{path}: not a loadable ONNX model: {err}") from err


def _checked_metadata(path: Path, session: ort.InferenceSession) -> ModelMetadata:
    props = session.get_modelmeta().custom_metadata_map
    if METADATA_KEY not in props:
        raise ModelError(
            f"{path}: ONNX model lacks fmvnet metadata (metadata_props key {METADATA_KEY!r}); "
            "export it with `fmvnet export`"
        )
    try:
        metadata = ModelMetadata.from_json(props[METADATA_KEY])
    except ModelError as err:
        raise ModelError(f"{path}: {err}") from err
    names = {o.name for o in session.get_outputs()}
    if [i.name for i in session.get_inputs()] != [INPUT_NAME] or not set(OUTPUT_NAMES[:2]) <= names:
        raise ModelError(
            f"{path}: graph must have input {INPUT_NAME!r} and outputs {OUTPUT_NAMES[:2]}, has inputs "
            f"{[i.name for i in session.get_inputs()]} and outputs {sorted(names)}"
        )
    return metadata


# -- execution providers and precisions --------------------------------------------------------
#: Precisions a provider can run an fp32 model file in (``precision`` of the node and commands).
RUNTIME_PRECISIONS = ("fp32", "bf16", "fp16")
PRECISION_CHOICES = ("auto", *RUNTIME_PRECISIONS)
#: ``precision: auto`` takes a reduced precision only where its labels agreed with fp32 on at
#: least this share of the valid pixels of real scans (recorded by ``fmvnet export``).
MIN_RUNTIME_AGREEMENT = 0.99


class ProviderUnavailable(ModelError):
    """An execution provider is not installed, not in this onnxruntime build, or cannot run here."""


@dataclass(frozen=True)
class Provider:
    """An execution provider as the engine uses it.

    ``precisions`` are those it runs an fp32 file in, in the order ``precision: auto`` tries
    them: reduced precisions before fp32 where they are faster, after it where they are not
    (OpenVINO's fp16 on a CPU is emulated and slower than fp32, so auto never picks it there).
    ``plugin`` is the Python package of a plugin execution-provider library (ONNX Runtime's
    EP-library API: ``register_execution_provider_library`` + ``add_provider_for_devices``).
    """

    name: str
    short: str
    precisions: tuple[str, ...]
    install: str
    plugin: str | None = None


PROVIDERS: tuple[Provider, ...] = (
    Provider("TensorrtExecutionProvider", "tensorrt", ("fp16", "fp32"), "onnxruntime-gpu with TensorRT"),
    Provider("CUDAExecutionProvider", "cuda", ("fp32",), "onnxruntime-gpu"),
    Provider("OpenVINOExecutionProvider", "openvino", ("bf16", "fp32", "fp16"), "onnxruntime-ep-openvino",
             plugin="onnxruntime_ep_openvino"),
    Provider("CPUExecutionProvider", "cpu", ("fp32",), "onnxruntime"),
)
_BY_NAME = {key: p for p in PROVIDERS for key in (p.name.lower(), p.short)}
_OPENVINO_HINT = {"fp32": "f32", "bf16": "bf16", "fp16": "f16"}


def provider(name: str) -> Provider:
    """The provider of a full (``CUDAExecutionProvider``) or short (``cuda``) name, any case."""
    found = _BY_NAME.get(name.lower()) or _BY_NAME.get(name.lower().removesuffix("executionprovider"))
    if found is None:
        raise ValueError(
            f"unknown execution provider {name!r}; known: "
            + ", ".join(f"{p.short} ({p.name})" for p in PROVIDERS)
        )
    return found


def resolve_providers(requested: list[str] | tuple[str, ...] | None) -> list[Provider]:
    """The providers to try, in order: ``None`` or ``["auto"]`` -> TensorRT, CUDA, OpenVINO, CPU;
    else the named ones (an unknown name is a ValueError), CPU appended as the last resort."""
    if not requested or [r.lower() for r in requested] == ["auto"]:
        return list(PROVIDERS)
    chosen: list[Provider] = []
    for name in requested:
        found = provider(name)
        if found not in chosen:
            chosen.append(found)
    if PROVIDERS[-1] not in chosen:
        chosen.append(PROVIDERS[-1])
    return chosen


#: Plugin libraries this process has registered with ONNX Runtime (its registry is per process
#: and refuses a second registration), by provider name.
_REGISTERED_PLUGINS: dict[str, str] = {}


def _register_plugin(spec: Provider) -> None:
    """Register ``spec``'s plugin library with ONNX Runtime, once per process."""
    if spec.name in _REGISTERED_PLUGINS:
        return
    try:
        library = importlib.import_module(str(spec.plugin)).get_library_path()
    except ImportError as err:
        raise ProviderUnavailable(f"not installed (pip install {spec.install})") from err
    try:
        ort.register_execution_provider_library(spec.name, library)
    except Exception as err:  # an onnxruntime too old for the plugin, or a broken library
        raise ProviderUnavailable(f"its plugin library {library} did not load: {err}") from err
    _REGISTERED_PLUGINS[spec.name] = library


def plugin_cpu_devices(spec: Provider, devices: Sequence[Any]) -> list[Any]:
    """The CPU device ``spec``'s plugin offers among ONNX Runtime's ``devices``
    (``ort.get_ep_devices()``); ProviderUnavailable names why there is none.

    A plugin lists only the devices its own discovery accepts: the OpenVINO plugin keeps
    Intel devices (PCI vendor id 0x8086), so on an AMD CPU it lists none although OpenVINO
    itself would run there.
    """
    own = [d for d in devices if d.ep_name == spec.name and d.device.type == ort.OrtHardwareDeviceType.CPU]
    if own:
        return own[:1]
    cpus = {f"{d.device.vendor} (vendor id {d.device.vendor_id:#06x})" for d in devices
            if d.device.type == ort.OrtHardwareDeviceType.CPU}
    cpu = ", ".join(sorted(cpus)) or "of unknown vendor"
    intel_only = " (its device discovery accepts Intel CPUs only)" if spec.short == "openvino" else ""
    raise ProviderUnavailable(f"its plugin lists no device for this CPU, {cpu}{intel_only}")


def _plugin_devices(spec: Provider) -> list[Any]:
    """The CPU device of a plugin provider on this machine, registering its library on first use."""
    _register_plugin(spec)
    return plugin_cpu_devices(spec, ort.get_ep_devices())


def provider_problem(spec: Provider) -> str | None:
    """Why ``spec`` cannot run on this machine, as far as can be told without a model, or None."""
    try:
        if spec.plugin and spec.name not in _classic_providers():
            _plugin_devices(spec)
        elif spec.name not in ort.get_available_providers():
            return f"not in this onnxruntime build (install {spec.install})"
    except ProviderUnavailable as err:
        return str(err)
    return None


def precision_problem(spec: Provider, precision: str) -> str | None:
    """Why ``spec`` cannot run ``precision`` on this machine, or None when it can."""
    if precision not in spec.precisions:
        return f"runs fp32 files in {', '.join(spec.precisions)} only, not {precision}"
    if spec.short == "openvino" and precision == "bf16":
        if spec.name in _classic_providers():
            return None  # the classic onnxruntime-openvino build: no device list to ask
        try:
            capabilities = str(_plugin_devices(spec)[0].ep_metadata.get("OPTIMIZATION_CAPABILITIES", ""))
        except ProviderUnavailable as err:
            return str(err)
        if "BF16" not in capabilities.split():
            return "this CPU has no bf16 support (OpenVINO capabilities: " + capabilities + ")"
    return None


def label_agreement(
    labels: Iterable[np.ndarray], reference: Iterable[np.ndarray], tensors: Iterable[np.ndarray]
) -> float:
    """Share of the valid pixels (mask channel set) of ``tensors`` where ``labels`` equal
    ``reference``: how :data:`MIN_RUNTIME_AGREEMENT` is measured."""
    mask = INPUT_CHANNELS.index("mask")
    agree = total = 0
    for label, ref, tensor in zip(labels, reference, tensors, strict=True):
        valid = tensor[mask] > 0
        agree += int(np.count_nonzero(label[valid] == ref[valid]))
        total += int(np.count_nonzero(valid))
    return agree / max(total, 1)


def recorded_agreement(metadata: ModelMetadata, provider_name: str, precision: str) -> float | None:
    """Label agreement with fp32 that ``fmvnet export`` measured for a provider and precision."""
    for entry in metadata.verification.get("runtime", ()):
        if entry.get("provider") == provider_name and entry.get("precision") == precision:
            return float(entry["argmax_agreement"])
    return None


def eligible_precisions(
    spec: Provider,
    requested: str,
    metadata: ModelMetadata,
    capability: Callable[[Provider, str], str | None] = precision_problem,
) -> tuple[list[str], list[str]]:
    """The precisions ``metadata``'s model may run in on ``spec``, in the provider's order of
    preference, and why the others were passed over.

    A file exported in fp16 or int8 runs as exported. For an fp32 file, an explicit precision
    must be one the provider offers; ``auto`` allows fp32 and the reduced precisions listed
    before it (the ones that can be faster) whose recorded agreement with fp32 reaches
    :data:`MIN_RUNTIME_AGREEMENT`.
    ``capability`` says why this machine cannot run a precision (:func:`precision_problem`).
    """
    if requested not in PRECISION_CHOICES:
        raise ValueError(f"precision must be one of {', '.join(PRECISION_CHOICES)}, got {requested!r}")
    if metadata.precision != "fp32":
        if requested not in ("auto", metadata.precision):
            raise ModelError(f"the model file is {metadata.precision} already; precision {requested} applies "
                             "to fp32 files only (use precision: auto)")
        return [metadata.precision], []
    if requested != "auto":
        problem = capability(spec, requested)
        if problem:
            raise ProviderUnavailable(problem)
        return [requested], []
    allowed: list[str] = []
    passed_over: list[str] = []
    for precision in spec.precisions:
        if precision == "fp32":
            allowed.append(precision)
            break
        problem = capability(spec, precision)
        agreement = recorded_agreement(metadata, spec.name, precision)
        if problem is None:
            if agreement is None:
                problem = "not verified on real scans at export (re-export with this provider installed)"
            elif agreement < MIN_RUNTIME_AGREEMENT:
                problem = f"labels agreed with fp32 on {100 * agreement:.2f} % < {100 * MIN_RUNTIME_AGREEMENT:g} %"
            else:
                allowed.append(precision)
                continue
        passed_over.append(f"{precision}: {problem}")
    return allowed, passed_over


@dataclass(frozen=True)
class RuntimeTiming:
    """One provider x precision that ran the model at start-up, and its median warm-up time."""

    provider: str
    precision: str
    median_ms: float
    chosen: bool

    def describe(self) -> str:
        return f"{self.provider} {self.precision} {self.median_ms:.1f} ms" + (" (chosen)" if self.chosen else "")


def fastest(sessions: list[Any], tensor: np.ndarray, rounds: int) -> tuple[int, list[float]]:
    """Index of the fastest of ``sessions`` on ``tensor`` and each one's median ms over ``rounds``
    interleaved rounds (the order reversed every round: this kind of machine drifts)."""
    times: list[list[float]] = [[] for _ in sessions]
    feed = {INPUT_NAME: np.ascontiguousarray(tensor, dtype=np.float32)[None]}
    for round_index in range(rounds):
        order = range(len(sessions)) if round_index % 2 == 0 else reversed(range(len(sessions)))
        for i in order:
            start = time.perf_counter()
            sessions[i].run(list(OUTPUT_NAMES[:2]), feed)
            times[i].append(1000 * (time.perf_counter() - start))
    medians = [statistics.median(t) for t in times]
    return medians.index(min(medians)), medians


def create_session(
    model: str | bytes, spec: Provider, precision: str, threads: int | None = None
) -> ort.InferenceSession:
    """An ONNX Runtime session of ``model`` (a path or the serialised graph) on ``spec``, CPU
    taking whatever it does not run; ``precision`` one of :func:`eligible_precisions`."""
    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    # Idle intra-op threads otherwise spin after every run and take the CPU from the
    # pre- and post-processing that follows.
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    if threads is not None:
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    plugin = bool(spec.plugin) and spec.name not in _classic_providers()
    entry_options = _provider_options(spec, precision, threads, plugin)
    if plugin:
        options.add_provider_for_devices(_plugin_devices(spec), entry_options)
        return ort.InferenceSession(model, sess_options=options)
    if spec.name not in ort.get_available_providers():
        raise ProviderUnavailable(f"not in this onnxruntime build (install {spec.install})")
    entries: list[Any] = [(spec.name, entry_options)]
    if spec is not PROVIDERS[-1]:
        entries.append("CPUExecutionProvider")
    return ort.InferenceSession(model, sess_options=options, providers=entries)


def _classic_providers() -> set[str]:
    """Providers built into this onnxruntime (a plugin's registered name is listed too: not counted)."""
    registered = {d.ep_name for d in ort.get_ep_devices()} | set(_REGISTERED_PLUGINS)
    return {p for p in ort.get_available_providers() if p not in registered or p == "CPUExecutionProvider"}


def _provider_options(spec: Provider, precision: str, threads: int | None, plugin: bool) -> dict[str, str]:
    if spec.short == "openvino":
        config: dict[str, str] = {"PERFORMANCE_HINT": "LATENCY"}
        if precision in _OPENVINO_HINT:  # an fp16 / int8 file keeps OpenVINO's own choice
            config["INFERENCE_PRECISION_HINT"] = _OPENVINO_HINT[precision]
        if threads is not None:
            config["INFERENCE_NUM_THREADS"] = str(threads)
        entry = {"load_config": json.dumps({"CPU": config})}
        if not plugin:  # the plugin takes its device from the device list
            entry["device_type"] = "CPU"
        return entry
    if spec.short == "tensorrt":
        cache = Path(os.environ.get("FMVNET_TRT_CACHE", Path.home() / ".cache" / "fmvnet" / "tensorrt"))
        return {"trt_engine_cache_enable": "True", "trt_engine_cache_path": str(cache),
                "trt_fp16_enable": str(precision == "fp16")}
    return {}


#: Interleaved warm-up runs per candidate when ``auto`` chooses a runtime by measurement.
TIMING_ROUNDS = 4


class InferenceEngine:
    """Runs an exported model on one range-image tensor at a time.

    ``providers`` None (or ``["auto"]``) with ``precision="auto"`` opens the model on every
    provider x precision that runs it here (reduced precisions only where ``fmvnet export``
    measured their labels to agree with fp32, :data:`MIN_RUNTIME_AGREEMENT`), times each on the
    warm-up input and keeps the fastest (``timings``). Named providers or an explicit
    precision keep the first provider, in the order given, that runs the model. What could not
    run is in ``skipped`` and logged.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        providers: list[str] | tuple[str, ...] | None = None,
        threads: int | None = None,
        precision: str = "auto",
    ) -> None:
        self.path = Path(path)
        self.metadata = read_metadata(self.path)
        height, width = int(self.metadata.pipeline["height"]), int(self.metadata.pipeline["width"])
        warmup = np.zeros((len(INPUT_CHANNELS), height, width), dtype=np.float32)
        explicit = providers is not None and [p.lower() for p in providers] != ["auto"]
        measure = not explicit and precision == "auto"
        self.skipped: list[str] = []
        self.passed_over: list[str] = []
        opened: list[tuple[Provider, str, ort.InferenceSession]] = []
        model_failed = False  # a provider ran the model and it failed: the file, not the setup
        for spec in resolve_providers(providers):
            try:
                allowed, passed_over = eligible_precisions(spec, precision, self.metadata)
                for chosen in allowed if measure else allowed[:1]:
                    session = _load(self.path, lambda source: create_session(source, spec, chosen, threads))
                    self._run(session, warmup)
                    opened.append((spec, chosen, session))
            except ModelError as err:  # ProviderUnavailable included
                self.skipped.append(f"{spec.name}: {err}")
                model_failed |= not isinstance(err, ProviderUnavailable)
                continue
            self.passed_over += passed_over
            if not measure:
                break
        if not opened:
            error = ModelError if model_failed else ProviderUnavailable
            raise error(f"{self.path}: no execution provider could run it: " + "; ".join(self.skipped))
        best, medians = fastest([session for _, _, session in opened], warmup, TIMING_ROUNDS if len(opened) > 1 else 1)
        spec, self.precision, self._session = opened[best]
        self.provider = spec.name
        self.timings = [RuntimeTiming(s.name, p, m, i == best) for i, ((s, p, _), m) in enumerate(zip(opened, medians))]
        self.providers = list(self._session.get_providers())
        for reason in self.skipped:
            log.log(logging.WARNING if explicit else logging.INFO, "execution provider skipped: %s", reason)
        log.info("model %s (%s, %s file) on %s in %s%s", self.path.name, self.metadata.architecture,
                 self.metadata.precision, self.provider, self.precision,
                 f" (passed over {'; '.join(self.passed_over)})" if self.passed_over else "")
        if len(self.timings) > 1:
            log.info("runtimes timed at warm-up: %s", "; ".join(t.describe() for t in self.timings))

    @property
    def pipeline_config(self) -> PipelineConfig:
        """The model's pipeline; a model exported before input limits existed gets its dataset's
        range and its training intensity range."""
        config = PipelineConfig.from_dict(self.metadata.pipeline)
        if config.normalization.limits is not None:
            return config
        limits = input_limits(dataset_config(self.metadata.dataset).max_range_m, self.metadata.training_intensity_range)
        return replace(config, normalization=replace(config.normalization, limits=limits))

    def run(self, tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(6, H, W) float32 network input -> (label_image (H, W) uint16, confidence (H, W) float32)."""
        if tensor.ndim != 3 or tensor.shape[0] != len(INPUT_CHANNELS):
            raise ModelError(f"input must be ({len(INPUT_CHANNELS)}, H, W), got shape {tensor.shape}")
        if not self.metadata.dynamic_shape:
            expected = (int(self.metadata.pipeline["height"]), int(self.metadata.pipeline["width"]))
            if tensor.shape[1:] != expected:
                raise ModelError(
                    f"{self.path.name} was exported for {expected[0]}x{expected[1]} images, got "
                    f"{tensor.shape[1]}x{tensor.shape[2]}"
                )
        return self._run(self._session, tensor)

    def _run(self, session: ort.InferenceSession, tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        batch = np.ascontiguousarray(tensor, dtype=np.float32)[None]
        try:
            label, confidence = session.run(list(OUTPUT_NAMES[:2]), {INPUT_NAME: batch})
        except Exception as err:  # onnxruntime's own types: a graph whose shape disagrees with its metadata
            raise ModelError(f"{self.path.name} failed to run a {tensor.shape[1]}x{tensor.shape[2]} input: {err}") from err
        return label[0].astype(np.uint16), confidence[0]
