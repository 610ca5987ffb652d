"""AIFI: the 2-D position embedding follows the token order on any map shape; position on queries and keys only."""

from __future__ import annotations

import math

import pytest
import torch

from app.detect.aifi import AIFI, sincos_position_embedding_2d


@pytest.mark.parametrize("height, width", [(12, 20), (20, 12), (1, 9), (7, 1), (5, 5), (13, 17)])
def test_embedding_of_token_depends_only_on_its_row_and_column(height, width):
    dim = 64
    big = sincos_position_embedding_2d(32, 32, dim)  # a larger grid as the reference for every (r, c)
    emb = sincos_position_embedding_2d(height, width, dim)
    assert emb.shape == (height * width, dim)
    rows, cols = torch.meshgrid(torch.arange(height), torch.arange(width), indexing="ij")
    tokens = (rows * width + cols).reshape(-1)  # position of token (r, c) in x.flatten(2)
    reference = (rows * 32 + cols).reshape(-1)
    torch.testing.assert_close(emb[tokens], big[reference], atol=0, rtol=0)
    # and its value is the sin-cos of the column in the first half, of the row in the second
    r, c = height - 1, width - 1
    token = emb[r * width + c]
    assert token[0].item() == pytest.approx(math.sin(c), abs=1e-6)
    assert token[dim // 4].item() == pytest.approx(math.cos(c), abs=1e-6)
    assert token[dim // 2].item() == pytest.approx(math.sin(r), abs=1e-6)
    assert token[3 * dim // 4].item() == pytest.approx(math.cos(r), abs=1e-6)


def test_embedding_of_transposed_map_swaps_row_and_column_halves():
    a = sincos_position_embedding_2d(6, 10, 32)
    b = sincos_position_embedding_2d(10, 6, 32)
    r, c = 4, 7  # token (4, 7) of the 6x10 map is token (7, 4) of the 10x6 map with halves swapped
    torch.testing.assert_close(a[r * 10 + c], torch.cat([b[c * 6 + r][16:], b[c * 6 + r][:16]]))


def test_values_carry_no_position():
    torch.manual_seed(0)
    block = AIFI(32, hidden=64, heads=4).eval()
    with torch.no_grad():  # zero queries and keys: attention is uniform, output = mean of the values
        for proj in (block.attn.q_proj, block.attn.k_proj):
            proj.weight.zero_()
            proj.bias.zero_()
    x = torch.randn(2, 32, 3, 5)
    tokens = x.flatten(2).transpose(1, 2)
    with torch.no_grad():
        got = block.attn(tokens, sincos_position_embedding_2d(3, 5, 32))
        want = block.attn.out_proj(block.attn.v_proj(tokens).mean(1, keepdim=True)).expand_as(got)
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)


def test_queries_and_keys_carry_position():
    """Attention and FFN alone are permutation-equivariant over tokens; the position embedding breaks that."""
    torch.manual_seed(0)
    block = AIFI(32, hidden=64, heads=4).eval()
    x = torch.randn(1, 32, 4, 6)
    with torch.no_grad():
        y = block(x)
        y_of_flipped = block(x.flip(3)).flip(3)  # mirror the map, run, mirror back
    assert y.shape == x.shape
    assert (y - y_of_flipped).abs().max() > 1e-2


def test_rectangular_maps_keep_shape_and_batch_independence():
    torch.manual_seed(0)
    block = AIFI(64, hidden=128, heads=8).eval()
    x = torch.randn(3, 64, 12, 20)
    with torch.no_grad():
        together = block(x)
        alone = block(x[1:2])
    assert together.shape == (3, 64, 12, 20)
    torch.testing.assert_close(together[1:2], alone, atol=1e-5, rtol=1e-5)
