"""Table 2 and Table 3 nets at the paper's vehicle input size, 64 high x 128 wide."""

from __future__ import annotations

import pytest
import torch

from app.reid.deepsort_cnn import TABLE_2, DeepSortCNN
from app.reid.network import CosineClassifier, Layer, ReidNet
from app.reid.resnet36 import TABLE_3, ResNet36


@pytest.fixture(scope="module")
def crops() -> torch.Tensor:
    return torch.randn(3, 3, 64, 128, generator=torch.Generator().manual_seed(0))


@pytest.mark.parametrize(
    ("net_cls", "dim", "last_map"), [(ResNet36, 512, (512, 2, 4)), (DeepSortCNN, 128, (128, 8, 16))]
)
def test_output_shape_and_unit_norm(net_cls, dim, last_map, crops):
    net = net_cls().eval()
    with torch.no_grad():
        features = net(crops)
        maps = net.feature_maps(crops)
    assert features.shape == (3, dim)
    assert net.dim == dim
    assert maps.shape[1:] == last_map
    assert torch.allclose(features.norm(dim=1), torch.ones(3), atol=1e-5)
    assert not torch.allclose(features[0], features[1])  # different crops, different features


def test_resnet36_follows_table_3_rows(crops):
    net = ResNet36().eval()
    shapes = []
    x = crops
    with torch.no_grad():
        for layer in net.features:
            x = layer(x)
            shapes.append(tuple(x.shape[1:]))
    assert len(TABLE_3) == len(shapes) == 12
    assert [s[0] for s in shapes] == [32, 32, 32, 32, 64, 64, 128, 128, 256, 256, 512, 512]
    # H x W halve at Max Pool 3 and Residual 5, 7, 9, 11 and keep a 1:2 (high:wide) ratio throughout.
    assert [s[1:] for s in shapes] == [(64, 128)] * 2 + [(32, 64)] * 2 + [(16, 32)] * 2 + [(8, 16)] * 2 + [
        (4, 8)
    ] * 2 + [(2, 4)] * 2


def test_table_2_cnn_has_six_residual_rows():
    assert sum(row.kind == "residual" for row in TABLE_2) == 6
    assert sum(row.kind == "residual" for row in TABLE_3) == 9


def test_adaptive_pooling_accepts_other_sizes():
    net = ResNet36(width=4).eval()
    with torch.no_grad():
        assert net(torch.randn(2, 3, 128, 64)).shape == (2, 512)
        assert net(torch.randn(2, 3, 40, 90)).shape == (2, 512)


def test_width_scales_channels_keeps_structure():
    narrow, full = ResNet36(width=8), ResNet36()
    assert len(narrow.features) == len(full.features)
    assert narrow.out_channels == 128 and full.out_channels == 512
    assert sum(p.numel() for p in narrow.parameters()) < sum(p.numel() for p in full.parameters()) / 10


def test_variant_is_one_table_row():
    literal_pool = TABLE_3[:2] + (Layer("maxpool", 32, 1),) + TABLE_3[3:]
    net = ReidNet(literal_pool, dim=512, width=4).eval()
    with torch.no_grad():
        assert net.feature_maps(torch.randn(1, 3, 64, 128)).shape[2:] == (4, 8)


def test_cosine_classifier_logits():
    head = CosineClassifier(512, 7)
    features = torch.nn.functional.normalize(torch.randn(5, 512), dim=1)
    logits = head(features)
    assert logits.shape == (5, 7)
    assert logits.abs().max() <= head.log_scale.exp() + 1e-5  # scaled cosines
