"""Ground truth and predictions of one sequence grouped by frame, with their IoU: the input of every metric.

The metrics walk the sequence frame by frame (CLEAR's matching depends on the previous frame), so the grouping
and the IoU matrices are computed once here and shared by CLEAR, identity and HOTA.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.common.boxes import box_iou
from app.common.motfile import MotRows
from app.errors import InputFormatError


@dataclass(frozen=True)
class FramePairs:
    """One sequence, frame by frame, over every frame that has a gt or a predicted box (T frames).

    frames: (T,) int64 1-based frame numbers, increasing.
    gt_ids: T arrays, the t-th (n_t,) int64 gt identities remapped to ``0..num_gt_ids-1``, in file order.
    pred_ids: T arrays, the t-th (m_t,) int64 predicted identities remapped to ``0..num_pred_ids-1``.
    iou: T arrays, the t-th (n_t, m_t) float64 IoU of gt box i with predicted box j.
    num_gt_ids, num_pred_ids: distinct identities in the whole sequence.
    """

    frames: np.ndarray
    gt_ids: tuple[np.ndarray, ...]
    pred_ids: tuple[np.ndarray, ...]
    iou: tuple[np.ndarray, ...]
    num_gt_ids: int
    num_pred_ids: int

    @property
    def num_gt_dets(self) -> int:
        return int(sum(len(g) for g in self.gt_ids))

    @property
    def num_pred_dets(self) -> int:
        return int(sum(len(p) for p in self.pred_ids))

    def all_pairs(self, per_frame: tuple[np.ndarray, ...] | None = None) -> tuple[np.ndarray, ...]:
        """Every (gt box, predicted box) pair of a frame, over all frames, as flat arrays.

        per_frame: T arrays shaped like ``iou`` to flatten alongside (default: ``iou`` itself).
        Returns (gt_id (K,), pred_id (K,), value (K,)) with K = sum of n_t * m_t, frame by frame, row-major.
        """
        values = self.iou if per_frame is None else per_frame
        empty = [np.zeros(0, np.int64)]
        gt = np.concatenate([np.repeat(g, len(p)) for g, p in zip(self.gt_ids, self.pred_ids)] or empty)
        pred = np.concatenate([np.tile(p, len(g)) for g, p in zip(self.gt_ids, self.pred_ids)] or empty)
        value = np.concatenate([v.reshape(-1) for v in values] or [np.zeros(0)])
        return gt.astype(np.int64), pred.astype(np.int64), value


def frame_slices(frame: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where each of ``frames`` starts and ends in ``frame``, which must be sorted.

    frame: (N,) sorted frame numbers of rows. frames: (T,) frames to look up.
    Returns (starts, ends), each (T,) int64, so rows ``starts[t]:ends[t]`` belong to ``frames[t]``.
    """
    return np.searchsorted(frame, frames, "left"), np.searchsorted(frame, frames, "right")


def sort_by_frame(rows: MotRows) -> MotRows:
    """Rows ordered by frame, keeping file order within a frame (it decides ties in the assignments)."""
    return rows.select(np.argsort(rows.frame, kind="stable"))


def _check_unique_ids(rows: MotRows, what: str) -> None:
    """An identity may appear once per frame; twice would make every metric ill-defined."""
    if len(rows) < 2:
        return
    order = np.lexsort((rows.ids, rows.frame))
    frame, ids = rows.frame[order], rows.ids[order]
    dup = np.flatnonzero((frame[1:] == frame[:-1]) & (ids[1:] == ids[:-1]))
    if len(dup):
        i = dup[0]
        raise InputFormatError(
            f"{what}: id {ids[i]} appears {np.sum((frame == frame[i]) & (ids == ids[i]))} times in frame {frame[i]}"
        )


def pair_frames(gt: MotRows, pred: MotRows) -> FramePairs:
    """Group ``gt`` and ``pred`` by frame and compute the IoU of every gt/predicted pair within a frame.

    Both must already be filtered (ignored gt and distractor-matched predictions removed).
    Raises InputFormatError if an identity appears twice in one frame.
    """
    _check_unique_ids(gt, "ground truth")
    _check_unique_ids(pred, "predictions")
    gt, pred = sort_by_frame(gt), sort_by_frame(pred)
    gt_uid, gt_ids = np.unique(gt.ids, return_inverse=True)
    pred_uid, pred_ids = np.unique(pred.ids, return_inverse=True)
    gt_xyxy, pred_xyxy = gt.xyxy, pred.xyxy
    frames = np.union1d(gt.frame, pred.frame).astype(np.int64)
    g0, g1 = frame_slices(gt.frame, frames)
    p0, p1 = frame_slices(pred.frame, frames)
    return FramePairs(
        frames=frames,
        gt_ids=tuple(gt_ids[a:b].reshape(-1) for a, b in zip(g0, g1)),
        pred_ids=tuple(pred_ids[a:b].reshape(-1) for a, b in zip(p0, p1)),
        iou=tuple(box_iou(gt_xyxy[a:b], pred_xyxy[c:d]) for a, b, c, d in zip(g0, g1, p0, p1)),
        num_gt_ids=len(gt_uid),
        num_pred_ids=len(pred_uid),
    )
