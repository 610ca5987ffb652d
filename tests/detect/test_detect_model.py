"""The network assembled from the layer tables: sizes, parameter counts, shapes, BN folding."""

from __future__ import annotations

import pytest
import torch

from app.detect.architectures import AIFI_ROW, ARCHITECTURES, YOLOV5_AIFI_LAYERS, YOLOV5_LAYERS
from app.detect.decode import HeadGeometry, decode_all
from app.detect.model import build_model

YOLOV5S_PARAMS = 7_235_389  # official YOLOv5s v7.0, 80 classes, unfused ("214 layers, 7235389 parameters")
YOLOV5N_PARAMS = 1_872_157


def test_yolov5s_and_aifi_parameter_counts():
    plain = build_model("yolov5s", 80).num_params()
    aifi = build_model("yolov5s-aifi", 80).num_params()
    assert plain == YOLOV5S_PARAMS
    # SPPF (656,896 params) -> AIFI (MHA 1,050,624 + FFN 1,050,112 + 2 LayerNorms 2,048) = +1,445,888
    assert aifi - plain == 1_445_888
    assert build_model("yolov5n", 80).num_params() == YOLOV5N_PARAMS


def test_aifi_variant_is_a_one_row_change():
    differing = [i for i, (a, b) in enumerate(zip(YOLOV5_LAYERS, YOLOV5_AIFI_LAYERS)) if a != b]
    assert differing == [AIFI_ROW] == [9]
    assert YOLOV5_LAYERS[9].block == "SPPF" and YOLOV5_AIFI_LAYERS[9].block == "AIFI"
    assert {"yolov5n", "yolov5s", "yolov5m", "yolov5n-aifi", "yolov5s-aifi", "yolov5m-aifi"} <= set(ARCHITECTURES)


@pytest.mark.parametrize("arch", ["yolov5n", "yolov5n-aifi"])
def test_rectangular_input_gives_rows_for_every_anchor_and_cell(arch):
    model = build_model(arch, 4).eval()
    with torch.inference_mode():
        out = decode_all([m.numpy() for m in model(torch.rand(2, 3, 384, 640))], HeadGeometry.of(model.head))
    cells = sum((384 // s) * (640 // s) for s in (8, 16, 32))
    assert out.shape == (2, 3 * cells, 9)
    assert ((out[..., 4:] >= 0) & (out[..., 4:] <= 1)).all()  # objectness and class probabilities
    assert (out[..., 2:4] > 0).all()  # widths and heights


def test_head_channels_do_not_depend_on_aifi():
    plain, aifi = build_model("yolov5s", 4), build_model("yolov5s-aifi", 4)
    assert [m.weight.shape for m in plain.head.m] == [m.weight.shape for m in aifi.head.m]
    assert aifi.layers[9].channels == 512


def test_training_mode_returns_raw_logits_per_level():
    model = build_model("yolov5n", 4).train()
    levels = model(torch.rand(1, 3, 64, 96))
    assert [tuple(level.shape) for level in levels] == [(1, 3, 8, 12, 9), (1, 3, 4, 6, 9), (1, 3, 2, 3, 9)]


def test_depth_and_width_multipliers():
    n, s, m = (build_model(f"yolov5{size}", 80) for size in "nsm")
    assert [len(x.layers[2].m) for x in (n, s, m)] == [1, 1, 2]  # C3 repeats 3 x depth 0.33 / 0.67
    assert [x.layers[9].cv2.conv.out_channels for x in (n, s, m)] == [256, 512, 768]  # 1024 x width


@pytest.mark.parametrize("arch", ["yolov5n", "yolov5n-aifi"])
def test_folding_batchnorm_keeps_outputs(arch):
    torch.manual_seed(0)
    model = build_model(arch, 4)
    for module in model.modules():  # non-trivial BatchNorm statistics
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.5, 0.5)
            module.running_var.uniform_(0.5, 2.0)
            module.weight.data.uniform_(0.5, 1.5)
            module.bias.data.uniform_(-0.2, 0.2)
    model.eval()
    x = torch.rand(1, 3, 128, 160)
    with torch.inference_mode():
        before = model(x)
        after = model.fuse()(x)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())
    geometry = HeadGeometry.of(model.head)
    after, before = (torch.from_numpy(decode_all([m.numpy() for m in maps], geometry)) for maps in (after, before))
    torch.testing.assert_close(after, before, atol=1e-3, rtol=1e-4)
