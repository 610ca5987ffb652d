"""Running the type classifier: crops of a video's tracks, a confidence-weighted vote per track, and the class
each track ends up with.

A track's class is decided by all of its crops together: the track's probability of each class is the median
of its crops' probabilities of that class (renormalised to sum to one), and its top class wins. A median, so that
one odd crop (half hidden, two vehicles in one box, a mislabelled frame) cannot flip a track: with three crops or
more, one crop moves each class's median only as far as the next crop's value. Where that top probability is below
``min_confidence``, or the top class is ``other`` (none of the vehicle types), or the detector's class is one the
classifier never learnt (a classifier of car and van knows nothing of buses), the detector's class is kept. One
exception, from the size of a bus rather than from labels: a detector's "bus" whose box is smaller than a bus's can
be at that spot of the camera (:data:`BUS_MIN_AREA_RATIO`) is decided by the vote as a car would be.

Example::

    classifier = TypeClassifier.load(Path("types.pt"))
    cls = classifier.classify_video(video, video_id, points, summary, (width, height), 0.7)  # (K,) class ids
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from app import CLASS_NAMES
from app.classify.checkpoint import TypeClassifierCheckpoint, build_type_model, read_type_checkpoint
from app.classify.crops import pick_points, track_crops
from app.classify.features import (
    CALL_FEATURES,
    MIN_FIT_BOXES,
    SIZE_FEATURES,
    DetectorFeatures,
    LinearHead,
    crop_features,
    head_inputs,
    size_residuals,
    track_calls,
)
from app.classify.network import TypeNet
from app.reid.crops import crops_to_tensor
from app.reid.embedder import torch_threads
from app.values import TrackPoints, TrackSummary

CROPS_PER_TRACK = 8
"""Crops cut per track, for training and for the vote."""

BUS_MIN_AREA_RATIO = 2.8
"""A bus's box covers at least this many times a car's box at the same spot. A bus is 2.5 m wide, 3 m or more high
and 10 m or more long, a car about 1.8 m, 1.5 m and 4.5 m: seen end-on a bus's box is 1.4 times as wide and twice
as tall as a car's, and from any other angle its length makes it larger still. The camera's typical vehicle is the
perspective fit of :func:`app.classify.features.size_residuals`: a car wherever cars are most of the traffic.
A van (the class includes minibuses) seen end-on is at most about 2 times a car, seen from the side at most 2.9
(7 m long, 2.8 m high): so the longest high-roof vans seen from the side can still pass for a bus, and stay one."""


@dataclass(frozen=True)
class TrackCrops:
    """Crops of many tracks: crops (N, S, S, 3) uint8 BGR letterboxes, track (N,) int64 index into ``keys``,
    keys: ((video_id, track_id), ...) of the tracks, in order; size: (N, 2) float32 log width and height of each
    crop's box against its video's perspective (:func:`app.classify.features.size_residuals`), None if unknown;
    calls: (N, 2) float32 the detector's calls over each crop's track (:func:`app.classify.features.track_calls`),
    None if unknown."""

    crops: np.ndarray
    track: np.ndarray
    keys: tuple[tuple[int, int], ...]
    size: np.ndarray | None = None
    calls: np.ndarray | None = None

    @classmethod
    def concatenate(cls, parts: list[TrackCrops], size: int) -> TrackCrops:
        if not parts:
            empty = np.zeros((0, 2), np.float32)
            return cls(np.zeros((0, size, size, 3), np.uint8), np.zeros(0, np.int64), (), empty, empty)
        offsets = np.cumsum([0] + [len(p.keys) for p in parts[:-1]])
        sizes = None if any(p.size is None for p in parts) else np.concatenate([p.size for p in parts])
        calls = None if any(p.calls is None for p in parts) else np.concatenate([p.calls for p in parts])
        return cls(
            np.concatenate([p.crops for p in parts]),
            np.concatenate([p.track + o for p, o in zip(parts, offsets)]),
            tuple(k for p in parts for k in p.keys),
            sizes,
            calls,
        )


def video_track_crops(
    path: Path,
    video_id: int,
    points: TrackPoints,
    frame_size: tuple[int, int],
    size: int,
    per_track: int = CROPS_PER_TRACK,
    track_ids: np.ndarray | None = None,
    margin: float = 0.0,
) -> TrackCrops:
    """Up to ``per_track`` crops of each track of one video (or of ``track_ids`` only), in one decoding pass.

    points: the video's track points (sorted by track, then frame); frame_size: (width, height) of the video;
    margin: context around each box (share of its size, each side). Interpolated points (no detection behind
    them) are never cut. Tracks keep their order in ``points``; a track none of whose crops could be read is
    left out. The size residuals are fitted to every detected point of the video; the detector's calls are
    counted over every detected point of the track, against every track of the video.
    """
    detected = ~np.asarray(points.interpolated, bool)
    usable = detected.copy()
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
    crops, kept = track_crops(path, points.frame[rows], points.xyxy[rows], size, margin)
    owner_kept = np.concatenate(owner)[kept]
    present, track = np.unique(owner_kept, return_inverse=True)
    keys = tuple((int(video_id), int(ids[i])) for i in present)
    sizes = size_residuals(points.xyxy[detected], points.xyxy[rows[kept]], frame_size)
    called, calls = track_calls(points.track_id[detected], points.cls[detected])
    return TrackCrops(crops, track.astype(np.int64), keys, sizes, calls[np.searchsorted(called, ids[owner_kept])])


def median_vote(probabilities: np.ndarray, track: np.ndarray, n_tracks: int) -> np.ndarray:
    """(N, C) crop probabilities and (N,) track index -> (n_tracks, C) track probabilities: per class the
    median over the track's crops, renormalised to sum to one; a track without crops gets zeros."""
    votes = np.zeros((n_tracks, probabilities.shape[1]), np.float64)
    for t, rows in _track_rows(track):
        median = np.median(probabilities[rows], axis=0)
        votes[t] = median / max(float(median.sum()), 1e-12)
    return votes


def decide_classes(
    classes: tuple[str, ...],
    probabilities: np.ndarray,
    detector_cls: np.ndarray,
    min_confidence: float,
    areas: np.ndarray | None = None,
) -> np.ndarray:
    """(K, C) track probabilities over ``classes`` and (K,) detector class ids -> (K,) class ids: the vote's class
    where it is a vehicle type, at least ``min_confidence`` sure, and the detector's class is one of ``classes``
    (or is a bus that is not bus-sized, see below); else the detector's.

    areas: (K,) each track's log box area against the camera's typical vehicle (:func:`track_areas`), NaN where
    unknown. Where ``classes`` has no bus, a detector's "bus" under :data:`BUS_MIN_AREA_RATIO` is decided by the
    vote like a car (COCO calls white vans "bus"); a bus-sized one, or one of unknown size, stays a bus."""
    top = probabilities.argmax(axis=1)
    sure = probabilities.max(axis=1) >= min_confidence
    ids = np.array([CLASS_NAMES.index(c) if c in CLASS_NAMES else -1 for c in classes], np.int64)
    detector_cls = np.asarray(detector_cls, np.int64)
    covered = np.isin(detector_cls, ids[ids >= 0])
    if areas is not None and "bus" not in classes:
        with np.errstate(invalid="ignore"):
            small = np.asarray(areas, np.float64) < np.log(BUS_MIN_AREA_RATIO)
        covered |= (detector_cls == CLASS_NAMES.index("bus")) & small
    voted = ids[top]
    return np.where(sure & (voted >= 0) & covered, voted, detector_cls)


def track_areas(crops: TrackCrops) -> np.ndarray:
    """(len(crops.keys),) median over each track's crops of its box's log area against its video's perspective
    fit (the sum of ``crops.size``'s log width and log height); NaN for every track without sizes."""
    areas = np.full(len(crops.keys), np.nan)
    if crops.size is None:
        return areas
    for t, rows in _track_rows(crops.track):
        areas[t] = float(np.median(crops.size[rows].sum(axis=1)))
    return areas


def _track_rows(track: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
    """(track index, its rows) for every track index present in ``track`` (N,), the rows in their order."""
    order = np.argsort(track, kind="stable")
    present, starts = np.unique(track[order], return_index=True)
    yield from zip(present.tolist(), np.split(order, starts[1:]))


class TypeClassifier:
    """A trained :class:`TypeNet`, or a detector's features with a linear ``head``, with its class names, crop
    size and crop margin."""

    def __init__(
        self,
        model: TypeNet | DetectorFeatures,
        classes: tuple[str, ...],
        input_size: int,
        threads: int | None = 1,
        head: LinearHead | None = None,
        margin: float = 0.0,
        trained_tracks: frozenset[tuple[int, int]] = frozenset(),
    ) -> None:
        if (head is None) != isinstance(model, TypeNet):
            raise ValueError("a TypeNet takes no head; detector features need one")
        self.model = model.eval()
        self.classes = tuple(classes)
        self.input_size = int(input_size)
        self.threads = threads
        self.head = head
        self.margin = float(margin)
        self.trained_tracks = trained_tracks
        """``(video_id, track_id)`` of the labelled tracks it learnt from (its checkpoint's ``trained_tracks``)."""

    @classmethod
    def load(cls, path: Path) -> TypeClassifier:
        checkpoint = read_type_checkpoint(Path(path))
        return cls.from_checkpoint(checkpoint, path)

    @classmethod
    def from_checkpoint(cls, checkpoint: TypeClassifierCheckpoint, path: Path | str = "<checkpoint>") -> TypeClassifier:
        model = build_type_model(checkpoint, path)
        return cls(
            model,
            checkpoint.classes,
            checkpoint.input_size,
            head=checkpoint.head,
            margin=checkpoint.margin,
            trained_tracks=checkpoint.trained_tracks,
        )

    def crop_probabilities(
        self, crops: np.ndarray, size: np.ndarray | None = None, calls: np.ndarray | None = None, batch: int = 256
    ) -> np.ndarray:
        """(N, S, S, 3) uint8 BGR letterboxes -> (N, C) softmax probabilities in ``classes`` order.

        size, calls: (N, 2) size residuals of the crops' boxes and the detector's calls over their tracks
        (:class:`TrackCrops`), used by a feature classifier (zeros where None: the typical vehicle's size, never
        called truck or bus). A head saved before the calls were features (82 inputs for a COCO detector) gets
        the class scores and size only."""
        if isinstance(self.model, DetectorFeatures) and self.head is not None:
            with torch_threads(self.threads):
                features = crop_features(self.model, crops)
            with_calls = self.head.mean.shape[0] == features.shape[1] + SIZE_FEATURES + CALL_FEATURES
            return self.head.probabilities(head_inputs(features, size, calls, with_calls)).astype(np.float32)
        out = [np.zeros((0, len(self.classes)), np.float32)]
        with torch.inference_mode(), torch_threads(self.threads):
            for start in range(0, len(crops), batch):
                logits = self.model(crops_to_tensor(crops[start : start + batch]))
                out.append(torch.softmax(logits.float(), dim=1).numpy())
        return np.concatenate(out)

    def track_probabilities(self, crops: TrackCrops) -> np.ndarray:
        """(len(crops.keys), C) vote of each track's crops."""
        probabilities = self.crop_probabilities(crops.crops, crops.size, crops.calls)
        return median_vote(probabilities, crops.track, len(crops.keys))

    def decide(
        self,
        probabilities: np.ndarray,
        detector_cls: np.ndarray,
        min_confidence: float,
        areas: np.ndarray | None = None,
    ) -> np.ndarray:
        """:func:`decide_classes` with this classifier's classes."""
        return decide_classes(self.classes, probabilities, detector_cls, min_confidence, areas)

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
        crops = video_track_crops(path, video_id, points, frame_size, self.input_size, margin=self.margin)
        probabilities = np.zeros((len(summary), len(self.classes)), np.float64)
        areas = np.full(len(summary), np.nan)
        if crops.keys:
            row = np.searchsorted(summary.track_id, [track_id for _, track_id in crops.keys])
            probabilities[row] = self.track_probabilities(crops)
            if (~np.asarray(points.interpolated, bool)).sum() >= MIN_FIT_BOXES:  # else sizes are unknown
                areas[row] = track_areas(crops)
        return self.decide(probabilities, summary.cls, min_confidence, areas)
