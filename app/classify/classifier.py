"""Running the type classifier: crops of a video's tracks, a confidence-weighted vote per track, and the class
each track ends up with.

A track's class is decided by all of its crops together: each crop's class probabilities count with a weight
equal to its own top probability (a blurred or half-hidden crop, unsure of itself, counts less), the weighted mean
is the track's probability vector, and its top class wins. Where that top probability is below
``min_confidence``, or the top class is ``other`` (none of the vehicle types), the detector's class is kept.

Example::

    classifier = TypeClassifier.load(Path("types.pt"))
    cls = classifier.classify_video(video, video_id, points, summary, (width, height), 0.7)  # (K,) class ids
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from app import CLASS_NAMES
from app.classify.checkpoint import TypeClassifierCheckpoint, build_type_model, read_type_checkpoint
from app.classify.crops import pick_points, track_crops
from app.classify.network import TypeNet
from app.reid.crops import crops_to_tensor
from app.reid.embedder import torch_threads
from app.types import TrackPoints, TrackSummary

CROPS_PER_TRACK = 8
"""Crops cut per track, for training and for the vote."""


@dataclass(frozen=True)
class TrackCrops:
    """Crops of many tracks: crops (N, S, S, 3) uint8 BGR letterboxes, track (N,) int64 index into ``keys``,
    keys: ((video_id, track_id), ...) of the tracks, in order."""

    crops: np.ndarray
    track: np.ndarray
    keys: tuple[tuple[int, int], ...]

    @classmethod
    def concatenate(cls, parts: list[TrackCrops], size: int) -> TrackCrops:
        if not parts:
            return cls(np.zeros((0, size, size, 3), np.uint8), np.zeros(0, np.int64), ())
        offsets = np.cumsum([0] + [len(p.keys) for p in parts[:-1]])
        return cls(
            np.concatenate([p.crops for p in parts]),
            np.concatenate([p.track + o for p, o in zip(parts, offsets)]),
            tuple(k for p in parts for k in p.keys),
        )


def video_track_crops(
    path: Path,
    video_id: int,
    points: TrackPoints,
    frame_size: tuple[int, int],
    size: int,
    per_track: int = CROPS_PER_TRACK,
    track_ids: np.ndarray | None = None,
) -> TrackCrops:
    """Up to ``per_track`` crops of each track of one video (or of ``track_ids`` only), in one decoding pass.

    points: the video's track points (sorted by track, then frame); frame_size: (width, height) of the video.
    Interpolated points (no detection behind them) are never cut. Tracks keep their order in ``points``; a track
    none of whose crops could be read is left out.
    """
    usable = ~points.interpolated
    if track_ids is not None:
        usable &= np.isin(points.track_id, np.asarray(track_ids, np.int64))
    ids, starts = np.unique(points.track_id[usable], return_index=True)
    rows_all = np.flatnonzero(usable)
    bounds = np.append(starts, len(rows_all))
    chosen, owner = [], []
    for i in range(len(ids)):
        rows = rows_all[bounds[i] : bounds[i + 1]]
        picked = rows[pick_points(points.xyxy[rows], points.conf[rows], per_track, frame_size)]
        chosen.append(picked)
        owner.append(np.full(len(picked), i, np.int64))
    if not chosen:
        return TrackCrops.concatenate([], size)
    rows = np.concatenate(chosen)
    crops, kept = track_crops(path, points.frame[rows], points.xyxy[rows], size)
    owner_kept = np.concatenate(owner)[kept]
    present, track = np.unique(owner_kept, return_inverse=True)
    keys = tuple((int(video_id), int(ids[i])) for i in present)
    return TrackCrops(crops, track.astype(np.int64), keys)


def confidence_weighted_vote(probabilities: np.ndarray, track: np.ndarray, n_tracks: int) -> np.ndarray:
    """(N, C) crop probabilities and (N,) track index -> (n_tracks, C) track probabilities.

    Each crop counts with the weight of its own top probability; a track without crops gets zeros.
    """
    weight = probabilities.max(axis=1)
    votes = np.zeros((n_tracks, probabilities.shape[1]), np.float64)
    np.add.at(votes, track, probabilities * weight[:, None])
    total = np.zeros(n_tracks, np.float64)
    np.add.at(total, track, weight)
    return votes / np.maximum(total, 1e-12)[:, None]


class TypeClassifier:
    """A trained :class:`TypeNet` with its class names and crop size."""

    def __init__(self, model: TypeNet, classes: tuple[str, ...], input_size: int, threads: int | None = 1) -> None:
        self.model = model.eval()
        self.classes = tuple(classes)
        self.input_size = int(input_size)
        self.threads = threads

    @classmethod
    def load(cls, path: Path) -> TypeClassifier:
        checkpoint = read_type_checkpoint(Path(path))
        return cls.from_checkpoint(checkpoint, path)

    @classmethod
    def from_checkpoint(cls, checkpoint: TypeClassifierCheckpoint, path: Path | str = "<checkpoint>") -> TypeClassifier:
        return cls(build_type_model(checkpoint, path), checkpoint.classes, checkpoint.input_size)

    def crop_probabilities(self, crops: np.ndarray, batch: int = 256) -> np.ndarray:
        """(N, S, S, 3) uint8 BGR letterboxes -> (N, C) softmax probabilities in ``classes`` order."""
        out = [np.zeros((0, len(self.classes)), np.float32)]
        with torch.inference_mode(), torch_threads(self.threads):
            for start in range(0, len(crops), batch):
                logits = self.model(crops_to_tensor(crops[start : start + batch]))
                out.append(torch.softmax(logits.float(), dim=1).numpy())
        return np.concatenate(out)

    def track_probabilities(self, crops: TrackCrops) -> np.ndarray:
        """(len(crops.keys), C) vote of each track's crops."""
        return confidence_weighted_vote(self.crop_probabilities(crops.crops), crops.track, len(crops.keys))

    def decide(self, probabilities: np.ndarray, detector_cls: np.ndarray, min_confidence: float) -> np.ndarray:
        """(K, C) track probabilities and (K,) detector class ids -> (K,) class ids: the vote's class where it is a
        vehicle type and at least ``min_confidence`` sure, else the detector's."""
        top = probabilities.argmax(axis=1)
        sure = probabilities.max(axis=1) >= min_confidence
        ids = np.array([CLASS_NAMES.index(c) if c in CLASS_NAMES else -1 for c in self.classes], np.int64)
        voted = ids[top]
        return np.where(sure & (voted >= 0), voted, np.asarray(detector_cls, np.int64))

    def classify_video(
        self,
        path: Path,
        video_id: int,
        points: TrackPoints,
        summary: TrackSummary,
        frame_size: tuple[int, int],
        min_confidence: float,
    ) -> np.ndarray:
        """(K,) class ids for the tracks of ``summary`` (in its order), from crops of ``path``; below
        ``min_confidence`` (``classifier.min_confidence``, 0.7 by default) a track keeps its class in ``summary``."""
        crops = video_track_crops(path, video_id, points, frame_size, self.input_size)
        probabilities = np.zeros((len(summary), len(self.classes)), np.float64)
        if crops.keys:
            row = np.searchsorted(summary.track_id, [track_id for _, track_id in crops.keys])
            probabilities[row] = self.track_probabilities(crops)
        return self.decide(probabilities, summary.cls, min_confidence)
