"""What is scored: ground truth marked 'do not consider' and predictions on distractors leave before matching.

MOTChallenge ground truth marks boxes that must not count (static people, reflections, ...) with a 0 in the
7th column; KITTI marks DontCare regions and has classes (Van for Car) that a tracker is neither rewarded nor
penalised for. A prediction on such a box is neither a true nor a false positive, so it is removed, like
TrackEval's preprocessing: in each frame the predictions are matched by Hungarian assignment at IoU >= 0.5
against *all* gt boxes (scored and ignored together, so a prediction that covers a real object stays to be
scored), and those that land on an ignored box go.

One difference from TrackEval on MOT17: TrackEval removes only predictions matched to distractor *classes*;
a prediction on a zero-marked pedestrian stays and becomes a false positive there. Here a zero-marked box is
treated as a distractor too, which is what the mark means.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from app.common.boxes import EPS, box_iou
from app.common.motfile import MotRows
from app.evaluate.frames import frame_slices, sort_by_frame

DISTRACTOR_IOU = 0.5
"""IoU at which a prediction counts as sitting on a distractor (fixed, as TrackEval, whatever the metric IoU)."""


def split_considered(gt: MotRows) -> tuple[MotRows, MotRows]:
    """(scored, ignored) gt rows: a 0 in the 7th column ('consider' flag) means ignored."""
    consider = gt.score != 0
    return gt.select(consider), gt.select(~consider)


def concat_rows(parts: list[MotRows]) -> MotRows:
    """Rows of several MotRows one after the other."""
    return MotRows(
        *(
            np.concatenate([getattr(p, f) for p in parts])
            for f in ("frame", "ids", "xywh", "score", "cls", "visibility")
        )
    )


def remove_distractor_matches(pred: MotRows, gt: MotRows, ignored: MotRows) -> MotRows:
    """``pred`` without the predictions that the per-frame assignment puts on an ``ignored`` box.

    pred: (P rows) predictions. gt: (G rows) scored ground truth. ignored: (D rows) ignored gt and distractors.
    Returns the kept predictions, in their original order.
    """
    if len(ignored) == 0 or len(pred) == 0:
        return pred
    # Only frames holding a distractor can lose predictions; the others need no assignment at all.
    frames = np.intersect1d(ignored.frame, pred.frame)
    order = np.argsort(pred.frame, kind="stable")
    pred_sorted_frame = pred.frame[order]
    pred_xyxy = pred.xyxy[order]
    gt, ignored = sort_by_frame(gt), sort_by_frame(ignored)
    gt_xyxy, ign_xyxy = gt.xyxy, ignored.xyxy
    p0, p1 = frame_slices(pred_sorted_frame, frames)
    g0, g1 = frame_slices(gt.frame, frames)
    d0, d1 = frame_slices(ignored.frame, frames)
    remove = np.zeros(len(pred), bool)
    for a, b, c, d, e, f in zip(p0, p1, g0, g1, d0, d1):
        boxes = np.concatenate([gt_xyxy[c:d], ign_xyxy[e:f]])
        is_ignored = np.arange(len(boxes)) >= d - c
        score = box_iou(boxes, pred_xyxy[a:b])
        score[score < DISTRACTOR_IOU - EPS] = 0.0
        rows, cols = linear_sum_assignment(score, maximize=True)
        hit = (score[rows, cols] > EPS) & is_ignored[rows]
        remove[order[a + cols[hit]]] = True
    return pred.select(~remove)
