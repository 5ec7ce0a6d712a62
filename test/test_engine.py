"""InferenceEngine and ModelMetadata: outputs, metadata round trip, provider fallback, bad files.

The engine is checked on a tiny hand-built ONNX graph (a 1x1 convolution with known weights in
the engine's input/output convention) so every label and confidence is known exactly; export
of the real networks is checked in test_export.py.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import re
import time
from types import SimpleNamespace

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

from fmvnet_core.config import dataset_config
from fmvnet_core.inference.engine import InferenceEngine, fastest, read_metadata
from fmvnet_core.inference.metadata import INPUT_NAME, METADATA_KEY, ModelError, ModelMetadata
from fmvnet_core.inference.precision import eligible_precisions, precision_problem
from fmvnet_core.inference.providers import ProviderUnavailable, plugin_cpu_devices, provider, provider_problem, resolve_providers
from fmvnet_core.projection.pipeline import PipelineConfig

HEIGHT, WIDTH = 8, 16


def metadata(**changes) -> ModelMetadata:
    classes = dataset_config("semantickitti").classes
    pipeline = PipelineConfig.from_dataset("semantickitti")
    pipeline = dataclasses.replace(pipeline, height=HEIGHT, width=WIDTH, projection="sp")
    fields = dict(
        architecture="fast_fmvnet",
        stem="fmvnet",
        dataset="semantickitti",
        num_classes=classes.num_classes,
        class_names=classes.names,
        colors=tuple(tuple(int(c) for c in rgb) for rgb in classes.colors),
        raw_ids=classes.raw_ids,
        input_means=pipeline.normalization.means,
        input_stds=pipeline.normalization.stds,
        pipeline=pipeline.to_dict(),
        trained=False,
        training_data="untrained: hand-built test graph",
        precision="fp32",
        dynamic_shape=False,
        fmvnet_version="0.1.0",
    )
    fields.update(changes)
    return ModelMetadata(**fields)


def conv_graph(weight: np.ndarray, bias: np.ndarray, meta: ModelMetadata | None) -> onnx.ModelProto:
    """logits = 1x1 conv(x); label = argmax; confidence = max softmax -- the exported convention."""
    classes = weight.shape[0]
    nodes = [
        helper.make_node("Conv", [INPUT_NAME, "w", "b"], ["logits"]),
        helper.make_node("ArgMax", ["logits"], ["label64"], axis=1, keepdims=0),
        helper.make_node("Cast", ["label64"], ["label"], to=TensorProto.INT32),
        helper.make_node("Softmax", ["logits"], ["softmax"], axis=1),
        helper.make_node("ReduceMax", ["softmax"], ["confidence"], axes=[1], keepdims=0),
    ]
    graph = helper.make_graph(
        nodes,
        "conv",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", 6, "h", "w"])],
        [
            helper.make_tensor_value_info("label", TensorProto.INT32, ["batch", "h", "w"]),
            helper.make_tensor_value_info("confidence", TensorProto.FLOAT, ["batch", "h", "w"]),
            helper.make_tensor_value_info("logits", TensorProto.FLOAT, ["batch", classes, "h", "w"]),
        ],
        initializer=[numpy_helper.from_array(weight, "w"), numpy_helper.from_array(bias, "b")],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    if meta is not None:
        model.metadata_props.add(key=METADATA_KEY, value=meta.to_json())
    onnx.checker.check_model(model)
    return model


def reference(weight: np.ndarray, bias: np.ndarray, tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The graph's labels and confidences computed with numpy: argmax and max softmax of the 1x1 conv."""
    logits = np.einsum("ck,khw->chw", weight[:, :, 0, 0], tensor) + bias[:, None, None]
    softmax = np.exp(logits - logits.max(0)) / np.exp(logits - logits.max(0)).sum(0)
    return logits.argmax(0), softmax.max(0)


@pytest.fixture
def weights() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    classes = dataset_config("semantickitti").classes.num_classes
    return rng.normal(size=(classes, 6, 1, 1)).astype(np.float32), rng.normal(size=classes).astype(np.float32)


@pytest.fixture
def model_path(tmp_path, weights):
    path = tmp_path / "conv.onnx"
    onnx.save(conv_graph(*weights, metadata()), str(path))
    return path


@pytest.mark.parametrize("providers", [["cpu"], None])
def test_run_gives_argmax_labels_and_max_softmax(model_path, weights, providers):
    weight, bias = weights
    engine = InferenceEngine(model_path, providers, threads=1)
    tensor = np.random.default_rng(0).normal(size=(6, HEIGHT, WIDTH)).astype(np.float32)
    label, confidence = engine.run(tensor)
    expected_label, expected_confidence = reference(weight, bias, tensor)
    assert label.dtype == np.uint16 and label.shape == (HEIGHT, WIDTH)
    assert confidence.dtype == np.float32 and confidence.shape == (HEIGHT, WIDTH)
    np.testing.assert_array_equal(label, expected_label)
    np.testing.assert_allclose(confidence, expected_confidence, rtol=1e-5)
    assert engine.metadata == metadata()
    assert engine.precision == "fp32"  # nothing recorded for this graph: auto keeps fp32
    if providers == ["cpu"]:
        assert engine.providers == ["CPUExecutionProvider"]


#: Why the GPU providers are skipped here, as the runtime reports it (CI has no GPU build).
GPU_SKIPS = [f"{spec.name}: {provider_problem(spec)}" for spec in map(provider, ("tensorrt", "cuda"))
             if provider_problem(spec)]


def test_auto_times_openvino_beside_the_cpu_where_its_plugin_lists_a_device(model_path, caplog):
    problem = provider_problem(provider("openvino"))
    if problem:
        pytest.skip(f"OpenVINO cannot run on this machine: {problem}")
    with caplog.at_level(logging.INFO, logger="fmvnet_core.inference.engine"):
        engine = InferenceEngine(model_path)
    # Both run it in fp32 (bf16 was not verified for this graph); auto keeps the faster, which
    # depends on the machine, so the rule is checked, not a winner.
    timed = {(t.provider, t.precision): t for t in engine.timings}
    assert set(timed) == {("OpenVINOExecutionProvider", "fp32"), ("CPUExecutionProvider", "fp32")}
    assert timed[(engine.provider, engine.precision)].median_ms == min(t.median_ms for t in engine.timings)
    assert engine.providers[0] == engine.provider
    assert engine.skipped == GPU_SKIPS
    assert engine.passed_over == ["bf16: not verified on real scans at export (re-export with this provider installed)"]
    messages = [r.getMessage() for r in caplog.records]
    assert any(f"on {engine.provider} in fp32" in m for m in messages)
    assert any("runtimes timed at warm-up" in m for m in messages)
    assert sum("execution provider skipped" in m for m in messages) == len(GPU_SKIPS)


def test_auto_falls_back_to_the_cpu_naming_why_openvino_cannot_run(model_path):
    problem = provider_problem(provider("openvino"))
    if problem is None:
        pytest.skip("OpenVINO runs on this machine: nothing to fall back from")
    # Twice in one process: the plugin library is registered once, and the second engine gives
    # the same reason (it used to say the library was registered already).
    for _ in range(2):
        engine = InferenceEngine(model_path)
        assert engine.provider == "CPUExecutionProvider"
        assert engine.skipped == [*GPU_SKIPS, f"OpenVINOExecutionProvider: {problem}"]
    assert "already registered" not in problem


def _device(ep_name: str, vendor: str, vendor_id: int, kind=ort.OrtHardwareDeviceType.CPU):
    return SimpleNamespace(ep_name=ep_name, device=SimpleNamespace(type=kind, vendor=vendor, vendor_id=vendor_id))


@pytest.mark.parametrize(("machine", "says"), [
    ("x86_64", "not installed (pip install fmvnet-no-such-plugin)"),
    ("aarch64", "not available on aarch64 (fmvnet-no-such-plugin is built for x86_64, AMD64 only)"),
])
def test_a_missing_plugin_says_whether_it_can_be_installed_on_this_machine(monkeypatch, machine, says):
    # The OpenVINO plugin publishes x86-64 wheels only: on an ARM robot "pip install" is no remedy.
    spec = dataclasses.replace(provider("openvino"), name="FmvnetNoSuchExecutionProvider",
                               install="fmvnet-no-such-plugin", plugin="fmvnet_no_such_plugin")
    monkeypatch.setattr("platform.machine", lambda: machine)
    assert provider_problem(spec) == says


def test_plugin_device_choice_follows_the_device_list():
    # The device lists ONNX Runtime gives with the OpenVINO plugin registered, as data: on an
    # Intel CPU the plugin adds its own CPU device; on an AMD CPU only ONNX Runtime's own is listed.
    openvino = provider("openvino")
    intel_cpu = _device("CPUExecutionProvider", "Intel", 0x8086)
    intel_ov = _device("OpenVINOExecutionProvider", "Intel", 0x8086)
    intel_gpu = _device("OpenVINOExecutionProvider", "Intel", 0x8086, ort.OrtHardwareDeviceType.GPU)
    assert plugin_cpu_devices(openvino, [intel_cpu, intel_gpu, intel_ov]) == [intel_ov]
    amd_cpu = _device("CPUExecutionProvider", "AMD", 0x1022)
    with pytest.raises(ProviderUnavailable, match=re.escape(
            "its plugin lists no device for this CPU, AMD (vendor id 0x1022) (its device discovery accepts "
            "Intel CPUs only)")):
        plugin_cpu_devices(openvino, [amd_cpu])
    with pytest.raises(ProviderUnavailable, match="lists no device for this CPU, Intel"):
        plugin_cpu_devices(openvino, [intel_cpu, intel_gpu])  # a GPU device is not a CPU one


def test_auto_keeps_the_fastest_runtime_timed_at_warm_up(model_path):
    engine = InferenceEngine(model_path)
    runnable = [(t.provider, t.precision) for t in engine.timings]
    assert len(set(runnable)) == len(runnable) and ("CPUExecutionProvider", "fp32") in runnable
    [chosen] = [t for t in engine.timings if t.chosen]
    assert (chosen.provider, chosen.precision) == (engine.provider, engine.precision)
    assert chosen.median_ms == min(t.median_ms for t in engine.timings) > 0
    # Named providers keep the first that runs, timed once for the record.
    named = InferenceEngine(model_path, providers=["cpu"])
    assert [(t.provider, t.precision, t.chosen) for t in named.timings] == [("CPUExecutionProvider", "fp32", True)]


class _Paced:
    """A session stand-in that takes a known time per run: the choice rule, not a runtime."""

    def __init__(self, seconds: float) -> None:
        self.seconds, self.calls = seconds, 0

    def run(self, names, feed):
        self.calls += 1
        time.sleep(self.seconds)


def test_the_fastest_session_wins_over_interleaved_rounds():
    sessions = [_Paced(0.012), _Paced(0.002), _Paced(0.006)]
    best, medians = fastest(sessions, np.zeros((6, 2, 2), np.float32), rounds=3)
    assert best == 1 and medians[1] < medians[2] < medians[0]
    assert [s.calls for s in sessions] == [3, 3, 3]


def test_auto_precision_follows_the_agreement_recorded_at_export():
    openvino = provider("openvino")
    def recorded(agreement: float) -> ModelMetadata:
        return metadata(verification={"runtime": [
            {"provider": openvino.name, "precision": "bf16", "argmax_agreement": agreement, "passed": True}]})
    def capable(spec, precision):  # a CPU with bf16, as data: the rule, whatever this machine has
        return None
    # auto allows fp32 and the faster precisions verified at export; the engine times them.
    assert eligible_precisions(openvino, "auto", recorded(0.995), capable) == (["bf16", "fp32"], [])
    assert eligible_precisions(openvino, "auto", recorded(0.98), capable) == (
        ["fp32"], ["bf16: labels agreed with fp32 on 98.00 % < 99 %"])
    def no_bf16(spec, precision):
        return "this CPU has no bf16 support" if precision == "bf16" else None
    assert eligible_precisions(openvino, "auto", recorded(0.995), no_bf16) == (
        ["fp32"], ["bf16: this CPU has no bf16 support"])
    here = eligible_precisions(openvino, "auto", recorded(0.995))  # what this machine reports
    assert here == ((["bf16", "fp32"], []) if precision_problem(openvino, "bf16") is None
                    else (["fp32"], [f"bf16: {precision_problem(openvino, 'bf16')}"]))
    assert eligible_precisions(provider("cpu"), "auto", recorded(0.995)) == (["fp32"], [])
    assert eligible_precisions(openvino, "fp16", recorded(0.5)) == (["fp16"], [])  # explicit: the user's choice
    assert eligible_precisions(openvino, "auto", metadata(precision="int8")) == (["int8"], [])
    with pytest.raises(ModelError, match="the model file is int8 already; precision bf16 applies to fp32 files"):
        eligible_precisions(openvino, "bf16", metadata(precision="int8"))
    with pytest.raises(ValueError, match="precision must be one of auto, fp32, bf16, fp16, got 'fp8'"):
        eligible_precisions(openvino, "fp8", metadata())


def test_a_precision_no_provider_offers_is_refused_naming_each(model_path):
    with pytest.raises(ModelError, match="no execution provider could run it: CPUExecutionProvider: runs fp32 "
                                         "files in fp32 only, not bf16"):
        InferenceEngine(model_path, providers=["cpu"], precision="bf16")


def test_an_unknown_provider_name_is_an_error(model_path):
    with pytest.raises(ValueError, match=r"unknown execution provider 'FooExecutionProvider'; known: tensorrt"):
        InferenceEngine(model_path, providers=["FooExecutionProvider"])


def test_pipeline_config_comes_from_the_metadata(model_path):
    config = InferenceEngine(model_path).pipeline_config
    expected = dataclasses.replace(PipelineConfig.from_dataset("semantickitti"), height=HEIGHT, width=WIDTH,
                                   projection="sp")
    assert config == expected


def test_a_fixed_size_model_refuses_other_sizes(model_path):
    engine = InferenceEngine(model_path)
    with pytest.raises(ModelError, match=r"exported for 8x16 images, got 8x32"):
        engine.run(np.zeros((6, HEIGHT, 32), np.float32))
    with pytest.raises(ModelError, match=r"input must be \(6, H, W\), got shape \(5, 8, 16\)"):
        engine.run(np.zeros((5, HEIGHT, WIDTH), np.float32))


def test_a_dynamic_model_runs_any_size(tmp_path, weights):
    path = tmp_path / "dynamic.onnx"
    onnx.save(conv_graph(*weights, metadata(dynamic_shape=True)), str(path))
    tensor = np.random.default_rng(1).normal(size=(6, 4, 40)).astype(np.float32)  # not 8x16
    label, confidence = InferenceEngine(path).run(tensor)
    expected_label, expected_confidence = reference(*weights, tensor)
    assert label.shape == confidence.shape == (4, 40)
    np.testing.assert_array_equal(label, expected_label)
    np.testing.assert_allclose(confidence, expected_confidence, rtol=1e-5)


def test_metadata_round_trip_through_json_and_the_file(model_path):
    meta = metadata(checkpoint={"epoch": 3, "step": 120}, verification={"max_abs_dlogit": 1e-7})
    assert ModelMetadata.from_json(meta.to_json()) == meta
    assert read_metadata(model_path) == metadata()
    np.testing.assert_array_equal(meta.colors_array, dataset_config("semantickitti").classes.colors)


def test_bad_metadata_is_refused_naming_the_problem():
    data = json.loads(metadata().to_json())
    with pytest.raises(ModelError, match="lacks: raw_ids"):
        ModelMetadata.from_json(json.dumps({k: v for k, v in data.items() if k != "raw_ids"}))
    with pytest.raises(ModelError, match="unknown keys: palette"):
        ModelMetadata.from_json(json.dumps({**data, "palette": []}))
    with pytest.raises(ModelError, match="format 7 is not supported"):
        ModelMetadata.from_json(json.dumps({**data, "format_version": 7}))
    with pytest.raises(ModelError, match="class_names has 2 entries, expected 20"):
        ModelMetadata.from_json(json.dumps({**data, "class_names": ["a", "b"]}))
    with pytest.raises(ModelError, match="input_means/input_stds differ from the pipeline's normalization"):
        ModelMetadata.from_json(json.dumps({**data, "input_means": [0.0] * 5}))
    with pytest.raises(ModelError, match="not valid JSON"):
        ModelMetadata.from_json("{")


def test_unavailable_provider_falls_back_to_cpu_with_a_log_line(model_path, caplog):
    with caplog.at_level(logging.WARNING, logger="fmvnet_core.inference.engine"):
        engine = InferenceEngine(model_path, providers=["TensorrtExecutionProvider", "cuda"])
    assert engine.providers == ["CPUExecutionProvider"]
    messages = [r.getMessage() for r in caplog.records]
    assert "execution provider skipped: TensorrtExecutionProvider: not in this onnxruntime build (install " \
           "onnxruntime-gpu with TensorRT)" in messages
    assert "execution provider skipped: CUDAExecutionProvider: not in this onnxruntime build (install " \
           "onnxruntime-gpu)" in messages


def test_default_preference_takes_what_is_available_quietly(caplog):
    with caplog.at_level(logging.WARNING, logger="fmvnet_core.inference.engine"):
        chosen = resolve_providers(None)
    assert [p.short for p in chosen] == ["tensorrt", "cuda", "openvino", "cpu"]
    assert [p.name for p in resolve_providers(["CUDA", "cuda"])] == ["CUDAExecutionProvider", "CPUExecutionProvider"]
    assert not caplog.records


def test_missing_corrupt_and_metadata_less_files_say_which(tmp_path, weights):
    with pytest.raises(ModelError, match="model file not found: .*absent.onnx"):
        InferenceEngine(tmp_path / "absent.onnx")
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(b"this is not a protobuf\x00\xff" * 10)
    with pytest.raises(ModelError, match="corrupt.onnx: not a loadable ONNX model"):
        InferenceEngine(corrupt)
    bare = tmp_path / "bare.onnx"
    onnx.save(conv_graph(*weights, None), str(bare))
    with pytest.raises(ModelError, match="bare.onnx: ONNX model lacks fmvnet metadata"):
        InferenceEngine(bare)


def test_a_graph_whose_size_disagrees_with_its_metadata_is_a_model_error(tmp_path, weights):
    meta = metadata()
    graph = conv_graph(*weights, metadata(pipeline={**meta.pipeline, "height": 2 * HEIGHT}))
    for dim, size in zip(graph.graph.input[0].type.tensor_type.shape.dim, (1, 6, HEIGHT, WIDTH)):
        dim.dim_value = size  # the graph takes 8x16; its metadata says 16x16
    path = tmp_path / "mislabelled.onnx"
    onnx.save(graph, str(path))
    with pytest.raises(ModelError, match=r"mislabelled.onnx failed to run a 16x16 input") as error:
        InferenceEngine(path, providers=["cpu"])
    assert not isinstance(error.value, ProviderUnavailable)  # the file is wrong, not the providers
