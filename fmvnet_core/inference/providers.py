"""The ONNX Runtime execution providers the engine tries (TensorRT, CUDA, OpenVINO, CPU): their
names, the precisions each runs an fp32 file in, the OpenVINO plugin library's registration and
CPU device, why one cannot run here, and a session of a model on one of them."""

from __future__ import annotations

import importlib
import json
import os
import platform
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import onnxruntime as ort

from .metadata import ModelError


class ProviderUnavailable(ModelError):
    """An execution provider is not installed, not in this onnxruntime build, or cannot run here."""


@dataclass(frozen=True)
class Provider:
    """An execution provider as the engine uses it.

    ``precisions`` are those it runs an fp32 file in, in the order ``precision: auto`` tries
    them: reduced precisions before fp32 where they are faster, after it where they are not
    (OpenVINO's fp16 on a CPU is emulated and slower than fp32, so auto never picks it there).
    ``plugin`` is the Python package of a plugin execution-provider library (ONNX Runtime's
    EP-library API: ``register_execution_provider_library`` + ``add_provider_for_devices``),
    ``machines`` the processors (``platform.machine()``) it publishes wheels for, None for any.
    """

    name: str
    short: str
    precisions: tuple[str, ...]
    install: str
    plugin: str | None = None
    machines: tuple[str, ...] | None = None

    @property
    def reduced_precisions(self) -> tuple[str, ...]:
        """The precisions ``auto`` may take over fp32 (those before it: the faster ones)."""
        return self.precisions[: self.precisions.index("fp32")]


PROVIDERS: tuple[Provider, ...] = (
    Provider("TensorrtExecutionProvider", "tensorrt", ("fp16", "fp32"), "onnxruntime-gpu with TensorRT"),
    Provider("CUDAExecutionProvider", "cuda", ("fp32",), "onnxruntime-gpu"),
    Provider("OpenVINOExecutionProvider", "openvino", ("bf16", "fp32", "fp16"), "onnxruntime-ep-openvino",
             plugin="onnxruntime_ep_openvino", machines=("x86_64", "AMD64")),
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
        machine = platform.machine()
        if spec.machines is not None and machine not in spec.machines:  # an ARM robot: no wheel to install
            raise ProviderUnavailable(f"not available on {machine} ({spec.install} is built for "
                                      f"{', '.join(spec.machines)} only)") from err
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


def plugin_devices(spec: Provider) -> list[Any]:
    """The CPU device of a plugin provider on this machine, registering its library on first use."""
    _register_plugin(spec)
    return plugin_cpu_devices(spec, ort.get_ep_devices())


def provider_problem(spec: Provider) -> str | None:
    """Why ``spec`` cannot run on this machine, as far as can be told without a model, or None."""
    try:
        if uses_plugin(spec):
            plugin_devices(spec)
        elif spec.name not in ort.get_available_providers():
            return f"not in this onnxruntime build (install {spec.install})"
    except ProviderUnavailable as err:
        return str(err)
    return None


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
    plugin = uses_plugin(spec)
    entry_options = _provider_options(spec, precision, threads, plugin)
    if plugin:
        options.add_provider_for_devices(plugin_devices(spec), entry_options)
        return ort.InferenceSession(model, sess_options=options)
    if spec.name not in ort.get_available_providers():
        raise ProviderUnavailable(f"not in this onnxruntime build (install {spec.install})")
    entries: list[Any] = [(spec.name, entry_options)]
    if spec is not PROVIDERS[-1]:
        entries.append("CPUExecutionProvider")
    return ort.InferenceSession(model, sess_options=options, providers=entries)


def uses_plugin(spec: Provider) -> bool:
    """Whether ``spec`` runs through its plugin library here: it has one, and this onnxruntime
    has no built-in provider of that name (the classic onnxruntime-openvino build)."""
    return bool(spec.plugin) and spec.name not in classic_providers()


def classic_providers() -> set[str]:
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


def load_session(path: Path, make: Callable[[str], ort.InferenceSession]) -> ort.InferenceSession:
    """``make``'s session of the model file at ``path``; a file that is missing or not ONNX is a
    ModelError, a provider that cannot run (ProviderUnavailable) or a bad setting passes through."""
    if not path.is_file():
        raise ModelError(f"model file not found: {path}")
    try:
        return make(str(path))
    except (ProviderUnavailable, ValueError):  # the provider, or the caller's settings: not the file
        raise
    except Exception as err:  # onnxruntime raises its own exception types (InvalidProtobuf, Fail...)
        raise ModelError(f"{path}: not a loadable ONNX model: {err}") from err
