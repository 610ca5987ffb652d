"""Metric-learning loss of ReID training: the batch-hard triplet loss over a PK batch.

Used with the cross-entropy of :class:`~app.reid.network.CosineClassifier`: cross-entropy separates the
training identities, the triplet term shapes the distances the tracker actually compares.
"""

from __future__ import annotations

import torch


def batch_hard_triplet_loss(features: torch.Tensor, identity: torch.Tensor, margin: float = 0.3) -> torch.Tensor:
    """Mean over anchors of ``relu(d(a, hardest positive) - d(a, hardest negative) + margin)``.

    features: (B, D) unit rows; d is the Euclidean distance (in [0, 2] for unit rows). identity: (B,) int.
    Anchors without a positive or without a negative in the batch are left out (0 if none is left).
    """
    dist = torch.cdist(features, features).clamp_min(0.0)  # (B, B)
    same = identity[:, None] == identity[None, :]
    eye = torch.eye(len(identity), dtype=torch.bool, device=features.device)
    positive = same & ~eye
    negative = ~same
    hardest_pos = torch.where(positive, dist, torch.zeros_like(dist)).amax(dim=1)
    hardest_neg = torch.where(negative, dist, torch.full_like(dist, float("inf"))).amin(dim=1)
    valid = positive.any(dim=1) & negative.any(dim=1)
    if not valid.any():
        return features.sum() * 0.0
    return torch.relu(hardest_pos - hardest_neg + margin)[valid].mean()
