"""Readers for KITTI tracking ground truth (label_02) and PointRCNN 2-D car detections, as MotRows.

label_02 lines are ``frame track_id type truncated occluded alpha x1 y1 x2 y2 h w l x y z ry`` (space
separated, frames 0-based, track_id -1 for DontCare regions); PointRCNN detection lines are
``frame,type,x1,y1,x2,y2,score,h,w,l,x,y,z,ry,alpha`` (comma separated, frames 0-based, type 2 = Car, score
a logit). Both become 1-based MotRows so that they meet the MOTChallenge-style evaluation in
:mod:`app.evaluate.mot`: ``evaluate_sequence(gt_cars, tracks, distractors=distractors)``.

This is a simplified, MOT-style protocol, not KITTI's official 2-D tracking benchmark. The official devkit
(and TrackEval's Kitti2DBox) additionally: ignores gt boxes that are truncated (> 0) or occluded (> 2) or
under 25 px high, and removes predictions matched to them; removes predictions under 25 px high; drops
predictions lying mostly inside a DontCare region by intersection over the prediction's area (> 0.5), not by
IoU matching; and scores Car and Pedestrian separately with Van and Person_sitting as their neutral
neighbour classes. Here every Car box is scored and a prediction is only removed when the IoU assignment puts
it on a Van or DontCare box, so numbers are close to, but not the same as, published KITTI results.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.common.motfile import MotRows
from app.errors import InputFormatError

KITTI_CAR = "Car"
KITTI_CAR_DISTRACTORS = ("Van", "DontCare")
"""Types whose boxes neither reward nor penalise a car tracker."""
POINTRCNN_CAR = 2
"""Type code of cars in the PointRCNN detection files."""


def _read_table(path: Path, separator: str | None, min_columns: int) -> list[list[str]]:
    """Non-empty lines of ``path`` split into fields, with at least ``min_columns`` each."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputFormatError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    rows = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        fields = line.split(separator) if line.strip() else []
        if not fields:
            continue
        if len(fields) < min_columns:
            raise InputFormatError(f"{path}:{lineno}: expected at least {min_columns} columns, got {len(fields)}")
        rows.append(fields)
    return rows


def _numbers(path: Path, rows: list[list[str]], columns: list[int]) -> np.ndarray:
    """(N, len(columns)) float64 of the given columns; an InputFormatError names the first bad line."""
    try:
        return np.array([[float(r[c]) for c in columns] for r in rows], np.float64).reshape(-1, len(columns))
    except ValueError:
        for lineno, r in enumerate(rows, start=1):
            for c in columns:
                try:
                    float(r[c])
                except ValueError:
                    raise InputFormatError(f"{path}: row {lineno}: column {c + 1} is not a number: {r[c]!r}") from None
        raise


def _mot_rows(frame0: np.ndarray, ids: np.ndarray, x1y1x2y2: np.ndarray, score: np.ndarray) -> MotRows:
    """MotRows from 0-based frames and corner boxes; class and visibility unknown (-1)."""
    n = len(frame0)
    return MotRows(
        frame=frame0.astype(np.int64) + 1,
        ids=ids.astype(np.int64),
        xywh=np.concatenate([x1y1x2y2[:, :2], x1y1x2y2[:, 2:] - x1y1x2y2[:, :2]], axis=1),
        score=score.astype(np.float64),
        cls=np.full(n, -1, np.int64),
        visibility=np.full(n, -1.0),
    )


def read_kitti_labels(
    path: Path, target: str = KITTI_CAR, distractor_types: tuple[str, ...] = KITTI_CAR_DISTRACTORS
) -> tuple[MotRows, MotRows]:
    """(gt, distractors) of one KITTI label_02 sequence file.

    gt: the ``target`` boxes (default Car) with their track ids, score 1 (considered), frames 1-based.
    distractors: the ``distractor_types`` boxes (default Van and DontCare; DontCare has id -1), score 0.
    Other types (Pedestrian, Truck, ...) are left out of both: a car tracker firing on them is wrong.
    """
    rows = _read_table(path, None, 10)
    values = _numbers(path, rows, [0, 1, 6, 7, 8, 9])
    types = np.array([r[2] for r in rows], dtype=object)
    if len(values) and values[:, 0].min() < 0:
        raise InputFormatError(f"{path}: negative frame number {int(values[:, 0].min())}")
    is_target = types == target
    is_distractor = np.isin(types, distractor_types)
    gt = _mot_rows(values[is_target, 0], values[is_target, 1], values[is_target, 2:], np.ones(is_target.sum()))
    distractors = _mot_rows(
        values[is_distractor, 0], values[is_distractor, 1], values[is_distractor, 2:], np.zeros(is_distractor.sum())
    )
    return gt, distractors


def read_pointrcnn_detections(path: Path, as_probability: bool = True) -> MotRows:
    """Car detections of one PointRCNN file as MotRows (ids -1, frames 1-based).

    as_probability: turn the score logit into a probability in (0, 1) with the logistic function, so that a
    detection confidence threshold (0.5 in paper 5.1) means the same as for our detector; False keeps the
    raw logit (AB3DMOT's thresholds are on logits). The order of detections by score is the same either way.
    """
    rows = _read_table(path, ",", 7)
    values = _numbers(path, rows, [0, 1, 2, 3, 4, 5, 6])
    values = values[values[:, 1] == POINTRCNN_CAR]
    if len(values) and values[:, 0].min() < 0:
        raise InputFormatError(f"{path}: negative frame number {int(values[:, 0].min())}")
    score = values[:, 6]
    if as_probability:
        score = 1.0 / (1.0 + np.exp(-score))
    return _mot_rows(values[:, 0], np.full(len(values), -1), values[:, 2:6], score)
