"""HOTA (Luiten et al., IJCV 2021): detection, association and localisation accuracy, at 19 IoU thresholds.

For each localisation threshold alpha in 0.05, 0.10, ..., 0.95:

- DetA = TP / (TP + FN + FP), from a per-frame one-to-one matching at IoU >= alpha;
- AssA = mean over the TP pairs c of |TPA(c)| / (|TPA(c)| + |FNA(c)| + |FPA(c)|), i.e. how much of the
  two tracks of c (gt and predicted) are matched to each other;
- HOTA = sqrt(DetA * AssA); LocA = mean IoU of the TP pairs.

The per-frame matching is one Hungarian assignment for all alphas, on IoU times the pair's *global*
alignment score (a soft, whole-sequence Jaccard of the two tracks), so that among overlapping candidates the
pair that is the same identity over the sequence wins; each alpha then keeps the assigned pairs at IoU >= alpha.
The summary reports the means over alphas and HOTA at alpha = 0.5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from app.common.boxes import EPS
from app.evaluate.frames import FramePairs

ALPHAS = np.arange(0.05, 0.99, 0.05)
"""(19,) localisation thresholds 0.05..0.95."""
ALPHA_05 = int(np.argmin(np.abs(ALPHAS - 0.5)))
"""Index of alpha = 0.5 in ALPHAS."""
TINY = 1e-10
"""Floor of LocA's numerator and denominator, so that no match at all gives LocA = 1 (as TrackEval)."""


@dataclass(frozen=True, eq=False)
class HotaCounts:
    """Per-alpha HOTA intermediates of one or more sequences; every array is (19,), one entry per ALPHAS.

    tp, fn, fp: detection counts (float64 holding integers). ass_a: association accuracy (mean over TPs).
    loc_a: mean IoU of TPs. Combining sequences needs exactly these: counts add, ass_a and loc_a average
    weighted by tp.
    """

    tp: np.ndarray
    fn: np.ndarray
    fp: np.ndarray
    ass_a: np.ndarray
    loc_a: np.ndarray

    @classmethod
    def empty(cls) -> HotaCounts:
        zeros = np.zeros(len(ALPHAS))
        return cls(zeros, zeros, zeros, zeros, np.ones(len(ALPHAS)))

    @classmethod
    def combine(cls, parts: list[HotaCounts]) -> HotaCounts:
        """TrackEval's COMBINED: summed counts, TP-weighted AssA and LocA."""
        if not parts:
            return cls.empty()
        tp = np.sum([p.tp for p in parts], axis=0)
        ass_a = np.sum([p.ass_a * p.tp for p in parts], axis=0) / np.maximum(1.0, tp)
        loc_a = np.maximum(TINY, np.sum([p.loc_a * p.tp for p in parts], axis=0)) / np.maximum(TINY, tp)
        fn = np.sum([p.fn for p in parts], axis=0)
        fp = np.sum([p.fp for p in parts], axis=0)
        return cls(tp, fn, fp, ass_a, loc_a)

    @property
    def det_a(self) -> np.ndarray:
        """(19,) detection accuracy per alpha."""
        return self.tp / np.maximum(1.0, self.tp + self.fn + self.fp)

    @property
    def hota(self) -> np.ndarray:
        """(19,) HOTA per alpha."""
        return np.sqrt(self.det_a * self.ass_a)

    def summary(self) -> dict[str, float]:
        return {
            "HOTA": float(self.hota.mean()),
            "DetA": float(self.det_a.mean()),
            "AssA": float(self.ass_a.mean()),
            "LocA": float(self.loc_a.mean()),
            "HOTA@0.5": float(self.hota[ALPHA_05]),
        }


def global_alignment(seq: FramePairs) -> np.ndarray:
    """(G, P) soft Jaccard of every gt track with every predicted track over the sequence.

    Each frame contributes, per pair, its IoU divided by the IoU mass the two boxes share with all others in
    the frame (so a box split over two candidates counts half for each).
    """
    soft = []
    for iou in seq.iou:
        denom = iou.sum(0, keepdims=True) + iou.sum(1, keepdims=True) - iou
        soft.append(np.where(denom > EPS, iou / np.where(denom > EPS, denom, 1.0), 0.0))
    g, p, value = seq.all_pairs(tuple(soft))
    size = seq.num_gt_ids * seq.num_pred_ids
    shared = np.bincount(g * seq.num_pred_ids + p, value, minlength=size).reshape(seq.num_gt_ids, seq.num_pred_ids)
    gt_len, pred_len = track_lengths(seq)
    return shared / (gt_len[:, None] + pred_len[None, :] - shared)


def track_lengths(seq: FramePairs) -> tuple[np.ndarray, np.ndarray]:
    """((G,), (P,)) number of frames each gt and each predicted track has a box in."""
    gt = np.concatenate(seq.gt_ids or (np.zeros(0, np.int64),))
    pred = np.concatenate(seq.pred_ids or (np.zeros(0, np.int64),))
    return (
        np.bincount(gt, minlength=seq.num_gt_ids).astype(np.float64),
        np.bincount(pred, minlength=seq.num_pred_ids).astype(np.float64),
    )


def hota_counts(seq: FramePairs) -> HotaCounts:
    """Per-alpha HOTA intermediates of one sequence."""
    alignment = global_alignment(seq)
    matched_gt, matched_pred, matched_iou = [], [], []
    for gt_ids, pred_ids, iou in zip(seq.gt_ids, seq.pred_ids, seq.iou):
        if len(gt_ids) == 0 or len(pred_ids) == 0:
            continue
        rows, cols = linear_sum_assignment(-(alignment[gt_ids[:, None], pred_ids[None, :]] * iou))
        matched_gt.append(gt_ids[rows])
        matched_pred.append(pred_ids[cols])
        matched_iou.append(iou[rows, cols])
    none = [np.zeros(0, np.int64)]
    g, p = np.concatenate(matched_gt or none), np.concatenate(matched_pred or none)
    iou = np.concatenate(matched_iou or [np.zeros(0)])

    # (19, K): which assigned pairs are true positives at each alpha.
    keep = iou[None, :] >= ALPHAS[:, None] - EPS
    tp = keep.sum(1).astype(np.float64)
    loc_a = np.maximum(TINY, (keep * iou[None, :]).sum(1)) / np.maximum(TINY, tp)

    # (19, G, P): frames in which gt track i and predicted track j are a TP pair, per alpha.
    n_gt, n_pred = seq.num_gt_ids, seq.num_pred_ids
    alpha_idx = np.broadcast_to(np.arange(len(ALPHAS))[:, None], keep.shape)
    flat = (alpha_idx * n_gt + g[None, :]) * n_pred + p[None, :]
    tpa = np.bincount(flat[keep], minlength=len(ALPHAS) * n_gt * n_pred).reshape(len(ALPHAS), n_gt, n_pred)
    gt_len, pred_len = track_lengths(seq)
    # Jaccard of the two tracks of each TP pair: TPA / (TPA + FNA + FPA), averaged over TPs.
    pair_jaccard = tpa / np.maximum(1.0, gt_len[None, :, None] + pred_len[None, None, :] - tpa)
    ass_a = (tpa * pair_jaccard).sum((1, 2)) / np.maximum(1.0, tp)
    return HotaCounts(tp=tp, fn=seq.num_gt_dets - tp, fp=seq.num_pred_dets - tp, ass_a=ass_a, loc_a=loc_a)
