"""Association: the gated, fused cost of eq. 16, Hungarian matching and DeepSORT's matching cascade.

Costs are (T, N) matrices, rows tracks and columns detections. A pair is feasible when its cost is at most
``max_cost``; :data:`INFEASIBLE` marks pairs a gate ruled out.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

INFEASIBLE = 1e5
"""Cost of a pair ruled out by a gate; far above every ``max_cost`` used."""


def fused_cost(
    mahalanobis_sq: np.ndarray,
    mahalanobis_gate: float,
    cosine: np.ndarray | None = None,
    cosine_gate: float = 1.0,
    z: float = 1.0,
) -> np.ndarray:
    """Cost (T, N) in [0, 1] for feasible pairs, :data:`INFEASIBLE` otherwise.

    mahalanobis_sq: (T, N) squared Mahalanobis distances (eq. 11), gated at ``mahalanobis_gate`` (eq. 12, the
    chi-square quantile for 4 dof). cosine: (T, N) smallest cosine distances to the tracks' galleries (eq. 13),
    gated at ``cosine_gate`` (eq. 14), or None for motion only. With both, a pair must pass both gates (eq. 15)
    and costs ``R = z d_M / k_M + (1 - z) d_Y / k_Y`` (eq. 16); each term is divided by its gate so that ``z``
    weighs two distances of the same scale.
    """
    motion = mahalanobis_sq / mahalanobis_gate
    feasible = motion <= 1.0
    if cosine is None:
        cost = motion
    else:
        appearance = cosine / cosine_gate
        feasible &= appearance <= 1.0
        cost = z * motion + (1.0 - z) * appearance
    return np.where(feasible, cost, INFEASIBLE)


def min_cost_matching(cost: np.ndarray, max_cost: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hungarian assignment on ``cost`` (T, N), keeping only pairs with cost <= ``max_cost``.

    Returns matches (M, 2) int64 ``[row, col]``, unmatched rows (T - M,) and unmatched columns (N - M,), each
    ascending. Entries above ``max_cost`` are clipped just above it before solving, so an infeasible pair never
    pulls the assignment away from feasible ones by its size.
    """
    feasible = cost <= max_cost
    if not feasible.any():
        return np.zeros((0, 2), np.int64), np.arange(cost.shape[0]), np.arange(cost.shape[1])
    rows, cols = linear_sum_assignment(np.minimum(cost, max_cost + 1e-5))
    keep = feasible[rows, cols]
    matches = pairs(rows[keep], cols[keep])
    return matches, complement(matches[:, 0], cost.shape[0]), complement(matches[:, 1], cost.shape[1])


def matching_cascade(
    cost: np.ndarray, time_since_update: np.ndarray, max_cost: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """DeepSORT's matching cascade: tracks seen most recently choose first.

    cost: (T, N); time_since_update: (T,) frames since each track's last match (1 = matched last frame).
    Solves one Hungarian problem per distinct age, smallest first, on the detections still free, so that a
    track lost for long (whose covariance has grown, making its Mahalanobis distances small) cannot take a
    detection from a track seen a frame ago. Returns matches (M, 2) ``[row, col]``, unmatched rows, unmatched
    columns, as :func:`min_cost_matching`.
    """
    free_cols = np.arange(cost.shape[1])
    matched: list[np.ndarray] = []
    candidate = (cost <= max_cost).any(axis=1)  # rows without a feasible pair cannot match at any level
    for age in np.unique(time_since_update[candidate]):
        if free_cols.size == 0:
            break
        rows = np.flatnonzero(candidate & (time_since_update == age))
        level, _, free_idx = min_cost_matching(cost[rows][:, free_cols], max_cost)
        matched.append(pairs(rows[level[:, 0]], free_cols[level[:, 1]]))
        free_cols = free_cols[free_idx]
    matches = np.concatenate(matched) if matched else np.zeros((0, 2), np.int64)
    return matches.astype(np.int64), complement(matches[:, 0], cost.shape[0]), free_cols


def complement(indices: np.ndarray, n: int) -> np.ndarray:
    """The ascending indices in ``0 .. n-1`` that are not in ``indices``."""
    mask = np.ones(n, bool)
    mask[indices] = False
    return mask.nonzero()[0]


def pairs(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """(M, 2) int64 ``[row, col]`` from two (M,) index arrays. (``np.stack`` does the same at three times the
    cost, which counts here: the tracker builds a few of these per frame.)"""
    out = np.empty((len(rows), 2), np.int64)
    out[:, 0] = rows
    out[:, 1] = cols
    return out
