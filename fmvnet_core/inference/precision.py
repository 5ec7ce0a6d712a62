"""Which precisions a model may run in on a provider: an fp16 / int8 file as exported; an fp32
file in an explicit precision the provider offers, or under ``auto`` in fp32 and the reduced
precisions whose labels ``fmvnet export`` measured to agree with fp32 (:data:`MIN_RUNTIME_AGREEMENT`)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Literal, get_args

import numpy as np

from fmvnet_core.projection.range_image import INPUT_CHANNELS

from .metadata import ModelError, ModelMetadata
from .providers import Provider, ProviderUnavailable, plugin_devices, uses_plugin

#: Precisions a provider can run an fp32 model file in (``precision`` of the node and commands).
RuntimePrecision = Literal["fp32", "bf16", "fp16"]
RUNTIME_PRECISIONS: tuple[str, ...] = get_args(RuntimePrecision)
#: What the node's ``precision`` parameter may say: a runtime precision, or auto (time them).
Precision = Literal["auto", RuntimePrecision]
PRECISION_CHOICES: tuple[str, ...] = get_args(Precision)
#: ``precision: auto`` takes a reduced precision only where its labels agreed with fp32 on at
#: least this share of the valid pixels of real scans (recorded by ``fmvnet export``).
MIN_RUNTIME_AGREEMENT = 0.99


def precision_problem(spec: Provider, precision: str) -> str | None:
    """Why ``spec`` cannot run ``precision`` on this machine, or None when it can."""
    if precision not in spec.precisions:
        return f"runs fp32 files in {', '.join(spec.precisions)} only, not {precision}"
    if spec.short == "openvino" and precision == "bf16":
        if not uses_plugin(spec):
            return None  # the classic onnxruntime-openvino build: no device list to ask
        try:
            capabilities = str(plugin_devices(spec)[0].ep_metadata.get("OPTIMIZATION_CAPABILITIES", ""))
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
    for precision in spec.reduced_precisions:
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
    return [*allowed, "fp32"], passed_over
