"""CLEAR-MOT metrics (Bernardin & Stiefelhagen 2008): MOTA, MOTP, ID switches, fragmentations, MT/PT/ML.

Per frame, gt and predictions are matched one-to-one at IoU >= threshold. A gt object keeps the prediction it
was matched to in the previous frame while their IoU stays above the threshold (the pair gets a bonus larger
than any IoU), and the Hungarian assignment maximises total IoU among the rest. Counts follow TrackEval's
definitions exactly:

- IDSW: a gt object matched to a different prediction than the last one it was matched to (any earlier frame).
- Frag: times a gt track resumes being tracked after a gap, i.e. tracked stretches minus one per object
  (a gap in the gt itself, an object leaving and re-entering the view, counts too, as in TrackEval).
- MT / PT / ML: objects tracked in > 80 %, 20-80 %, < 20 % of the frames they appear in.
- MOTA = (TP - FP - IDSW) / (TP + FN); MOTP = mean IoU of matched pairs (higher is better; motmetrics
  reports 1 - this as a distance).

Like TrackEval, a frame with no gt or no prediction at all does not interrupt "tracked in the previous
frame", so it neither breaks the previous-frame bonus nor starts a new fragment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from app.common.boxes import EPS
from app.evaluate.frames import FramePairs

CONTINUITY_BONUS = 1000.0
"""Added to a pair matched in the previous frame; exceeds any sum of IoUs it could be traded against."""


@dataclass(frozen=True)
class ClearCounts:
    """The additive counts of CLEAR-MOT over one or more sequences.

    motp_sum is the IoU summed over the tp matched pairs; everything else is a count.
    """

    tp: int = 0
    fn: int = 0
    fp: int = 0
    idsw: int = 0
    mt: int = 0
    pt: int = 0
    ml: int = 0
    frag: int = 0
    motp_sum: float = 0.0

    @classmethod
    def combine(cls, parts: list[ClearCounts]) -> ClearCounts:
        """Totals over sequences (objects of different sequences are different objects)."""
        fields = cls.__dataclass_fields__
        return cls(**{f: sum(getattr(p, f) for p in parts) for f in fields}) if parts else cls()

    def summary(self) -> dict[str, float | int]:
        return {
            "MOTA": (self.tp - self.fp - self.idsw) / max(1, self.tp + self.fn),
            "MOTP": self.motp_sum / max(1, self.tp),
            "CLR_TP": self.tp,
            "CLR_FN": self.fn,
            "CLR_FP": self.fp,
            "IDSW": self.idsw,
            "MT": self.mt,
            "PT": self.pt,
            "ML": self.ml,
            "Frag": self.frag,
        }


def clear_counts(seq: FramePairs, iou_threshold: float = 0.5) -> ClearCounts:
    """CLEAR-MOT counts of one sequence, matching at IoU >= ``iou_threshold``."""
    tp = fn = fp = idsw = 0
    motp_sum = 0.0
    gt_frames = np.zeros(seq.num_gt_ids, np.int64)  # frames each object appears in
    gt_matched_frames = np.zeros(seq.num_gt_ids, np.int64)  # ... and is matched in
    gt_stretches = np.zeros(seq.num_gt_ids, np.int64)  # tracked stretches (fragments + 1)
    # Prediction each object was matched to last time / in the last frame with both gt and predictions.
    # -1 means none; prediction ids are >= 0 after remapping.
    last_match = np.full(seq.num_gt_ids, -1, np.int64)
    prev_frame_match = np.full(seq.num_gt_ids, -1, np.int64)

    for gt_ids, pred_ids, iou in zip(seq.gt_ids, seq.pred_ids, seq.iou):
        if len(gt_ids) == 0:
            fp += len(pred_ids)
            continue
        gt_frames[gt_ids] += 1
        if len(pred_ids) == 0:
            fn += len(gt_ids)
            continue
        score = CONTINUITY_BONUS * (pred_ids[None, :] == prev_frame_match[gt_ids][:, None]) + iou
        score[iou < iou_threshold - EPS] = 0.0
        rows, cols = linear_sum_assignment(-score)
        matched = score[rows, cols] > EPS
        rows, cols = rows[matched], cols[matched]
        matched_gt, matched_pred = gt_ids[rows], pred_ids[cols]

        previous = last_match[matched_gt]
        idsw += int(np.sum((previous >= 0) & (previous != matched_pred)))
        gt_matched_frames[matched_gt] += 1
        was_tracked = prev_frame_match >= 0
        last_match[matched_gt] = matched_pred
        prev_frame_match[:] = -1
        prev_frame_match[matched_gt] = matched_pred
        gt_stretches += ~was_tracked & (prev_frame_match >= 0)

        tp += len(rows)
        fn += len(gt_ids) - len(rows)
        fp += len(pred_ids) - len(rows)
        motp_sum += float(iou[rows, cols].sum())

    present = gt_frames > 0
    tracked_ratio = gt_matched_frames[present] / gt_frames[present]
    mt = int(np.sum(tracked_ratio > 0.8))
    pt = int(np.sum(tracked_ratio >= 0.2)) - mt
    return ClearCounts(
        tp=tp,
        fn=fn,
        fp=fp,
        idsw=idsw,
        mt=mt,
        pt=pt,
        ml=seq.num_gt_ids - mt - pt,
        frag=int(np.sum(gt_stretches[gt_stretches > 0] - 1)),
        motp_sum=motp_sum,
    )
