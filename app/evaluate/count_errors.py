"""Why a line count is wrong: every missed and every extra crossing against the truth, labelled by its cause.

Per line and direction, the truth crossings are matched one to one to the counted crossings of a tracker's output:
a pair may match when the output track overlaps the truth track (IoU >= ``iou_threshold`` in at least one shared
frame, as the identity metrics count overlap) and the two crossings are at most ``frame_tolerance`` frames apart;
among those, the assignment maximises the overlap frames of the matched pairs. What is left is an error.

A missed truth crossing (vehicle ``g``, frame ``f``) gets the first cause that applies:

- ``untracked``: no output track overlaps the vehicle at all.
- ``wrong_direction``: a track of the vehicle counted the line the other way (an unmatched crossing, the track on
  the vehicle within ``frame_tolerance`` frames of it), and the truth has no crossing of the vehicle that way.
- ``entry_dropped``: a track of the vehicle has an entry crossing of the line (see :mod:`app.analytics.crossings`)
  when counted alone, which the dedupe against other tracks dropped.
- ``off_time``: a track of the vehicle counted the line this way (on the vehicle, as above), but more than
  ``frame_tolerance`` frames off.
- ``ended_before_line``: the vehicle's tracks last overlap it before ``f``, or one ended before ``f`` and the next
  began after it (a fragment break at the line, and the later fragment's entry was not counted).
- ``born_past_line``: the vehicle's tracks first overlap it after ``f`` and no entry crossing counted it.
- ``tracked_not_counted``: a track overlaps the vehicle on both sides of ``f`` yet counts nothing (its anchor did
  not get ``min_distance_px`` clear of the line on both sides, or its box is off the vehicle's at the line).

An extra output crossing (track ``p``, frame ``f``) is laid to the vehicle that ``p`` overlaps nearest to ``f``:

- ``false_track``: ``p`` overlaps no vehicle of the truth (nor an ignored one).
- ``ignored_vehicle``: ``p`` overlaps only vehicles the truth does not count (``ignored_points``: KITTI's vans).
- ``left_vehicle``: ``p`` overlaps no vehicle within ``frame_tolerance`` frames of ``f``: its box had left the
  vehicle it followed (a coasting box, or an identity switch across the line).
- ``fragment``: the vehicle's crossing of this line and direction was counted by another track (two fragments
  both counted; for an entry crossing, one the dedupe should have dropped).
- ``off_time``: the vehicle's crossing this way is missed, and this one is more than ``frame_tolerance`` off.
- ``recrossed``: the vehicle crossed this line the other way only, and this very track counted that crossing
  too: the box went back over the line (a U-turn the vehicle did not make).
- ``wrong_direction``: the vehicle crossed this line the other way only (and no other crossing of it by this
  track was matched).
- ``entry_extra``: an entry crossing of a vehicle that did not cross this line (it appeared past it).
- ``not_in_truth``: a plain crossing of a vehicle that did not cross this line in the truth (an identity switch
  carried the track over, or the box wandered across the line).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from app.analytics.crossings import LineCrossings, line_crossings
from app.analytics.zones import CountLine
from app.common.boxes import box_iou
from app.values import TrackPoints, TrackSummary

MISSED_CAUSES = (
    "untracked",
    "wrong_direction",
    "entry_dropped",
    "off_time",
    "ended_before_line",
    "born_past_line",
    "tracked_not_counted",
)
EXTRA_CAUSES = (
    "false_track",
    "ignored_vehicle",
    "left_vehicle",
    "fragment",
    "off_time",
    "recrossed",
    "wrong_direction",
    "entry_extra",
    "not_in_truth",
)


@dataclass(frozen=True)
class CountError:
    """One missed (``kind`` "missed": a truth crossing no output crossing matched) or extra (``kind`` "extra")
    crossing. truth_track / track: the vehicle's truth id and the output track's id (-1 where there is none).
    frame: the crossing's frame (the truth's for a missed one, the output's for an extra one)."""

    line_id: str
    direction: str
    kind: str
    cause: str
    truth_track: int
    track: int
    frame: int


def tally(errors: list[CountError]) -> dict[str, int]:
    """Errors per ``"missed <cause>"`` / ``"extra <cause>"``, every cause listed (zeros included)."""
    counts = Counter(f"{e.kind} {e.cause}" for e in errors)
    keys = [f"missed {c}" for c in MISSED_CAUSES] + [f"extra {c}" for c in EXTRA_CAUSES]
    return {k: counts.get(k, 0) for k in keys}


def _overlap_frames(a: TrackPoints, b: TrackPoints, iou_threshold: float) -> dict[tuple[int, int], np.ndarray]:
    """For each (track of ``a``, track of ``b``) that overlap: the sorted frames where IoU >= ``iou_threshold``."""
    pairs: dict[tuple[int, int], list[int]] = {}
    b_order = np.argsort(b.frame, kind="stable")
    b_frames = b.frame[b_order]
    for f in np.unique(a.frame).tolist():
        ia = np.flatnonzero(a.frame == f)
        lo, hi = np.searchsorted(b_frames, [f, f + 1])
        if hi == lo:
            continue
        ib = b_order[lo:hi]
        ga, gb = np.nonzero(box_iou(a.xyxy[ia].astype(np.float64), b.xyxy[ib].astype(np.float64)) >= iou_threshold)
        for i, j in zip(a.track_id[ia[ga]].tolist(), b.track_id[ib[gb]].tolist()):
            pairs.setdefault((i, j), []).append(f)
    return {k: np.asarray(v, np.int64) for k, v in pairs.items()}


def _keys(c: LineCrossings) -> set[tuple[int, str, str]]:
    return set(zip(c.track_id.tolist(), c.line_id.tolist(), c.direction.tolist()))


def classify_count_errors(
    truth_points: TrackPoints,
    truth: LineCrossings,
    points: TrackPoints,
    lines: list[CountLine] | tuple[CountLine, ...],
    anchor: str = "bottom_center",
    min_distance_px: float = 3.0,
    entry_lookback_s: float = 0.0,
    frame_tolerance: int = 3,
    iou_threshold: float = 0.5,
    ignored_points: TrackPoints | None = None,
) -> list[CountError]:
    """Every missed and extra crossing of ``points`` (a tracker's output, counted here with
    :func:`app.analytics.crossings.line_crossings` and the given rule) against ``truth`` (crossings of the vehicles
    in ``truth_points``, same frame numbering), with its cause (the module docstring says which). Sorted by line,
    direction, kind, frame. ignored_points: vehicles the truth neither counts nor misses (None: none)."""
    counted = line_crossings(points, TrackSummary.from_points(points), lines, anchor, min_distance_px, entry_lookback_s)
    plain = _keys(line_crossings(points, TrackSummary.from_points(points), lines, anchor, min_distance_px, 0.0))
    overlap = _overlap_frames(truth_points, points, iou_threshold)
    ignored = (
        set() if ignored_points is None else {p for _, p in _overlap_frames(ignored_points, points, iou_threshold)}
    )
    tracks_of: dict[int, list[int]] = {}
    vehicles_of: dict[int, list[int]] = {}
    for g, p in overlap:
        tracks_of.setdefault(g, []).append(p)
        vehicles_of.setdefault(p, []).append(g)

    matched_truth: set[int] = set()
    matched_out: set[int] = set()
    matched_pairs: set[tuple[int, str, str, int]] = set()  # (truth track, line, direction, output track)
    for line in lines:
        for direction in line.directions:
            t_idx = np.flatnonzero((truth.line_id == line.id) & (truth.direction == direction))
            o_idx = np.flatnonzero((counted.line_id == line.id) & (counted.direction == direction))
            if not len(t_idx) or not len(o_idx):
                continue
            score = np.zeros((len(t_idx), len(o_idx)))
            for a, t in enumerate(t_idx.tolist()):
                for b, o in enumerate(o_idx.tolist()):
                    shared = overlap.get((int(truth.track_id[t]), int(counted.track_id[o])))
                    if shared is not None and abs(int(truth.frame[t]) - int(counted.frame[o])) <= frame_tolerance:
                        score[a, b] = len(shared)
            rows, cols = linear_sum_assignment(score, maximize=True)
            good = score[rows, cols] > 0
            matched_truth.update(t_idx[rows[good]].tolist())
            matched_out.update(o_idx[cols[good]].tolist())
            matched_pairs.update(
                (int(truth.track_id[t]), line.id, direction, int(counted.track_id[o]))
                for t, o in zip(t_idx[rows[good]].tolist(), o_idx[cols[good]].tolist())
            )

    truth_keys = set(zip(truth.track_id.tolist(), truth.line_id.tolist(), truth.direction.tolist()))
    matched_truth_keys = {(int(truth.track_id[t]), truth.line_id[t], truth.direction[t]) for t in matched_truth}
    counted_keys = _keys(counted)
    unmatched_out = [o for o in range(len(counted)) if o not in matched_out]
    alone: dict[int, set[tuple[int, str, str]]] = {}

    def entry_alone(p: int) -> set[tuple[int, str, str]]:
        if p not in alone:
            mine = points.select(points.track_id == p)
            alone[p] = (
                _keys(
                    line_crossings(
                        mine, TrackSummary.from_points(mine), lines, anchor, min_distance_px, entry_lookback_s
                    )
                )
                if entry_lookback_s > 0
                else set()
            )
        return alone[p]

    vehicle_at: dict[int, tuple[int, int]] = {}  # unmatched output -> (its vehicle, frames from the crossing)
    for o in unmatched_out:
        p, f = int(counted.track_id[o]), int(counted.frame[o])
        gaps = {v: int(np.abs(overlap[(v, p)] - f).min()) for v in vehicles_of.get(p, [])}
        if gaps:
            g = min(gaps, key=lambda v: (gaps[v], -len(overlap[(v, p)])))
            vehicle_at[o] = (g, gaps[g])

    def counted_by(g: int, line_id: str, direction: str) -> bool:
        """Whether an unmatched crossing of this line and direction was counted on vehicle ``g`` (its track
        overlapped ``g`` within ``frame_tolerance`` frames of it)."""
        return any(
            counted.line_id[o] == line_id
            and counted.direction[o] == direction
            and o in vehicle_at
            and vehicle_at[o][0] == g
            and vehicle_at[o][1] <= frame_tolerance
            for o in unmatched_out
        )

    errors = []
    for t in range(len(truth)):
        if t in matched_truth:
            continue
        g, line_id, direction, f = int(truth.track_id[t]), truth.line_id[t], truth.direction[t], int(truth.frame[t])
        tracks = tracks_of.get(g, [])
        other = next(d for ln in lines if ln.id == line_id for d in ln.directions if d != direction)
        if not tracks:
            cause = "untracked"
        elif (g, line_id, other) not in truth_keys and counted_by(g, line_id, other):
            cause = "wrong_direction"
        elif any((p, line_id, direction) in entry_alone(p) - counted_keys for p in tracks):
            cause = "entry_dropped"
        elif counted_by(g, line_id, direction):
            cause = "off_time"
        else:
            spans = [(int(overlap[(g, p)][0]), int(overlap[(g, p)][-1])) for p in tracks]
            if all(first > f for first, _ in spans):
                cause = "born_past_line"
            elif any(first <= f <= last for first, last in spans):
                cause = "tracked_not_counted"
            else:
                cause = "ended_before_line"
        errors.append(CountError(line_id, direction, "missed", cause, g, -1, f))

    for o in unmatched_out:
        p, line_id, direction = int(counted.track_id[o]), counted.line_id[o], counted.direction[o]
        f = int(counted.frame[o])
        g, gap = vehicle_at.get(o, (-1, 0))
        other = next(d for ln in lines if ln.id == line_id for d in ln.directions if d != direction)
        if g < 0:
            cause = "ignored_vehicle" if p in ignored else "false_track"
        elif gap > frame_tolerance:
            cause = "left_vehicle"
        elif (g, line_id, direction) in matched_truth_keys:
            cause = "fragment"
        elif (g, line_id, direction) in truth_keys:
            cause = "off_time"
        elif (g, line_id, other) in truth_keys:
            cause = "recrossed" if (g, line_id, other, p) in matched_pairs else "wrong_direction"
        elif (p, line_id, direction) not in plain:
            cause = "entry_extra"
        else:
            cause = "not_in_truth"
        errors.append(CountError(line_id, direction, "extra", cause, g, p, f))
    return sorted(errors, key=lambda e: (e.line_id, e.direction, e.kind, e.frame))
