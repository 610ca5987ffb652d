"""Batch refinement of a whole video's tracks: link fragments of one vehicle, then fill gaps by interpolation.

The nightly job knows the whole video before it stores anything, so it can correct what an online tracker had
to decide frame by frame. A vehicle hidden for a second, or whose box changed shape (a pickup whose box shrank to
its cab), ends one track and starts another; counted on a line, that is one vehicle twice or a crossing lost.

Linking. Fragment A can continue as fragment B when B starts after A ends, within ``link_max_gap_s``, and the
two agree across the gap: A's last box carried forward at A's final velocity and B's first box carried back at
B's initial velocity (a fragment of one point, which has none, borrows the other's) each land within
``link_max_distance`` box heights of the other's box (the cost is the mean of the two misses, in box heights),
their heights differ by at most a factor of 2, they do not head opposite ways (both seen for a second and moving,
see :data:`_REVERSAL_MIN_SPEED`: a vehicle leaving at a frame edge and another entering there), and, when appearance
features are given, their cosine distance is at most ``max_cosine_distance``. A class disagreement adds 0.5 to
the cost. Pairs are taken cheapest first, each end and each start at most once, so chains A -> B -> C form; a
chain keeps the id of its first fragment. A fragment left without a successor because a short one inside its gap
(seen under :data:`_MIDDLE_MAX_S`, on the straight path to the continuation; no batch-birth candidate) took that
continuation first is chained through the short one (:func:`_absorb_middle_fragments`: a vehicle hidden twice, whose
middle piece was too partial to give a velocity the first one's extrapolation meets). Candidates are found by a
binary search over fragment start times, so the work is linear in the number of fragments times the fragments
starting within one gap.

Batch birth (``rescue_min_hits`` > 0). A weak detector finds a vehicle in scattered frames, never often enough
in a row to confirm a track online, so the tracker hands its unconfirmed tracks over as candidate fragments
(negative ids). A candidate that overlaps a confirmed track's box in the same frame is a duplicate and goes; the
others are linked like any fragment. A chain holding a confirmed track keeps its id; a chain of candidates alone
becomes a new track when it has ``rescue_min_hits`` points spanning ``rescue_min_s`` seconds, in at least
``rescue_min_density`` of the frames processed over that span; the rest are dropped.

Interpolation. Between two consecutive points of a track, every processed frame in between is filled with a
box interpolated linearly in time, when the gap is one linked between two confirmed fragments or at most
``interpolate_max_gap_s`` long (a candidate's hits are too sparse to fill between: on KITTI that cost 12 MOTA
points). Filled points are flagged ``interpolated`` and carry conf 0 and the class of the point before the gap,
so class votes and mean confidences see only real detections.

Windows. A day-long video need not be held whole: the tracker refines in windows (``refine_window_s`` of video,
:class:`app.track.finished.FinishedTracks`). At each window's end, :func:`closed_fragments` picks the finished
fragments that nothing still to come can touch: none can be linked to a track still alive or to one starting later,
none is a candidate whose duplicates are not all known, and the same holds for every fragment the linking could join
them to. Those are refined now (:func:`refine_tracks` with ``number_born=False``) and handed on; the rest carry over
into the next window. Linking is a greedy choice over the gated pairs, and a pair's fate depends only on the pairs
of its own connected group of fragments, taken in the same order; so the windows give the very points of one pass
over the whole video. The one thing that needs the whole video is the id of a chain born in batch (after every
confirmed id, in order of start): such chains keep their first candidate's negative id until the video ends, when
:func:`number_born_chains` numbers them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from app.common.boxes import box_iou
from app.common.trajectories import end_velocities
from app.config import RefinementConfig
from app.values import TrackPoints

_VELOCITY_WINDOW_S = 1.0
"""Velocity at a fragment's end (start): fitted over its points within this many seconds of it."""
_CLASS_PENALTY = 0.5
_MAX_HEIGHT_RATIO = 2.0
_MIDDLE_MAX_S = 1.0
"""A fragment inside another's gap is absorbed into their chain (:func:`_absorb_middle_fragments`) when shorter."""
_REVERSAL_MIN_SPEED = 0.5
"""Box heights per second both fragments must move at, each seen for :data:`_VELOCITY_WINDOW_S` at least, for a
pair heading opposite ways to be refused: a vehicle does not reverse across a gap, while a standing one's jitter,
or a short fragment's, points anywhere."""


@dataclass(frozen=True)
class Fragments:
    """One row per track of a video (F tracks), as refinement needs them.

    track_id: (F,) int64. first/last: (F,) int64 index of the track's first/last point in the points arrays.
    start_t/end_t: (F,) float64 seconds. start_xy/end_xy: (F, 2) box centres, pixels. start_v/end_v: (F, 2)
    centre velocity in pixels per second near the start/end (0 for a single point). start_h/end_h: (F,) box
    heights. cls: (F,) int64 class of the last point. start_cls: (F,) class of the first point.
    """

    track_id: np.ndarray
    first: np.ndarray
    last: np.ndarray
    start_t: np.ndarray
    end_t: np.ndarray
    start_xy: np.ndarray
    end_xy: np.ndarray
    start_v: np.ndarray
    end_v: np.ndarray
    start_h: np.ndarray
    end_h: np.ndarray
    start_cls: np.ndarray
    end_cls: np.ndarray

    @classmethod
    def of(cls, points: TrackPoints) -> Fragments:
        tid, first, n = np.unique(points.track_id, return_index=True, return_counts=True)
        last = first + n - 1
        centre = (points.xyxy[:, :2] + points.xyxy[:, 2:]) / 2.0
        height = points.xyxy[:, 3] - points.xyxy[:, 1]
        t = points.t_seconds
        return cls(
            track_id=tid,
            first=first,
            last=last,
            start_t=t[first],
            end_t=t[last],
            start_xy=centre[first].astype(np.float64),
            end_xy=centre[last].astype(np.float64),
            start_v=end_velocities(t, centre, first, last, _VELOCITY_WINDOW_S, at_start=True)[0],
            end_v=end_velocities(t, centre, first, last, _VELOCITY_WINDOW_S, at_start=False)[0],
            start_h=height[first].astype(np.float64),
            end_h=height[last].astype(np.float64),
            start_cls=points.cls[first],
            end_cls=points.cls[last],
        )


@dataclass(frozen=True)
class FragmentFeatures:
    """What the linking knows of the fragments' appearance: ``by_track`` maps a track_id to its (D,)
    L2-normalised mean appearance; two fragments link only within ``max_cosine_distance`` of each other (a
    fragment without a feature agrees with every other)."""

    by_track: dict[int, np.ndarray]
    max_cosine_distance: float


def refine_tracks(
    points: TrackPoints,
    processed_frames: np.ndarray,
    processed_t: np.ndarray,
    config: RefinementConfig,
    features: FragmentFeatures | None = None,
    number_born: bool = True,
) -> TrackPoints:
    """Linked and gap-filled points (sorted by track_id, frame) of one video's ``points``.

    processed_frames: (P,) ascending 0-based frame indices the tracker saw; processed_t: (P,) their seconds.
    config: the linking, interpolation and batch-birth settings (``enabled`` and ``window_s`` are the
    tracker's). features: the fragments' appearance, or None (motion only). Points with a negative track_id are
    candidates (tracks the online pass never confirmed): linked into a chain with a track they continue it; a
    chain of candidates alone is kept, under a new id, when it has ``rescue_min_hits`` points (at least 1)
    spanning ``rescue_min_s`` seconds, in at least ``rescue_min_density`` of the processed frames over that
    span; other candidates are dropped. With ``number_born`` False (a window of the video, see the module doc),
    a chain born in batch keeps the negative id of its first candidate, for :func:`number_born_chains` to
    number when the video ends.
    """
    if len(points) == 0:
        return points
    first_born_id = max(int(points.track_id.max()), 0) + 1
    points = without_duplicates(points)
    fragments = Fragments.of(points)
    successor = link_fragments(fragments, config.link_max_gap_s, config.link_max_distance, features)
    chain_id = _supported_chain_ids(
        fragments,
        _chain_roots(fragments.track_id, successor),
        max(config.rescue_min_hits, 1),
        config.rescue_min_s,
        config.rescue_min_density,
        processed_t,
    )
    new_id = chain_id[np.searchsorted(fragments.track_id, points.track_id)]
    if not (new_id != 0).all():
        points, new_id = points.select(new_id != 0), new_id[new_id != 0]
    order = np.lexsort((points.frame, new_id))
    origin = points.track_id[order]
    linked = replace(points.select(order), track_id=new_id[order])
    joins = (origin[1:] != origin[:-1]) & (origin[1:] > 0) & (origin[:-1] > 0)  # a candidate's sparse hits: no fill
    refined = interpolate_gaps(
        linked, processed_frames, processed_t, config.interpolate_max_gap_s, config.link_max_gap_s, joins
    )
    return number_born_chains(refined, first_born_id) if number_born else refined


def number_born_chains(points: TrackPoints, first_id: int) -> TrackPoints:
    """``points`` (sorted by track_id, frame) with each chain born in batch (a negative id) numbered from
    ``first_id`` on in order of its first point (ties: in order of id), sorted again by (track_id, frame)."""
    born = points.track_id < 0
    if not born.any():
        return points
    ids, first = np.unique(points.track_id[born], return_index=True)
    start = points.t_seconds[born][first]
    rank = np.empty(len(ids), np.int64)
    rank[np.argsort(start, kind="stable")] = np.arange(len(ids))
    track_id = points.track_id.copy()
    track_id[born] = first_id + rank[np.searchsorted(ids, points.track_id[born])]
    return TrackPoints.concatenate([replace(points, track_id=track_id)])


def closed_fragments(
    points: TrackPoints,
    now_t: float,
    live_start: np.ndarray,
    live_last: np.ndarray,
    tentative_start: np.ndarray,
    config: RefinementConfig,
    features: FragmentFeatures | None = None,
) -> np.ndarray:
    """The track ids among finished ``points`` (sorted by track_id, frame) that can be refined now: nothing
    after ``now_t`` (the last frame the tracker saw) can change what the refinement does with them.

    live_start/live_last: (L,) seconds of the first/last point of each track still alive; tentative_start: those
    of the live tracks not yet confirmed (they may still become candidates, or tracks). A fragment stays open
    when it ends within ``link_max_gap_s`` of ``now_t`` or of a live track's start, when it starts within that
    of a live track's last point, or when it ends after a tentative track started (a candidate's duplicates
    may still come, a track may still be a candidate's duplicate); and so does every fragment the gated pairs
    of :func:`link_fragments` join it to.
    """
    if len(points) == 0:
        return np.zeros(0, np.int64)
    fragments = Fragments.of(points)
    gap, eps = config.link_max_gap_s, 1e-6
    live_start, live_last = np.sort(live_start), np.sort(live_last)
    open_ = fragments.end_t + gap >= now_t - eps
    open_ |= np.searchsorted(live_start, fragments.end_t - eps) < np.searchsorted(
        live_start, fragments.end_t + gap + eps, side="right"
    )
    open_ |= np.searchsorted(live_last, fragments.start_t - gap - eps) < np.searchsorted(
        live_last, fragments.start_t + eps, side="right"
    )
    if len(tentative_start):
        open_ |= fragments.end_t >= tentative_start.min() - eps
    a, b, ok, _ = _gated_pairs(fragments, gap, config.link_max_distance, features)
    n = len(fragments.track_id)
    graph = coo_matrix((np.ones(int(ok.sum())), (a[ok], b[ok])), shape=(n, n))
    _, group = connected_components(graph, directed=False)
    open_groups = np.zeros(group.max() + 1, bool)
    open_groups[group[open_]] = True
    return fragments.track_id[~open_groups[group]]


def link_fragments(
    fragments: Fragments,
    max_gap_s: float,
    max_distance: float,
    features: FragmentFeatures | None = None,
) -> dict[int, int]:
    """Which fragment continues which: ``{track_id of A: track_id of B}`` (see the module doc)."""
    a, b, ok, cost = _gated_pairs(fragments, max_gap_s, max_distance, features)
    pairs = [(int(a[k]), int(b[k])) for k in np.flatnonzero(ok)[np.argsort(cost[ok], kind="stable")]]
    successor: dict[int, int] = {}  # by fragment row
    taken: dict[int, int] = {}
    for ia, ib in pairs:
        if ia not in successor and ib not in taken:
            successor[ia] = ib
            taken[ib] = ia
    _absorb_middle_fragments(fragments, pairs, successor, taken, max_distance)
    ids = fragments.track_id
    return {int(ids[ia]): int(ids[ib]) for ia, ib in successor.items()}


def _absorb_middle_fragments(
    fragments: Fragments,
    pairs: list[tuple[int, int]],
    successor: dict[int, int],
    taken: dict[int, int],
    max_distance: float,
) -> None:
    """Chain A -> B -> C where A was left without a successor because B, a short fragment inside A's gap to C,
    took C first (cheaper), and B lies along the straight path from A's end to C's start: one vehicle, hidden twice,
    whose middle piece was too short or too hidden to give a velocity A's extrapolation meets. pairs: the gated
    (A, C) rows, cheapest first; successor, taken: the links made so far, by row, both ways."""
    for ia, ic in pairs:
        ib = taken.get(ic)
        if ia in successor or ib is None or ib == ia or ib in taken:
            continue
        if min(fragments.track_id[ia], fragments.track_id[ib], fragments.track_id[ic]) < 0:
            continue  # a batch-birth candidate: scattered hits, whose pieces need no second chance
        inside = fragments.end_t[ia] < fragments.start_t[ib] and fragments.end_t[ib] < fragments.start_t[ic]
        if not inside or fragments.end_t[ib] - fragments.start_t[ib] >= _MIDDLE_MAX_S:
            continue
        span = fragments.start_t[ic] - fragments.end_t[ia]
        height = max((fragments.end_h[ia] + fragments.start_h[ic]) / 2.0, 1.0)
        on_path = True
        for t, xy in ((fragments.start_t[ib], fragments.start_xy[ib]), (fragments.end_t[ib], fragments.end_xy[ib])):
            w = (t - fragments.end_t[ia]) / span
            expected = (1.0 - w) * fragments.end_xy[ia] + w * fragments.start_xy[ic]
            on_path &= bool(np.linalg.norm(xy - expected) <= max_distance * height)
        if on_path:
            successor[ia] = ib
            taken[ib] = ia


def _gated_pairs(
    fragments: Fragments,
    max_gap_s: float,
    max_distance: float,
    features: FragmentFeatures | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(K,) fragment rows ``a`` and ``b`` of every pair where B starts within ``max_gap_s`` after A ends (by A,
    then by B's start), whether the pair passes the gates (``ok``), and its cost (see the module doc)."""
    order = np.argsort(fragments.start_t, kind="stable")
    starts = fragments.start_t[order]
    lo = np.searchsorted(starts, fragments.end_t, side="right")
    hi = np.searchsorted(starts, fragments.end_t + max_gap_s, side="right")
    a = np.repeat(np.arange(len(lo)), hi - lo)
    if a.size == 0:
        empty = np.zeros(0, np.int64)
        return empty, empty, np.zeros(0, bool), np.zeros(0)
    b = order[np.concatenate([np.arange(i, j) for i, j in zip(lo, hi)])]
    gap = fragments.start_t[b] - fragments.end_t[a]
    height = (fragments.end_h[a] + fragments.start_h[b]) / 2.0
    end_v, start_v = fragments.end_v[a], fragments.start_v[b]
    single_a = (fragments.last[a] == fragments.first[a])[:, None]  # a lone hit has no velocity: borrow the other's
    single_b = (fragments.last[b] == fragments.first[b])[:, None]
    end_v, start_v = np.where(single_a, start_v, end_v), np.where(single_b, end_v, start_v)
    forward = fragments.end_xy[a] + end_v * gap[:, None]
    backward = fragments.start_xy[b] - start_v * gap[:, None]
    miss = (
        np.linalg.norm(forward - fragments.start_xy[b], axis=1) + np.linalg.norm(backward - fragments.end_xy[a], axis=1)
    ) / (2.0 * np.maximum(height, 1.0))
    ratio = np.maximum(fragments.end_h[a], fragments.start_h[b]) / np.maximum(
        np.minimum(fragments.end_h[a], fragments.start_h[b]), 1.0
    )
    floor = _REVERSAL_MIN_SPEED * np.maximum(height, 1.0)
    seen = fragments.end_t - fragments.start_t >= _VELOCITY_WINDOW_S
    reverses = (
        (np.einsum("ij,ij->i", end_v, start_v) < 0)
        & (np.linalg.norm(end_v, axis=1) > floor)
        & (np.linalg.norm(start_v, axis=1) > floor)
        & seen[a]
        & seen[b]
    )
    ok = (miss <= max_distance) & (ratio <= _MAX_HEIGHT_RATIO) & ~reverses
    if features is not None:
        ok &= _appearance_distance(fragments, a, b, features.by_track) <= features.max_cosine_distance
    cost = miss + _CLASS_PENALTY * (fragments.end_cls[a] != fragments.start_cls[b])
    return a, b, ok, cost


def interpolate_gaps(
    points: TrackPoints,
    processed_frames: np.ndarray,
    processed_t: np.ndarray,
    max_gap_s: float,
    linked_max_gap_s: float = 0.0,
    joins: np.ndarray | None = None,
) -> TrackPoints:
    """``points`` with every processed frame inside a gap filled (see the module doc).

    joins: (M - 1,) bool, True where step k -> k + 1 joins two linked fragments (None: no step does); such gaps
    are filled up to ``linked_max_gap_s``, the others up to ``max_gap_s``.
    """
    same = points.track_id[1:] == points.track_id[:-1]
    gap_s = points.t_seconds[1:] - points.t_seconds[:-1]
    lo = np.searchsorted(processed_frames, points.frame[:-1], side="right")
    hi = np.searchsorted(processed_frames, points.frame[1:], side="left")
    limit = np.full(len(gap_s), max_gap_s) if joins is None else np.where(joins, linked_max_gap_s, max_gap_s)
    fill = np.flatnonzero(same & (hi > lo) & (gap_s <= limit + 1e-9))
    if fill.size == 0:
        return points
    step = np.repeat(fill, hi[fill] - lo[fill])
    idx = np.concatenate([np.arange(i, j) for i, j in zip(lo[fill], hi[fill])])
    t = processed_t[idx]
    span = np.maximum(points.t_seconds[step + 1] - points.t_seconds[step], 1e-12)
    w = ((t - points.t_seconds[step]) / span)[:, None]
    xyxy = (1.0 - w) * points.xyxy[step] + w * points.xyxy[step + 1]
    filled = TrackPoints(
        track_id=points.track_id[step],
        frame=processed_frames[idx].astype(np.int64),
        t_seconds=t.astype(np.float64),
        xyxy=xyxy.astype(np.float32),
        conf=np.zeros(len(step), np.float32),
        cls=points.cls[step],
        interpolated=np.ones(len(step), bool),
    )
    return TrackPoints.concatenate([points, filled])


def without_duplicates(points: TrackPoints, also: TrackPoints | None = None, max_iou: float = 0.3) -> TrackPoints:
    """``points`` less the candidate points (track_id < 0) that overlap a confirmed track's box in the same frame
    by more than ``max_iou``: a second, never confirmed track on a vehicle already followed is no vehicle.
    ``also``: confirmed points of further tracks to check against (the live ones, in a window), not returned."""
    candidate = points.track_id < 0
    if not candidate.any():
        return points
    known_frame, known_xyxy = points.frame[~candidate], points.xyxy[~candidate]
    if also is not None:
        known_frame, known_xyxy = np.concatenate([known_frame, also.frame]), np.concatenate([known_xyxy, also.xyxy])
    known = np.argsort(known_frame, kind="stable")
    frames = known_frame[known]
    duplicate = np.zeros(len(points), bool)
    for i in np.flatnonzero(candidate).tolist():
        lo, hi = np.searchsorted(frames, points.frame[i], "left"), np.searchsorted(frames, points.frame[i], "right")
        if hi > lo:
            duplicate[i] = box_iou(points.xyxy[i : i + 1], known_xyxy[known[lo:hi]]).max() > max_iou
    return points.select(~duplicate) if duplicate.any() else points


def _supported_chain_ids(
    fragments: Fragments,
    roots: np.ndarray,
    min_hits: int,
    min_s: float,
    min_density: float,
    processed_t: np.ndarray,
) -> np.ndarray:
    """(F,) the id each fragment ends up with, 0 for a dropped one: a chain with a confirmed track (id > 0) takes
    its smallest id (the first fragment's, when all are confirmed); a chain of candidates alone with ``min_hits``
    points over ``min_s`` seconds, in at least ``min_density`` of the ``processed_t`` frames from its start to
    its end, keeps its first candidate's (negative) id, for :func:`number_born_chains`; the other chains are
    dropped."""
    chains, chain = np.unique(roots, return_inverse=True)
    none = np.iinfo(np.int64).max
    smallest = np.full(len(chains), none, np.int64)
    np.minimum.at(smallest, chain, np.where(fragments.track_id > 0, fragments.track_id, none))
    start = np.full(len(chains), np.inf)
    np.minimum.at(start, chain, fragments.start_t)
    end = np.full(len(chains), -np.inf)
    np.maximum.at(end, chain, fragments.end_t)
    hits = np.bincount(chain, weights=fragments.last - fragments.first + 1, minlength=len(chains))
    ids = np.where(smallest < none, smallest, 0)
    frames = np.searchsorted(processed_t, end, "right") - np.searchsorted(processed_t, start, "left")
    dense = hits >= min_density * np.maximum(frames, 1) - 1e-9
    born = np.flatnonzero((smallest == none) & (hits >= min_hits) & (end - start >= min_s - 1e-9) & dense)
    ids[born] = chains[born]
    return ids[chain]


def _chain_roots(track_id: np.ndarray, successor: dict[int, int]) -> np.ndarray:
    """(F,) the id of the first fragment of each fragment's chain (its own id when it continues nothing)."""
    predecessor = {b: a for a, b in successor.items()}
    out = np.empty(len(track_id), np.int64)
    for i, t in enumerate(track_id.tolist()):
        while t in predecessor:
            t = predecessor[t]
        out[i] = t
    return out


def _appearance_distance(
    fragments: Fragments, a: np.ndarray, b: np.ndarray, features: dict[int, np.ndarray]
) -> np.ndarray:
    """(K,) cosine distance between the mean features of fragments a[k] and b[k] (0 where either has none)."""
    out = np.zeros(len(a))
    for k, (i, j) in enumerate(zip(fragments.track_id[a].tolist(), fragments.track_id[b].tolist())):
        fa, fb = features.get(i), features.get(j)
        if fa is not None and fb is not None:
            out[k] = 1.0 - float(np.dot(fa, fb))
    return out
