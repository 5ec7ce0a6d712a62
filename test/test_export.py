"""``fmvnet export``: checkpoint -> ONNX with metadata, verified against torch on real scans.

Models are randomly initialised (no trained model is needed to check that the ONNX graph
computes what torch computes); they are exported at narrow widths (64x512, 64x256) for speed.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import onnx
import pytest
import torch

from fmvnet_core.config import dataset_config
from fmvnet_core.inference.engine import InferenceEngine, read_metadata
from fmvnet_core.inference.export import ExportError, build_metadata, export_model, load_checkpoint
from fmvnet_core.inference.metadata import INPUT_NAME, ModelError
from fmvnet_core.inference.precision import MIN_RUNTIME_AGREEMENT, precision_problem
from fmvnet_core.inference.providers import create_session, provider
from fmvnet_core.inference.verification import THRESHOLDS, scan_tensors
from fmvnet_core.models import ArchConfig, FMVNet, create_model
from fmvnet_core.projection.pipeline import PipelineConfig
from fmvnet_ros.cli import main as fmvnet

NUM_CLASSES = dataset_config("semantickitti").classes.num_classes


def pipeline_at(width: int) -> PipelineConfig:
    return PipelineConfig.from_dataset("semantickitti", width=width)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A checkpoint in the trainer's format (aux heads included), random weights."""
    torch.manual_seed(1)
    model = create_model("fast_fmvnet", NUM_CLASSES)
    path = tmp_path_factory.mktemp("ckpt") / "fast.pt"
    torch.save(
        {
            "model": model.state_dict(),
            "arch": "fast_fmvnet",
            "num_classes": NUM_CLASSES,
            "dataset": "semantickitti",
            "pipeline": pipeline_at(512).to_dict(),
            "epoch": 2,
            "step": 40,
            "training_data": "test checkpoint: random weights",
            "optimizer": {"state": {}},
        },
        path,
    )
    return path


def _onnx_vs_torch(path, model, sequence, scans: str) -> tuple[float, float]:
    """max |dlogit| and argmax agreement of the ONNX file's logits vs torch on real scans."""
    import onnxruntime as ort

    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    _, tensors = scan_tensors(sequence, InferenceEngine(path).pipeline_config, scans)
    max_d, agree, total = 0.0, 0, 0
    for tensor in tensors:
        label, logits = session.run(["label", "logits"], {INPUT_NAME: tensor[None]})
        with torch.no_grad():
            ref = model(torch.from_numpy(tensor)[None])[0].numpy()
        max_d = max(max_d, float(np.abs(logits[0] - ref).max()))
        agree += int((label[0] == ref.argmax(0)).sum())
        total += label[0].size
    return max_d, agree / total


@pytest.fixture(scope="module")
def exported(checkpoint, kitti_sequence):
    out = checkpoint.parent / "fast.onnx"
    assert fmvnet(["export", str(checkpoint), str(out), "--verify-scans", str(kitti_sequence)]) == 0
    return out


@pytest.mark.slow
def test_checkpoint_export_carries_everything_the_node_needs(exported, checkpoint, kitti_sequence):
    meta = read_metadata(exported)
    classes = dataset_config("semantickitti").classes
    assert (meta.architecture, meta.stem, meta.dataset) == ("fast_fmvnet", "fmvnet", "semantickitti")
    assert meta.precision == "fp32" and not meta.dynamic_shape
    assert meta.class_names == classes.names and meta.raw_ids == classes.raw_ids
    np.testing.assert_array_equal(meta.colors_array, classes.colors)
    assert PipelineConfig.from_dict(meta.pipeline) == pipeline_at(512)
    assert meta.trained and meta.training_data == "test checkpoint: random weights"
    assert (meta.checkpoint["epoch"], meta.checkpoint["step"], meta.checkpoint["source"]) == (2, 40, "fast.pt")
    # The recorded verification is what ONNX Runtime vs torch give on those scans, recomputed here.
    check = meta.verification
    assert check["scans"] == ["000000", "000001", "000002"] and check["passed"]
    max_d, agreement = _onnx_vs_torch(exported, load_checkpoint(checkpoint)[0], kitti_sequence, "0-2")
    assert max_d <= 1e-3 and agreement >= 0.999  # fp32's documented bounds
    assert check["max_abs_dlogit"] == pytest.approx(max_d, rel=0.1, abs=1e-6)
    assert check["argmax_agreement"] == pytest.approx(agreement, abs=1e-4)
    graph = onnx.load(str(exported))
    assert max(o.version for o in graph.opset_import if o.domain in ("", "ai.onnx")) >= 17
    assert not [i.name for i in graph.graph.initializer if "aux_heads" in i.name]  # training-only heads dropped
    [image] = graph.graph.input  # a fixed-size model: one scan, every dimension static
    assert [d.dim_value for d in image.type.tensor_type.shape.dim] == [1, 6, 64, 512]


@pytest.mark.slow
def test_runtime_bf16_is_verified_on_the_real_scans_and_auto_follows_it(exported, checkpoint, kitti_sequence):
    openvino = provider("openvino")
    if problem := precision_problem(openvino, "bf16"):
        pytest.skip(f"OpenVINO bf16 cannot run on this machine: {problem}")
    [entry] = [r for r in read_metadata(exported).verification["runtime"] if r["provider"] == openvino.name]
    assert entry["precision"] == "bf16"
    # Recompute: OpenVINO bf16 labels against torch fp32 argmax on the valid pixels of scans 0-2.
    model = load_checkpoint(checkpoint)[0]
    session = create_session(str(exported), openvino, "bf16")
    _, tensors = scan_tensors(kitti_sequence, pipeline_at(512), "0-2")
    agree = total = 0
    for tensor in tensors:
        label = session.run(["label"], {INPUT_NAME: tensor[None]})[0][0]
        with torch.no_grad():
            expected = model(torch.from_numpy(tensor)[None])[0].argmax(0).numpy()
        valid = tensor[5] > 0
        agree += int((label[valid] == expected[valid]).sum())
        total += int(valid.sum())
    assert entry["argmax_agreement"] == pytest.approx(agree / total, abs=1e-6)
    assert entry["passed"] == (agree / total >= MIN_RUNTIME_AGREEMENT)
    # auto times OpenVINO bf16 only where the export verified it, and keeps the fastest runtime.
    engine = InferenceEngine(exported)
    assert ((openvino.name, "bf16") in {(t.provider, t.precision) for t in engine.timings}) == entry["passed"]
    [chosen] = [t for t in engine.timings if t.chosen]
    assert (chosen.provider, chosen.precision) == (engine.provider, engine.precision)
    assert chosen.median_ms == min(t.median_ms for t in engine.timings)


@pytest.mark.slow
def test_engine_matches_torch_on_other_real_scans(exported, checkpoint, kitti_sequence):
    model, _ = load_checkpoint(checkpoint)
    engine = InferenceEngine(exported, threads=2, precision="fp32")  # torch's precision, torch's bounds
    _, tensors = scan_tensors(kitti_sequence, engine.pipeline_config, "3-4")
    for tensor in tensors:
        label, confidence = engine.run(tensor)
        with torch.no_grad():
            logits = model(torch.from_numpy(tensor)[None])[0]
        assert (label == logits.argmax(0).numpy()).mean() >= 0.999
        np.testing.assert_allclose(confidence, torch.softmax(logits, 0).max(0).values.numpy(), atol=1e-5)


@pytest.mark.slow
def test_dynamic_export_runs_any_width(tmp_path, kitti_sequence):
    torch.manual_seed(2)
    model = create_model("fast_fmvnet", NUM_CLASSES, aux_heads=False).eval()
    pipeline = pipeline_at(256)
    meta = build_metadata("fast_fmvnet", "fmvnet", "semantickitti", pipeline, trained=False,
                          training_data="untrained", precision="fp32", dynamic_shape=True)
    ids, tensors = scan_tensors(kitti_sequence, pipeline, "0")
    out = tmp_path / "dynamic.onnx"
    assert export_model(model, meta, out, tensors, ids).passed
    engine = InferenceEngine(out, precision="fp32")
    _, wide = scan_tensors(kitti_sequence, pipeline_at(512), "1")
    label, _ = engine.run(wide[0])
    with torch.no_grad():
        expected = model(torch.from_numpy(wide[0])[None])[0].argmax(0).numpy()
    assert label.shape == (64, 512) and (label == expected).mean() >= 0.999


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["fp16", "int8"])
def test_reduced_precision_exports_verify_and_report(precision, tmp_path, kitti_sequence, capsys):
    out = tmp_path / f"fast_{precision}.onnx"
    argv = ["export", "--random-init", "fast_fmvnet", str(out), "--width", "256", "--precision", precision,
            "--verify-scans", str(kitti_sequence), "--verify-range", "0-1"]
    if precision == "int8":
        argv += ["--calib-scans", str(kitti_sequence), "--calib-range", "3-5"]
    assert fmvnet(argv) == 0
    printed = capsys.readouterr().out
    assert f"verification {precision}: 2 scans" in printed and "UNTRAINED random init" in printed
    meta = read_metadata(out)
    assert meta.precision == precision and not meta.trained and meta.training_data.startswith("untrained")
    check = meta.verification
    assert (check["precision"], check["scans"], check["passed"]) == (precision, ["000000", "000001"], True)
    assert f"argmax agreement {100 * check['argmax_agreement']:.3f} % -> pass" in printed
    graph = onnx.load(str(out))
    ops = {node.op_type for node in graph.graph.node}
    if precision == "int8":
        assert {"QuantizeLinear", "DequantizeLinear"} <= ops
    else:
        assert any(i.data_type == onnx.TensorProto.FLOAT16 for i in graph.graph.initializer)
    assert graph.graph.input[0].type.tensor_type.elem_type == onnx.TensorProto.FLOAT  # io stays fp32
    # The torch original: --random-init's weights, from the seed recorded in the metadata. The
    # recorded verification is what its scans give, recomputed here; on a scan the export did not
    # verify on, the reduced model still agrees with torch.
    torch.manual_seed(meta.checkpoint["seed"])
    model = create_model("fast_fmvnet", NUM_CLASSES, aux_heads=False).eval()
    max_d, agreement = _onnx_vs_torch(out, model, kitti_sequence, "0-1")
    assert check["max_abs_dlogit"] == pytest.approx(max_d, rel=0.1, abs=1e-6)
    assert check["argmax_agreement"] == pytest.approx(agreement, abs=1e-3)
    engine = InferenceEngine(out)
    _, tensors = scan_tensors(kitti_sequence, engine.pipeline_config, "2")
    label, confidence = engine.run(tensors[0])
    with torch.no_grad():
        logits = model(torch.from_numpy(tensors[0])[None])[0]
    assert label.shape == (64, 256) and confidence.dtype == np.float32
    assert (label == logits.argmax(0).numpy()).mean() >= THRESHOLDS[precision].min_agreement


@pytest.mark.slow
def test_layernorm_variant_and_grouped_stem_export_exactly(tmp_path, kitti_sequence):
    """FMVNet's channels-last path (permutes, LayerNorm, Linear) and an MM stem, on a narrow config
    of the same network (the 59 M-parameter FMVNet itself is too slow for CI)."""
    torch.manual_seed(3)
    config = ArchConfig((1, 1, 1, 1), (24, 48, 48, 48), "ln", head_channels=32, aux_channels=16)
    model = FMVNet(config, NUM_CLASSES, in_channels=6, stem="mm_c", aux_heads=False).eval()
    pipeline = pipeline_at(256)
    meta = build_metadata("fmvnet", "mm_c", "semantickitti", pipeline, trained=False,
                          training_data="untrained", precision="fp32", dynamic_shape=False)
    ids, tensors = scan_tensors(kitti_sequence, pipeline, "0")
    check = export_model(model, meta, tmp_path / "ln.onnx", tensors, ids)
    assert check.passed and check.max_abs_dlogit <= 1e-4 and check.argmax_agreement >= 0.999


@pytest.mark.slow
def test_failed_verification_leaves_no_file(tmp_path, kitti_sequence, monkeypatch):
    monkeypatch.setitem(THRESHOLDS, "fp32", dataclasses.replace(THRESHOLDS["fp32"], min_agreement=1.01))
    model = create_model("fast_fmvnet", NUM_CLASSES, aux_heads=False)
    pipeline = pipeline_at(256)
    meta = build_metadata("fast_fmvnet", "fmvnet", "semantickitti", pipeline, trained=False,
                          training_data="untrained", precision="fp32", dynamic_shape=False)
    ids, tensors = scan_tensors(kitti_sequence, pipeline, "0")
    out = tmp_path / "bad.onnx"
    with pytest.raises(ExportError, match=r"disagrees with torch: fp32: 1 scans \(000000\).*FAIL"):
        export_model(model, meta, out, tensors, ids)
    assert list(tmp_path.iterdir()) == []


def test_bad_checkpoints_are_refused_naming_the_problem(tmp_path):
    with pytest.raises(ModelError, match="checkpoint not found"):
        load_checkpoint(tmp_path / "absent.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ModelError, match="junk.pt: not a torch checkpoint"):
        load_checkpoint(junk)
    partial = tmp_path / "partial.pt"
    torch.save({"model": {}, "arch": "fast_fmvnet"}, partial)
    with pytest.raises(ModelError, match="checkpoint lacks num_classes, dataset"):
        load_checkpoint(partial)
