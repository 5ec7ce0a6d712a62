"""FMVNet variants and stems: output shapes, parameter counts and MACs vs the paper, PPM pooling."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from fmvnet_core.models import STEMS, create_model, model_names
from fmvnet_core.models.complexity import PAPER_FIGURES, count_macs, parameter_count
from fmvnet_core.models.layers import adaptive_avg_pool2d
from fmvnet_core.models.stems import build_stem

NUM_CLASSES = 20


@pytest.mark.parametrize(
    "name",
    ["fast_fmvnet", pytest.param("fmvnet_bn", marks=pytest.mark.slow), pytest.param("fmvnet", marks=pytest.mark.slow)],
)
def test_every_variant_gives_logits_at_input_resolution(name):
    torch.manual_seed(0)
    model = create_model(name, NUM_CLASSES)
    x = torch.randn(2, 6, 16, 64)
    model.train()
    logits, aux = model(x)
    assert logits.shape == (2, NUM_CLASSES, 16, 64)
    assert [a.shape for a in aux] == [(2, NUM_CLASSES, 16, 64)] * 2  # stages 3 and 4
    model.eval()
    with torch.no_grad():
        out = model(x)
    assert isinstance(out, torch.Tensor) and out.shape == (2, NUM_CLASSES, 16, 64)
    assert torch.isfinite(out).all()


@pytest.mark.parametrize("stem", STEMS)
def test_every_stem_runs_in_fast_fmvnet(stem):
    torch.manual_seed(0)
    model = create_model("fast_fmvnet", NUM_CLASSES, stem=stem).eval()
    with torch.no_grad():
        assert model(torch.randn(1, 6, 16, 64)).shape == (1, NUM_CLASSES, 16, 64)


@pytest.mark.parametrize("stem", STEMS)
@pytest.mark.parametrize("norm", ["ln", "bn"])
def test_stems_keep_the_resolution_and_give_the_stage1_width(stem, norm):
    out = build_stem(stem, 6, 96, norm)(torch.randn(2, 6, 8, 32))
    assert out.shape == (2, 96, 8, 32)


def test_sizes_not_divisible_by_eight_still_come_back_at_input_resolution():
    model = create_model("fast_fmvnet", NUM_CLASSES).eval()
    with torch.no_grad():
        assert model(torch.randn(1, 6, 20, 52)).shape == (1, NUM_CLASSES, 20, 52)


@pytest.mark.slow  # torch's CPU backward of the 7x7 depthwise convolutions takes seconds here
def test_aux_heads_train_and_can_be_left_out():
    torch.manual_seed(0)
    model = create_model("fast_fmvnet", NUM_CLASSES).train()
    logits, aux = model(torch.randn(2, 6, 8, 32))
    (logits.mean() + sum(a.mean() for a in aux)).backward()
    assert all(p.grad is not None for p in model.aux_heads.parameters())
    assert model.backbone.downsamples[0][0].weight.grad is not None
    plain = create_model("fast_fmvnet", NUM_CLASSES, aux_heads=False).train()
    assert plain(torch.randn(2, 6, 8, 32))[1] == []
    # parameter_count (the inference graph) is the model without its aux heads
    aux = sum(p.numel() for p in model.aux_heads.parameters())
    assert aux > 0 and parameter_count("fast_fmvnet", NUM_CLASSES) == sum(p.numel() for p in model.parameters()) - aux


# The paper gives FMVNet-BN as 59.3 M, FMVNet's 59.25 M to one decimal: BN and LN have the
# same affine parameters, so the two counts are equal (checked below), not compared with 59.3.
STEM_FIGURES = [key for key in PAPER_FIGURES if key[0] != "fmvnet_bn"]


@pytest.mark.parametrize(("name", "stem"), STEM_FIGURES)
def test_parameter_counts_within_10k_of_the_paper(name, stem):
    """Within 0.01 M of the paper's figure: finer than the 0.01-0.09 M by which the stems differ."""
    paper_m = PAPER_FIGURES[(name, stem)][0]
    assert parameter_count(name, NUM_CLASSES, stem) == pytest.approx(paper_m * 1e6, abs=0.01e6)


def test_fmvnet_bn_has_fmvnets_parameter_count():
    assert parameter_count("fmvnet_bn", NUM_CLASSES) == parameter_count("fmvnet", NUM_CLASSES)


def test_fast_fmvnet_macs_match_the_papers_flops():
    """Table III: 190.60 G at 6x64x2048 -- the paper's "FLOPs" are MACs, not 2 x MACs."""
    macs = count_macs("fast_fmvnet", NUM_CLASSES, (6, 64, 2048))
    assert macs / 1e9 == pytest.approx(190.60, rel=0.02)


@pytest.mark.parametrize(("height", "width"), [(8, 256), (2, 8), (7, 13), (1, 5), (4, 64), (16, 512)])
def test_matrix_adaptive_pooling_equals_torch(height, width):
    x = torch.randn(2, 3, height, width, dtype=torch.float64)
    for scale in (1, 2, 3, 6):
        expected = F.adaptive_avg_pool2d(x, scale)
        assert torch.allclose(adaptive_avg_pool2d(x, scale), expected, atol=1e-12, rtol=0)


def test_unknown_names_are_refused_with_the_known_ones():
    with pytest.raises(ValueError, match="unknown model 'fmvnet_xl'.*fast_fmvnet"):
        create_model("fmvnet_xl", NUM_CLASSES)
    with pytest.raises(ValueError, match="unknown stem 'resnet'.*mm_c"):
        create_model("fast_fmvnet", NUM_CLASSES, stem="resnet")
    names = model_names()  # the paper's three, the CPU-sized family (issue 18), its profile-guided rungs (issue 24)
    assert names[:3] == ["fmvnet", "fmvnet_bn", "fast_fmvnet"]
    assert names[3:] == CPU_FAMILY + PROFILED_RUNGS


CPU_FAMILY = ["cpu_fmvnet_u32", "cpu_fmvnet_u40", "cpu_fmvnet_p24", "cpu_fmvnet_p32"]
PROFILED_RUNGS = ["cpu_fmvnet_r16", "cpu_fmvnet_r20", "cpu_fmvnet_r24"]


@pytest.mark.parametrize("name", PROFILED_RUNGS)
def test_the_profiled_rungs_use_relu_and_1x1_head_convolutions_within_their_budget(name):
    # Issue 24 item 3: no erf GELU (ONNX Runtime fuses a ReLU into its convolution), no 3x3 FPN
    # convolution at full resolution, and 1-2.5 G MACs at 64x512, growing with the rung's width.
    macs = count_macs(name, NUM_CLASSES, (6, 64, 512))
    assert 1.0e9 < macs < 2.5e9
    model = create_model(name, NUM_CLASSES).eval()
    kinds = {type(m) for m in model.modules()}
    assert torch.nn.ReLU in kinds and torch.nn.GELU not in kinds
    assert all(conv[0].kernel_size == (1, 1) for conv in model.decode_head.fpn_convs)
    assert model.backbone.downsamples[0][0].kernel_size == (1, 1)  # FMVNet-Stem, full resolution
    with torch.no_grad():
        assert model(torch.zeros(1, 6, 64, 128)).shape == (1, NUM_CLASSES, 64, 128)


def test_the_rungs_grow_in_cost_and_keep_p24s_gelu_free_twin():
    costs = [count_macs(name, NUM_CLASSES, (6, 64, 512)) for name in PROFILED_RUNGS]
    assert costs == sorted(costs)
    # r24 is p24 with ReLU and 1x1 FPN convolutions: the same parameters but the FPN's 3x3 kernels.
    p24, r24 = create_model("cpu_fmvnet_p24", NUM_CLASSES), create_model("cpu_fmvnet_r24", NUM_CLASSES)
    fpn = sum(p.numel() for p in p24.decode_head.fpn_convs.parameters()) - sum(
        p.numel() for p in r24.decode_head.fpn_convs.parameters())
    assert sum(p.numel() for p in p24.parameters()) - sum(p.numel() for p in r24.parameters()) == fpn > 0


@pytest.mark.parametrize("name", CPU_FAMILY)
def test_the_cpu_family_keeps_the_full_resolution_stem_within_the_budget(name):
    # The budget of issue 18: 3-4 G MACs at 64x512, against Fast FMVNet's 47.5 G; the stem stays
    # FMVNet's full-resolution 1x1 (Sec. VII-D) and the head fuses the stages with a 1x1.
    assert 2.0e9 < count_macs(name, NUM_CLASSES, (6, 64, 512)) < 3.5e9 < count_macs("fast_fmvnet", NUM_CLASSES, (6, 64, 512)) / 13
    model = create_model(name, NUM_CLASSES).eval()
    assert isinstance(model.backbone.downsamples[0][0], torch.nn.Conv2d)
    assert model.backbone.downsamples[0][0].kernel_size == (1, 1) and model.backbone.downsamples[0][0].stride == (1, 1)
    assert model.decode_head.fpn_bottleneck[0].kernel_size == (1, 1)
    with torch.no_grad():
        assert model(torch.zeros(1, 6, 64, 128)).shape == (1, NUM_CLASSES, 64, 128)
