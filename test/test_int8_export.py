"""The int8 export's quantisation convention (docs/int8.md): s8 activations with zero point 0 and
s8 symmetric per-channel weights on the convolutions -- the form in which OpenVINO's CPU plugin
fuses each GELU and the re-quantisation after it into the int8 convolution before it."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
import torch
from onnx import numpy_helper

from fmvnet_core.config import dataset_config
from fmvnet_core.inference.export import build_metadata, export_model
from fmvnet_core.inference.verification import scan_tensors
from fmvnet_core.models import ArchConfig, FMVNet
from fmvnet_core.projection.pipeline import PipelineConfig

pytestmark = pytest.mark.slow  # an int8 export with calibration: ~10 s on the 2-core machine

NUM_CLASSES = dataset_config("semantickitti").classes.num_classes


@pytest.fixture(scope="module")
def int8_graph(kitti_sequence, tmp_path_factory):
    """A narrow Fast-FMVNet-like network (BN ConvNeXt blocks with GELU, UPer head) exported int8."""
    torch.manual_seed(5)
    config = ArchConfig((1, 1, 1, 1), (32, 32, 32, 32), "bn", head_channels=32, aux_channels=16)
    model = FMVNet(config, NUM_CLASSES, in_channels=6, stem="fmvnet", aux_heads=False).eval()
    pipeline = PipelineConfig.from_dataset("semantickitti", width=256)
    meta = build_metadata("fast_fmvnet", "fmvnet", "semantickitti", pipeline, trained=False,
                          training_data="untrained", precision="int8", dynamic_shape=False)
    ids, tensors = scan_tensors(kitti_sequence, pipeline, "0")
    _, calibration = scan_tensors(kitti_sequence, pipeline, "3-4")
    out = tmp_path_factory.mktemp("int8") / "narrow_int8.onnx"
    check = export_model(model, meta, out, tensors, ids, calibration)
    assert check.passed and check.argmax_agreement >= 0.9
    return onnx.load(str(out))


def _initializers(graph: onnx.ModelProto) -> dict[str, np.ndarray]:
    return {init.name: numpy_helper.to_array(init) for init in graph.graph.initializer}


def test_activations_are_s8_with_zero_point_0(int8_graph):
    inits = _initializers(int8_graph)
    quantize = [n for n in int8_graph.graph.node if n.op_type == "QuantizeLinear"]
    assert quantize  # activations are quantised at run time: one QuantizeLinear per quantised input
    for node in quantize:
        zero_point = inits[node.input[2]]
        assert zero_point.dtype == np.int8 and not zero_point.any(), node.name
        assert inits[node.input[1]].size == 1  # one scale per activation tensor


def test_conv_weights_are_s8_symmetric_per_output_channel(int8_graph):
    inits = _initializers(int8_graph)
    dequantized = {n.output[0]: n for n in int8_graph.graph.node if n.op_type == "DequantizeLinear"}
    convs = [n for n in int8_graph.graph.node if n.op_type == "Conv"]
    assert convs
    for conv in convs:
        x, w = dequantized[conv.input[0]], dequantized[conv.input[1]]
        assert x.input[0] not in inits  # the activation comes from a QuantizeLinear
        weight, scale, zero_point = (inits[name] for name in w.input)
        assert weight.dtype == np.int8 and zero_point.dtype == np.int8 and not zero_point.any()
        assert scale.shape == (weight.shape[0],), conv.name  # per output channel
        assert {a.name: a.i for a in w.attribute}.get("axis", 1) == 0

