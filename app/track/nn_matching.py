"""Appearance: each track's budgeted gallery of ReID features and the smallest cosine distance to it (eq. 13)."""

from __future__ import annotations

import numpy as np


def add_to_gallery(gallery: np.ndarray | None, feature: np.ndarray, budget: int) -> np.ndarray:
    """The gallery (G, D) with ``feature`` (D,) appended, keeping the newest ``budget`` rows."""
    row = np.array(feature, np.float32).reshape(1, -1)  # a copy: never a view into the frame's features
    if gallery is None or gallery.size == 0:
        return row
    return np.concatenate([gallery[-(budget - 1) :] if budget > 1 else gallery[:0], row])


def gallery_cosine_distance(galleries: list[np.ndarray | None], features: np.ndarray) -> np.ndarray:
    """Smallest cosine distance (T, N) from each of N features (N, D) to each of T galleries (G_t, D).

    ``d_Y(m, n) = min { 1 - y_n^T y_i : y_i in S_m }`` (eq. 13); features and galleries are L2-normalised, so
    the dot product is the cosine similarity. A track with an empty (or None) gallery is at distance 1 (orthogonal) from
    everything. All galleries are stacked and compared with one matrix product.
    """
    features = np.asarray(features, np.float32)
    t, n = len(galleries), len(features)
    out = np.ones((t, n), np.float64)
    sizes = np.array([0 if g is None else len(g) for g in galleries], np.int64)
    filled = np.flatnonzero(sizes > 0)
    if n == 0 or filled.size == 0:
        return out
    stacked = np.concatenate([galleries[i] for i in filled])  # (sum G, D)
    distances = 1.0 - stacked @ features.T  # (sum G, N)
    starts = np.concatenate([[0], np.cumsum(sizes[filled])[:-1]])
    out[filled] = np.minimum.reduceat(distances, starts, axis=0)
    return out


def l2_normalise(features: np.ndarray) -> np.ndarray:
    """Rows (N, D) scaled to unit length (zero rows stay zero), float32."""
    features = np.asarray(features, np.float32)
    norms = np.linalg.norm(features, axis=1, keepdims=True)
    return np.divide(features, norms, out=np.zeros_like(features), where=norms > 0)
