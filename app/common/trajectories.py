"""Velocity at either end of each track, for points sorted by track and then by time.

The batch refinement (``app.track.refine``) carries fragments across gaps with it, and the counting rule
(``app.analytics.crossings``) carries a track's start back to a line with it; both fit it the same way.
"""

from __future__ import annotations

import numpy as np


def end_velocities(
    t: np.ndarray, xy: np.ndarray, first: np.ndarray, last: np.ndarray, window_s: float, at_start: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity (F, 2), pixels per second, of F tracks near their first (``at_start``) or last point, and (F,)
    bool whether it could be measured.

    t: (M,) seconds and xy: (M, 2) pixels of the points, sorted by track, then time. first/last: (F,) index of
    each track's first/last point. The velocity is taken between the end point and the track's point farthest
    from it in time within ``window_s``; it is 0, and not measured, when no other point lies at another time there.
    """
    if len(first) == 0:
        return np.zeros((0, 2)), np.zeros(0, bool)
    row = np.repeat(np.arange(len(first)), last - first + 1)
    span = float(t.max() - t.min()) + 2.0 * window_s + 1.0
    key = row * span + (t - t.min())  # ascending within and across tracks
    if at_start:
        end = first
        other = np.minimum(np.searchsorted(key, key[first] + window_s, side="right") - 1, last)
    else:
        end = last
        other = np.maximum(np.searchsorted(key, key[last] - window_s, side="left"), first)
    dt = t[end] - t[other]
    measured = dt != 0
    v = (xy[end] - xy[other]).astype(np.float64) / np.where(measured, dt, 1.0)[:, None]
    return np.where(measured[:, None], v, 0.0), measured
