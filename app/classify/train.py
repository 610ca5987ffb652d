"""Train and evaluate the type classifier on a person's labelled tracks.

The unit of data is a track, not a crop: tracks are split into training and held-out sets per class (stratified,
seeded), so no held-out vehicle has a crop in training, and evaluation is per track, on the vote of its crops
(:func:`app.classify.classifier.median_vote`). Training is class-balanced, so 5 vans among 150 cars are not
drowned out: the CNN (:func:`train_type_classifier`) draws the same number of crops from each class every epoch,
augmented as the ReID crops are (flip, shift, brightness/contrast); the feature classifier
(:func:`train_feature_classifier`, the detector's class scores and the box's size, :mod:`app.classify.features`)
weighs each class equally in its logistic regression.

Example::

    result = train_type_classifier(crops, labels, ("car", "van"), TypeTrainConfig(epochs=20))
    print(format_confusion(result.evaluation))
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from app.classify.checkpoint import TypeClassifierCheckpoint
from app.classify.classifier import TrackCrops, TypeClassifier
from app.classify.features import (
    FEATURE_INPUT_SIZE,
    FEATURE_MARGIN,
    DetectorFeatures,
    crop_features,
    fit_linear_head,
    head_inputs,
)
from app.classify.network import TypeNet
from app.config import TypeTrainConfig
from app.detect.checkpoint import DetectorCheckpoint
from app.reid.crops import crops_to_tensor
from app.reid.embedder import torch_threads
from app.reid.train import augment

INPUT_SIZE = 32
"""Side of the letterboxed crops, pixels."""


@dataclass(frozen=True)
class Evaluation:
    """Per-track results: classes (C names); confusion (C, C) int64 rows true, columns predicted; precision and
    recall (C,) float (NaN where undefined); tracks: number evaluated."""

    classes: tuple[str, ...]
    confusion: np.ndarray
    precision: np.ndarray
    recall: np.ndarray

    @property
    def tracks(self) -> int:
        return int(self.confusion.sum())

    @property
    def accuracy(self) -> float:
        return float(np.trace(self.confusion) / max(self.tracks, 1))

    def to_json(self) -> dict[str, Any]:
        def number(v: float) -> float | None:
            return None if np.isnan(v) else round(float(v), 4)

        return {
            "classes": list(self.classes),
            "confusion": self.confusion.tolist(),
            "precision": {c: number(p) for c, p in zip(self.classes, self.precision)},
            "recall": {c: number(r) for c, r in zip(self.classes, self.recall)},
            "accuracy": round(self.accuracy, 4),
            "tracks": self.tracks,
        }


@dataclass(frozen=True)
class TrainResult:
    checkpoint: TypeClassifierCheckpoint
    held_out: tuple[tuple[int, int], ...]
    evaluation: Evaluation | None
    """On the held-out tracks; None when nothing was held out."""
    losses: tuple[float, ...]


def split_metadata(keys: Sequence[tuple[int, int]], held: np.ndarray) -> dict[str, list[str]]:
    """The checkpoint's record of which labelled tracks (``video_id:track_id``) it held out and which it learnt from,
    so that ``classify eval`` never grades a classifier on its own training tracks unasked."""
    return {
        "held_out_tracks": [f"{v}:{t}" for v, t in _keys(keys, held)],
        "trained_tracks": [f"{v}:{t}" for v, t in _keys(keys, ~held)],
    }


def _keys(keys: Sequence[tuple[int, int]], chosen: np.ndarray) -> tuple[tuple[int, int], ...]:
    return tuple(k for k, c in zip(keys, chosen) if c)


def split_tracks(labels: np.ndarray, held_out: float, seed: int = 0) -> np.ndarray:
    """(T,) class index per track -> (T,) bool, True for held-out tracks: ``round(held_out * n)`` of each class's
    n tracks, at least one when n >= 2 and ``held_out`` > 0, never all of them."""
    rng = np.random.default_rng(seed)
    out = np.zeros(len(labels), bool)
    for value in np.unique(labels):
        rows = rng.permutation(np.flatnonzero(labels == value))
        n = len(rows)
        k = int(round(held_out * n))
        if held_out > 0 and n >= 2:
            k = min(max(k, 1), n - 1)
        out[rows[:k]] = True
    return out


def evaluate_tracks(true: np.ndarray, predicted: np.ndarray, classes: tuple[str, ...]) -> Evaluation:
    """(T,) true and predicted class indices -> :class:`Evaluation`."""
    c = len(classes)
    confusion = np.zeros((c, c), np.int64)
    np.add.at(confusion, (np.asarray(true, np.int64), np.asarray(predicted, np.int64)), 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.diag(confusion) / confusion.sum(axis=0)
        recall = np.diag(confusion) / confusion.sum(axis=1)
    return Evaluation(tuple(classes), confusion, precision.astype(np.float64), recall.astype(np.float64))


def evaluate_classifier(classifier: TypeClassifier, crops: TrackCrops, labels: list[str]) -> Evaluation:
    """Per-track evaluation of ``classifier`` on labelled tracks (``labels[i]`` for ``crops.keys[i]``); tracks
    labelled with a class the classifier does not know are left out."""
    known = np.array([label in classifier.classes for label in labels], bool)
    probabilities = classifier.track_probabilities(crops)
    true = np.array([classifier.classes.index(label) for label in np.asarray(labels)[known]], np.int64)
    return evaluate_tracks(true, probabilities[known].argmax(axis=1), classifier.classes)


def format_confusion(evaluation: Evaluation) -> str:
    """The confusion matrix (rows: label, columns: predicted) and per-class precision and recall, as text."""
    names = evaluation.classes
    width = max(8, *(len(n) + 2 for n in names))
    lines = ["label \\ predicted".ljust(18) + "".join(n.rjust(width) for n in names) + "   precision  recall"]
    for i, name in enumerate(names):
        cells = "".join(str(v).rjust(width) for v in evaluation.confusion[i])
        p, r = evaluation.precision[i], evaluation.recall[i]
        lines.append(name.ljust(18) + cells + f"   {p:9.3f}  {r:6.3f}".replace("nan", "  -"))
    lines.append(f"{evaluation.tracks} tracks, accuracy {evaluation.accuracy:.3f}")
    return "\n".join(lines)


def train_type_classifier(
    crops: TrackCrops, labels: list[str], classes: tuple[str, ...], config: TypeTrainConfig = TypeTrainConfig()
) -> TrainResult:
    """Train a fresh :class:`TypeNet` on the labelled tracks' crops, holding ``config.held_out`` of each class's
    tracks out; ``labels[i]`` is the label of ``crops.keys[i]``, one of ``classes``."""
    if len(labels) != len(crops.keys):
        raise ValueError(f"{len(labels)} labels for {len(crops.keys)} tracks")
    track_class = np.array([classes.index(label) for label in labels], np.int64)
    held = split_tracks(track_class, config.held_out, config.seed)
    train_rows = np.flatnonzero(~held[crops.track])
    crop_class = track_class[crops.track]
    torch.manual_seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    model = TypeNet(len(classes), config.width)
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    by_class = [train_rows[crop_class[train_rows] == k] for k in range(len(classes))]
    per_class = config.crops_per_class or max(len(rows) for rows in by_class)
    steps_per_epoch = max(1, -(-per_class * len(classes) // config.batch))
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, config.lr, total_steps=config.epochs * steps_per_epoch)
    images = crops_to_tensor(crops.crops)
    losses = []
    with torch_threads(config.threads):
        for _ in range(config.epochs):
            drawn = np.concatenate(
                [rng.choice(rows, per_class, replace=len(rows) < per_class) for rows in by_class if len(rows)]
            )
            drawn = rng.permutation(drawn)
            model.train()
            total = 0.0
            for start in range(0, len(drawn), config.batch):
                rows = torch.as_tensor(drawn[start : start + config.batch])
                batch = augment(images[rows], generator)
                loss = F.cross_entropy(model(batch), torch.as_tensor(crop_class[rows.numpy()]))
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                schedule.step()
                total += float(loss.detach()) * len(rows)
            losses.append(total / max(len(drawn), 1))
    model.eval()
    metadata: dict[str, Any] = {
        "labelled_tracks": {c: int((track_class == i).sum()) for i, c in enumerate(classes)},
        **split_metadata(crops.keys, held),
        "epochs": config.epochs,
        "seed": config.seed,
    }
    state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    evaluation = None
    if held.any():
        classifier = TypeClassifier(model, classes, INPUT_SIZE, config.threads)
        subset = select_tracks(crops, np.flatnonzero(held))
        evaluation = evaluate_classifier(classifier, subset, [labels[i] for i in np.flatnonzero(held)])
        metadata["held_out_evaluation"] = evaluation.to_json()
    checkpoint = TypeClassifierCheckpoint(tuple(classes), INPUT_SIZE, config.width, state, metadata)
    return TrainResult(checkpoint, _keys(crops.keys, held), evaluation, tuple(losses))


def select_tracks(crops: TrackCrops, tracks: Sequence[int] | np.ndarray) -> TrackCrops:
    """The crops of some tracks (indices into ``crops.keys``), renumbered in that order."""
    picked = np.asarray(tracks, np.int64)
    new_index = np.full(len(crops.keys), -1, np.int64)
    new_index[picked] = np.arange(len(picked))
    rows = np.flatnonzero(new_index[crops.track] >= 0)
    size = None if crops.size is None else crops.size[rows]
    calls = None if crops.calls is None else crops.calls[rows]
    keys = tuple(crops.keys[i] for i in picked)
    return TrackCrops(crops.crops[rows], new_index[crops.track[rows]], keys, size, calls)


def train_feature_classifier(
    crops: TrackCrops,
    labels: list[str],
    classes: tuple[str, ...],
    detector: DetectorCheckpoint,
    held_out: float = 0.25,
    seed: int = 0,
    l2: float = 1.0,
    threads: int | None = 1,
) -> TrainResult:
    """Fit a linear head on ``detector``'s features of the labelled tracks' crops (cut at
    :data:`FEATURE_INPUT_SIZE` with :data:`FEATURE_MARGIN`, with their size residuals and their tracks' detector
    calls), holding ``held_out`` of each class's tracks out; ``labels[i]`` is the label of ``crops.keys[i]``, one
    of ``classes``."""
    if len(labels) != len(crops.keys):
        raise ValueError(f"{len(labels)} labels for {len(crops.keys)} tracks")
    extractor = DetectorFeatures.from_checkpoint(detector)
    with torch_threads(threads):
        features = crop_features(extractor, crops.crops)
    features = head_inputs(features, crops.size, crops.calls)
    track_class = np.array([classes.index(label) for label in labels], np.int64)
    held = split_tracks(track_class, held_out, seed)
    train_rows = np.flatnonzero(~held[crops.track])
    head = fit_linear_head(features[train_rows], track_class[crops.track[train_rows]], len(classes), l2)
    metadata: dict[str, Any] = {
        "labelled_tracks": {c: int((track_class == i).sum()) for i, c in enumerate(classes)},
        **split_metadata(crops.keys, held),
        "features": f"{detector.architecture} class scores + size residuals + detector calls",
        "l2": l2,
        "seed": seed,
    }
    evaluation = None
    if held.any():
        classifier = TypeClassifier(extractor, classes, FEATURE_INPUT_SIZE, threads, head, FEATURE_MARGIN)
        subset = select_tracks(crops, np.flatnonzero(held))
        evaluation = evaluate_classifier(classifier, subset, [labels[i] for i in np.flatnonzero(held)])
        metadata["held_out_evaluation"] = evaluation.to_json()
    checkpoint = TypeClassifierCheckpoint(
        tuple(classes), FEATURE_INPUT_SIZE, 0, {}, metadata, "detector-features", FEATURE_MARGIN, detector, head
    )
    return TrainResult(checkpoint, _keys(crops.keys, held), evaluation, ())
