"""The appearance seam: what the tracker needs from a ReID network (paper section 4.3).

A ReID model (the improved ResNet36 of Table 3, the original DeepSORT CNN of Table 2, or a test fake) plugs
into :class:`app.track.tracker.Tracker` by providing this protocol; the tracker never imports torch.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Embedder(Protocol):
    """Appearance features of the detections of one frame, crops batched.

    dim: length D of one feature (512 for ResNet36, 128 for the original CNN).
    """

    dim: int

    def embed(self, image: np.ndarray, xyxy: np.ndarray) -> np.ndarray:
        """Features (N, dim) float32, each row L2-normalised, of the N boxes ``xyxy`` (N, 4) source pixels
        cropped from ``image`` (H, W, 3) uint8 BGR. N may be 0."""
        ...


def check_features(features: np.ndarray, n: int, dim: int) -> np.ndarray:
    """An embedder's output as (n, dim) float32, or a ValueError saying how it is wrong."""
    features = np.asarray(features, np.float32)
    if features.shape != (n, dim):
        raise ValueError(f"embedder returned features of shape {features.shape}, expected ({n}, {dim})")
    return features
