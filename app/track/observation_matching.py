"""Observation-centric association for batch counting (``[tracker] association = "observation"``).

DeepSORT's cascade lets a confirmed track that has been lost for many frames come back only through a
Mahalanobis gate around a constant-velocity guess that widens every frame; on real vehicle data most identity
switches happen there. This association follows ByteTrack (Zhang et al. 2022) and OC-SORT (Cao et al. 2023)
instead, in four Hungarian stages on what the previous stages left:

1. confirmed tracks x high-confidence detections on ``1 - IoU`` with the predicted box (fused with the cosine
   distance of eq. 13-16 when an embedder is on: both terms divided by their gates, weighted by ``z``);
2. confirmed tracks still free x low-confidence detections (``low_conf <= conf < min_conf``) on IoU with the
   predicted box: a vehicle partly hidden keeps its track instead of ending it (ByteTrack's second pass);
3. recovery: confirmed tracks still free x high-confidence detections on IoU with the track's *last observed*
   box, which does not drift as a coasting prediction does (OC-SORT's observation-centric recovery); a parked
   vehicle that reappears after a bus passed is found where it was;
4. tentative tracks x high-confidence detections on IoU with the predicted box.

:class:`app.track.association.ObservationCentric` then gives tracks still free a reach stage, and the tracker
starts tracks from the high-confidence detections left; low-confidence ones never start a track.
"""

from __future__ import annotations

import numpy as np

from app.track.iou_matching import iou_cost
from app.track.linear_assignment import INFEASIBLE, complement, min_cost_matching, pairs

_NO_MATCHES = np.zeros((0, 2), np.int64)


def match_by_observation(
    predicted: np.ndarray,
    observed: np.ndarray | None,
    confirmed: np.ndarray,
    detections: np.ndarray,
    high: np.ndarray,
    max_iou_distance: float,
    low_max_iou_distance: float,
    recovery_iou: float,
    cosine: np.ndarray | None = None,
    max_cosine_distance: float = 1.0,
    z: float = 1.0,
    direction: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Matches (M, 2) ``[track row, detection]`` by track row, unmatched track rows, unmatched detections.

    predicted: (T, 4) each track's predicted box, xyxy pixels. observed: (T, 4) its last matched detection's
    box (None when ``recovery_iou`` is 0). confirmed: (T,) bool. detections: (N, 4) xyxy. high: (N,) bool,
    confidence at or above ``min_conf``. direction: (T, N) cost added in stage 1 (the heading term), or None.
    cosine: (T, N) smallest cosine distances to the tracks' galleries, or None for motion only (stage 1 only
    uses it; a tentative track's gallery holds a few crops at most). recovery_iou: 0 turns stage 3 off.
    """
    n_tracks = len(predicted)
    stages: list[np.ndarray] = []
    free_tracks = np.flatnonzero(confirmed)
    free_high, free_low = np.flatnonzero(high), np.flatnonzero(~high)
    to_predicted = iou_cost(predicted, detections) if n_tracks and len(detections) else None  # once, for 3 stages

    cost = _iou_stage_cost(to_predicted, free_tracks, free_high, max_iou_distance)
    if cosine is not None and cost.size:
        appearance = cosine[free_tracks][:, free_high] / max_cosine_distance
        cost = np.where((cost <= 1.0) & (appearance <= 1.0), z * cost + (1.0 - z) * appearance, INFEASIBLE)
    if direction is not None and cost.size:
        cost = np.where(cost <= 1.0, np.minimum(cost + direction[free_tracks][:, free_high], 1.0), INFEASIBLE)
    free_tracks, free_high = _solve(cost, free_tracks, free_high, stages)

    cost = _iou_stage_cost(to_predicted, free_tracks, free_low, low_max_iou_distance)
    free_tracks, free_low = _solve(cost, free_tracks, free_low, stages)

    if recovery_iou > 0:
        if observed is None:
            raise ValueError("recovery (recovery_iou > 0) needs the tracks' observed boxes")
        to_observed = iou_cost(observed, detections) if n_tracks and len(detections) else None
        cost = _iou_stage_cost(to_observed, free_tracks, free_high, 1.0 - recovery_iou)
        free_tracks, free_high = _solve(cost, free_tracks, free_high, stages)

    tentative = np.flatnonzero(~confirmed)
    cost = _iou_stage_cost(to_predicted, tentative, free_high, max_iou_distance)
    _, free_high = _solve(cost, tentative, free_high, stages)

    matches = np.concatenate(stages) if stages else _NO_MATCHES
    matches = matches[np.argsort(matches[:, 0], kind="stable")]
    unmatched_dets = np.sort(np.concatenate([free_high, free_low]))
    return matches, complement(matches[:, 0], n_tracks), unmatched_dets


def reach_cost(
    boxes: np.ndarray, detections: np.ndarray, reach: float | np.ndarray, max_height_ratio: float = 1.6
) -> np.ndarray:
    """(T, N) centre distance between ``boxes`` (T, 4) and ``detections`` (N, 4), in units of ``reach`` (a
    number, or (T,) one per box) times the larger side of the larger box (feasible at <= 1); pairs whose heights
    differ by more than ``max_height_ratio``, and every pair of a box whose reach is 0, are INFEASIBLE."""
    reach = np.broadcast_to(np.asarray(reach, np.float64), (len(boxes),))[:, None]
    if len(boxes) == 0 or len(detections) == 0:
        return np.full((len(boxes), len(detections)), INFEASIBLE)
    centre_a = (boxes[:, None, :2] + boxes[:, None, 2:]) / 2.0
    centre_b = (detections[None, :, :2] + detections[None, :, 2:]) / 2.0
    ha = np.maximum(boxes[:, 3] - boxes[:, 1], 1.0)[:, None]
    hb = np.maximum(detections[:, 3] - detections[:, 1], 1.0)[None, :]
    wa = np.maximum(boxes[:, 2] - boxes[:, 0], ha[:, 0])[:, None]
    wb = np.maximum(detections[:, 2] - detections[:, 0], hb[0])[None, :]
    size = np.maximum(wa, wb)
    cost = np.linalg.norm(centre_a - centre_b, axis=2) / np.maximum(reach * size, 1e-9)
    ok = (cost <= 1.0) & (reach > 0) & (np.maximum(ha, hb) <= max_height_ratio * np.minimum(ha, hb))
    return np.where(ok, cost, INFEASIBLE)


def _iou_stage_cost(
    iou_distance: np.ndarray | None, rows: np.ndarray, cols: np.ndarray, max_distance: float
) -> np.ndarray:
    """(len(rows), len(cols)) ``(1 - IoU) / max_distance`` (feasible at <= 1), INFEASIBLE beyond the gate.

    iou_distance: (T, N) ``1 - IoU`` of every track box with every detection (None when either is empty)."""
    if rows.size == 0 or cols.size == 0 or iou_distance is None:
        return np.zeros((rows.size, cols.size))
    cost = iou_distance[rows][:, cols] / max(max_distance, 1e-9)
    return np.where(cost <= 1.0, cost, INFEASIBLE)


def _solve(
    cost: np.ndarray, rows: np.ndarray, cols: np.ndarray, stages: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Hungarian on ``cost`` over ``rows`` x ``cols``; appends the matches to ``stages``, returns what is left."""
    if cost.size == 0:
        return rows, cols
    local, free_rows, free_cols = min_cost_matching(cost, 1.0)
    stages.append(pairs(rows[local[:, 0]], cols[local[:, 1]]))
    return rows[free_rows], cols[free_cols]
