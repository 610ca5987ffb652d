"""Identity metrics (Ristani et al. 2016): IDF1, IDP, IDR from a one-to-one gt-to-prediction track assignment.

Each gt track is assigned to at most one predicted track for the whole sequence, choosing the assignment that
maximises the number of frames in which the two overlap at IoU >= threshold (IDTP). Every other gt box is an
IDFN and every other predicted box an IDFP. This is the same optimum as TrackEval's padded (G+P)x(G+P) cost
matrix: assigning gt i to prediction j costs ``n_i + n_j - 2 * overlap_ij`` there, so minimising total
cost is maximising total overlap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from app.evaluate.frames import FramePairs


@dataclass(frozen=True)
class IdentityCounts:
    """Additive identity counts over one or more sequences."""

    idtp: int = 0
    idfn: int = 0
    idfp: int = 0

    @classmethod
    def combine(cls, parts: list[IdentityCounts]) -> IdentityCounts:
        return cls(sum(p.idtp for p in parts), sum(p.idfn for p in parts), sum(p.idfp for p in parts))

    def summary(self) -> dict[str, float | int]:
        return {
            "IDF1": self.idtp / max(1.0, self.idtp + 0.5 * self.idfp + 0.5 * self.idfn),
            "IDP": self.idtp / max(1, self.idtp + self.idfp),
            "IDR": self.idtp / max(1, self.idtp + self.idfn),
            "IDTP": self.idtp,
            "IDFN": self.idfn,
            "IDFP": self.idfp,
        }


def overlap_counts(seq: FramePairs, iou_threshold: float) -> np.ndarray:
    """(G, P) int64: in how many frames gt track i and predicted track j overlap at IoU >= ``iou_threshold``."""
    g, p, iou = seq.all_pairs()
    hit = iou >= iou_threshold
    flat = np.bincount(g[hit] * seq.num_pred_ids + p[hit], minlength=seq.num_gt_ids * seq.num_pred_ids)
    return flat.reshape(seq.num_gt_ids, seq.num_pred_ids)


def identity_counts(seq: FramePairs, iou_threshold: float = 0.5) -> IdentityCounts:
    """IDTP/IDFN/IDFP of one sequence, a gt and a predicted box agreeing when IoU >= ``iou_threshold``."""
    overlap = overlap_counts(seq, iou_threshold)
    rows, cols = linear_sum_assignment(overlap, maximize=True)
    idtp = int(overlap[rows, cols].sum())
    return IdentityCounts(idtp=idtp, idfn=seq.num_gt_dets - idtp, idfp=seq.num_pred_dets - idtp)
