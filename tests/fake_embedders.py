"""Fake appearance embedders (the :class:`app.track.embedder.Embedder` protocol) shared by the tracker and
ablation tests: features that are right by construction, and counters of what was asked."""

from __future__ import annotations

import numpy as np

from app.common.boxes import box_iou


class TruthEmbedder:
    """The one-hot feature (``dim`` wide) of the true object each box overlaps most: set ``truth`` (K, 4) xyxy
    every frame. ``calls`` counts batched calls, ``crops`` the boxes embedded."""

    dim = 4

    def __init__(self) -> None:
        self.truth = np.zeros((0, 4))
        self.calls = 0
        self.crops = 0

    def embed(self, image: np.ndarray, xyxy: np.ndarray) -> np.ndarray:
        self.calls += 1
        self.crops += len(xyxy)
        return np.eye(self.dim, dtype=np.float32)[box_iou(xyxy, self.truth).argmax(axis=1)]


class WrongWidthEmbedder(TruthEmbedder):
    """Features one column narrower than ``dim`` says: the tracker must refuse them."""

    def embed(self, image: np.ndarray, xyxy: np.ndarray) -> np.ndarray:
        return np.ones((len(xyxy), self.dim - 1), np.float32)


class BoxEmbedder:
    """A feature that is a function of the box alone (its first three coordinates / 100); counts ``crops``."""

    dim = 3

    def __init__(self) -> None:
        self.crops = 0

    def embed(self, image: np.ndarray, xyxy: np.ndarray) -> np.ndarray:
        self.crops += len(xyxy)
        return np.asarray(xyxy, np.float32)[:, :3] / 100.0
