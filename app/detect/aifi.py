"""AIFI: attention-based intra-scale feature interaction (paper section 3.2, from RT-DETR).

Replaces SPPF at backbone layer 9 of YOLOv5s: the stride-32 map is flattened to tokens, a fixed 2-D sin-cos
position embedding is added to the queries and keys (not the values), one post-norm transformer encoder layer
(multi-head self-attention, then a GELU feed-forward network) mixes them, and the tokens are reshaped back.
Channels are the same in and out, so the neck and head are unchanged.
"""

from __future__ import annotations

import torch
from torch import nn


def sincos_position_embedding_2d(
    height: int,
    width: int,
    dim: int,
    temperature: float = 10000.0,
    device: torch.device | None = None,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Fixed 2-D sin-cos position embedding, ``(height * width, dim)``, one row per token in row-major order.

    Token ``t = r * width + c`` (the order of ``x.flatten(2)`` on a ``(B, C, height, width)`` map) gets
    ``[sin(c w), cos(c w), sin(r w), cos(r w)]`` with ``w_i = temperature ** (-i / (dim / 4))``, so its
    embedding depends only on its own row ``r`` and column ``c``, whatever the map's height and width.
    """
    if dim % 4:
        raise ValueError(f"the 2-D sin-cos embedding needs a channel count divisible by 4, got {dim}")
    quarter = dim // 4
    omega = 1.0 / temperature ** (torch.arange(quarter, device=device, dtype=torch.float32) / quarter)
    rows = torch.arange(height, device=device, dtype=torch.float32)[:, None].expand(height, width).reshape(-1)
    cols = torch.arange(width, device=device, dtype=torch.float32)[None, :].expand(height, width).reshape(-1)
    col_angles = cols[:, None] * omega[None, :]
    row_angles = rows[:, None] * omega[None, :]
    embedding = torch.cat([col_angles.sin(), col_angles.cos(), row_angles.sin(), row_angles.cos()], dim=1)
    return embedding.to(dtype)


class SelfAttention(nn.Module):
    """Multi-head self-attention whose queries and keys carry a position embedding and whose values do not.

    tokens: ``(B, T, C)``; position: ``(T, C)`` or ``(B, T, C)``. Returns ``(B, T, C)``.
    """

    def __init__(self, channels: int, heads: int) -> None:
        super().__init__()
        if channels % heads:
            raise ValueError(f"{channels} channels do not split into {heads} heads")
        self.heads = heads
        self.q_proj = nn.Linear(channels, channels)
        self.k_proj = nn.Linear(channels, channels)
        self.v_proj = nn.Linear(channels, channels)
        self.out_proj = nn.Linear(channels, channels)

    def forward(self, tokens: torch.Tensor, position: torch.Tensor) -> torch.Tensor:
        b, t, c = tokens.shape
        with_position = tokens + position

        def split(x: torch.Tensor) -> torch.Tensor:  # (B, T, C) -> (B, heads, T, C / heads)
            return x.view(b, t, self.heads, c // self.heads).transpose(1, 2)

        q, k, v = split(self.q_proj(with_position)), split(self.k_proj(with_position)), split(self.v_proj(tokens))
        attended = nn.functional.scaled_dot_product_attention(q, k, v)
        return self.out_proj(attended.transpose(1, 2).reshape(b, t, c))


class AIFI(nn.Module):
    """One post-norm transformer encoder layer over the tokens of a feature map. ``(B, C, H, W)`` in and out.

    ``y = norm1(x + attn(x + pos, x + pos, x))``, then ``out = norm2(y + fc2(gelu(fc1(y))))``.
    """

    def __init__(self, channels: int, hidden: int = 1024, heads: int = 8, temperature: float = 10000.0) -> None:
        super().__init__()
        self.channels = channels
        self.temperature = temperature
        self.attn = SelfAttention(channels, heads)
        self.norm1 = nn.LayerNorm(channels)
        self.fc1 = nn.Linear(channels, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, channels)
        self.norm2 = nn.LayerNorm(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        tokens = x.flatten(2).transpose(1, 2)  # (B, H*W, C), token t = r * W + c
        position = sincos_position_embedding_2d(h, w, c, self.temperature, x.device, x.dtype)
        tokens = self.norm1(tokens + self.attn(tokens, position))
        tokens = self.norm2(tokens + self.fc2(self.act(self.fc1(tokens))))
        return tokens.transpose(1, 2).reshape(b, c, h, w)
