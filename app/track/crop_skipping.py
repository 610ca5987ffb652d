"""Crop skipping: which detections of a frame can be matched without an appearance embedding.

Embedding is most of the tracker's cost with a ReID net, and most detections of a road scene are not in doubt:
one vehicle, one predicted box on top of it, nothing else near. For such a pair the appearance term of eq. 16
cannot change the assignment, so the crop need not be embedded. A detection is *unambiguous* when

- exactly one live track's predicted box overlaps it with IoU above ``max_other_iou`` (``reid_skip_other_iou``)
  and that IoU is at least ``min_iou`` (``reid_skip_iou``), and
- that track overlaps no other detection above ``max_other_iou``.

and :class:`app.track.appearance.Appearance` skips it only when that track is confirmed and was matched in the
previous frame. Such a track chooses first in the matching cascade (tracks seen most recently go first), so no lost
track could take the detection from it by appearance; a detection on a tentative or a lost track is embedded,
because there a lost track's appearance match is exactly what recovers an identity after an occlusion (skipping
those raised the id switches on the synthetic clips from 7 to 34, ``tests/benchmarks/reid_cost.py``). It also embeds
the detection when the track has had no new feature for ``reid_refresh_frames`` frames, so galleries follow a
vehicle's changing look. In the cascade an unembedded detection counts as an appearance match (cosine distance 0)
for its track and as no match (distance 1, beyond the gate) for every other confirmed track; the IoU and Mahalanobis
stages are motion only anyway.
"""

from __future__ import annotations

import numpy as np

from app.common.boxes import box_iou as iou


def unambiguous_partners(
    track_boxes: np.ndarray, det_boxes: np.ndarray, min_iou: float, max_other_iou: float
) -> np.ndarray:
    """(N,) int64: for each of N detections (N, 4) the row of the one track (of T predicted boxes (T, 4), all
    ``x1, y1, x2, y2`` pixels) it unambiguously belongs to, or -1 when it is in doubt (see the module doc).

    >>> tracks = np.array([[0, 0, 10, 10], [50, 0, 60, 10], [55, 0, 65, 10]])
    >>> dets = np.array([[1, 0, 11, 10], [52, 0, 62, 10], [200, 0, 210, 10]])
    >>> unambiguous_partners(tracks, dets, min_iou=0.6, max_other_iou=0.1).tolist()
    [0, -1, -1]
    """
    n = len(det_boxes)
    if len(track_boxes) == 0 or n == 0:
        return np.full(n, -1, np.int64)
    overlap = iou(track_boxes, det_boxes)  # (T, N)
    near = overlap > max_other_iou
    best = overlap.argmax(axis=0)  # (N,)
    lone = (near.sum(axis=0) == 1) & (overlap[best, np.arange(n)] >= min_iou) & (near.sum(axis=1)[best] == 1)
    return np.where(lone, best, -1).astype(np.int64)
