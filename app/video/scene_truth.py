"""Exact ground truth of a synthetic scene, computed from the generator's own trajectories.

This is deliberately independent of ``app.analytics``: it is what analytics results are checked against.
Conventions (also written into ``truth.json``):

- anchor: bottom centre of the *unclipped* box, ``((x1 + x2) / 2, y2)``;
- crossing: between two consecutive points of a track the anchor changes side of a line segment and the
  step meets the segment. "Left" is the side on the left walking from a line's first point to its last as
  seen on the image; the first direction name is left -> right. A point exactly on a line counts as its right
  side (the generator nudges anchors off lines and zone edges, so this never decides a count). A track counts
  once per line and direction;
- zone visit: a run of consecutive frames with the anchor inside a polygon; ``enter_s``/``exit_s`` are the
  times of the first and last frame inside, ``dwell_s = exit_s - enter_s``; ``truncated`` when the anchor is
  still inside on the last frame of the video, ``starts_inside`` when it is inside on frame 0;
- movement: the first visit to an origin zone -> the last later visit to a destination zone (a different
  visit), for tracks that have both;
- speed (when the scene's ground positions of the anchors are given): a row's ground speed is the central
  difference of the ground positions of its neighbouring rows (one-sided at a track's ends); a crossing's
  ``speed_kmh`` is that speed interpolated at the crossing point along its step; a track's ``mean_speed_kmh``
  is its ground path length over the time between its first and last row whose unclipped box keeps
  ``EDGE_MARGIN_PX`` from every border of the frame (a clipped box's anchor does not move with the vehicle).
Frames are 0-based source indices (``Frame.index``); times are ``frame / fps`` seconds from the video start.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from app import CLASS_NAMES

BOUNDARY_EPS = 1e-6
NUDGE_PX = 0.01
EDGE_MARGIN_PX = 2.0


def _cross(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """z of (b - a) x (p - a) for points p (M, 2): < 0 left of a->b as seen on the image (y down)."""
    return (b[0] - a[0]) * (p[:, 1] - a[1]) - (b[1] - a[1]) * (p[:, 0] - a[0])


def inside_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(M,) bool: points (M, 2) inside polygon (V, 2) by the even-odd rule."""
    inside = np.zeros(len(points), bool)
    x, y = points[:, 0], points[:, 1]
    for (x0, y0), (x1, y1) in zip(polygon, np.roll(polygon, -1, axis=0)):
        straddles = (y0 > y) != (y1 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= straddles & (x < x_at)
    return inside


def _on_segments(points: np.ndarray, vertices: np.ndarray, closed: bool) -> np.ndarray:
    """(M,) bool: points lying on the polyline (or closed polygon outline) through ``vertices``."""
    ends = np.roll(vertices, -1, axis=0) if closed else vertices[1:]
    on = np.zeros(len(points), bool)
    for a, b in zip(vertices, ends):
        lo, hi = np.minimum(a, b) - BOUNDARY_EPS, np.maximum(a, b) + BOUNDARY_EPS
        within = np.all((points >= lo) & (points <= hi), axis=1)
        on |= within & (np.abs(_cross(a, b, points)) <= BOUNDARY_EPS * max(1.0, float(np.hypot(*(b - a)))))
    return on


def nudge_off_boundaries(xyxy: np.ndarray, zones: dict) -> np.ndarray:
    """Shift boxes whose anchor lies exactly on a line or a zone edge right by 0.01 px, so that no truth
    depends on how a point on a boundary is counted. Returns a new (M, 4) array."""
    xyxy = xyxy.copy()
    shapes = [(np.asarray(z["points"], np.float64), False) for z in zones["lines"]]
    shapes += [(np.asarray(z["points"], np.float64), True) for z in zones["polygons"]]
    for _ in range(3):  # a nudge could land on another boundary; a few rounds settle it
        anchor = np.stack([(xyxy[:, 0] + xyxy[:, 2]) / 2, xyxy[:, 3]], axis=1)
        hit = np.zeros(len(xyxy), bool)
        for vertices, closed in shapes:
            hit |= _on_segments(anchor, vertices, closed)
        if not hit.any():
            break
        xyxy[hit, 0] = np.round(xyxy[hit, 0] + NUDGE_PX, 2)  # stay on the 0.01 px grid of gt.txt
        xyxy[hit, 2] = np.round(xyxy[hit, 2] + NUDGE_PX, 2)
    return xyxy


def _track_starts(track_id: np.ndarray) -> np.ndarray:
    """Row indices where each track's rows begin (rows sorted by track); empty for no rows."""
    return np.flatnonzero(np.diff(track_id, prepend=track_id[:1] - 1))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) row indices, inclusive, of the runs of True in a 1-D mask."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def ground_speeds(track_id: np.ndarray, frame: np.ndarray, ground: np.ndarray, fps: float) -> np.ndarray:
    """(M,) m/s: central differences of ground positions (M, 2) metres within each track (rows sorted by track,
    then frame), one-sided at a track's first and last row, 0 for a track of one row."""
    prev_same = np.r_[False, track_id[1:] == track_id[:-1]]
    next_same = np.r_[track_id[1:] == track_id[:-1], False]
    i = np.arange(len(track_id))
    lo, hi = np.where(prev_same, i - 1, i), np.where(next_same, i + 1, i)
    dt = (frame[hi] - frame[lo]) / fps
    distance = np.hypot(*(ground[hi] - ground[lo]).T)
    return np.where(dt > 0, distance / np.where(dt > 0, dt, 1.0), 0.0)


def mean_track_speeds(
    track_id: np.ndarray, frame: np.ndarray, ground: np.ndarray, inside: np.ndarray, fps: float
) -> dict[int, float]:
    """``{track_id: km/h}``: path length over time between the first and last row with ``inside`` true, for
    tracks with at least two such rows."""
    out = {}
    for start, end in zip(_track_starts(track_id), np.append(_track_starts(track_id)[1:], len(track_id))):
        rows = start + np.flatnonzero(inside[start:end])
        if len(rows) < 2:
            continue
        a, b = rows[0], rows[-1]
        path = np.hypot(*np.diff(ground[a : b + 1], axis=0).T).sum()
        out[int(track_id[start])] = round(float(path / ((frame[b] - frame[a]) / fps) * 3.6), 4)
    return out


def line_crossings(
    track_id: np.ndarray,
    frame: np.ndarray,
    anchor: np.ndarray,
    cls: np.ndarray,
    line: dict,
    fps: float,
    speed: np.ndarray | None = None,
) -> list[dict]:
    """Crossing events of one line: dicts with track_id, line, direction, frame, t_seconds, class, and
    speed_kmh when ``speed`` (M,) m/s per row is given."""
    vertices = np.asarray(line["points"], np.float64)
    same_track = track_id[1:] == track_id[:-1]
    p, q = anchor[:-1], anchor[1:]
    seen: set[tuple[int, str]] = set()
    events = []
    for a, b in zip(vertices[:-1], vertices[1:]):
        d_p, d_q = _cross(a, b, p), _cross(a, b, q)
        changes = same_track & ((d_p < 0) != (d_q < 0))
        with np.errstate(divide="ignore", invalid="ignore"):  # no side change: t is unused
            t = d_p / (d_p - d_q)
            meet = p + t[:, None] * (q - p)
            u = ((meet - a) @ (b - a)) / float((b - a) @ (b - a))
        for k in np.flatnonzero(changes & (u >= 0) & (u <= 1)):
            direction = line["directions"][0] if d_p[k] < 0 else line["directions"][1]
            key = (int(track_id[k + 1]), direction)
            if key in seen:  # once per track, line and direction
                continue
            seen.add(key)
            event = {
                "track_id": key[0],
                "line": line["id"],
                "direction": direction,
                "frame": int(frame[k + 1]),
                "t_seconds": round(frame[k + 1] / fps, 6),
                "class": CLASS_NAMES[cls[k + 1]],
            }
            if speed is not None:
                event["speed_kmh"] = round(float(speed[k] + t[k] * (speed[k + 1] - speed[k])) * 3.6, 4)
            events.append(event)
    return sorted(events, key=lambda e: (e["frame"], e["track_id"]))


def zone_visits(
    track_id: np.ndarray,
    frame: np.ndarray,
    anchor: np.ndarray,
    cls: np.ndarray,
    polygon: dict,
    fps: float,
    frame_count: int,
) -> list[dict]:
    """Visits of one polygon (see the module conventions)."""
    inside = inside_polygon(anchor, np.asarray(polygon["points"], np.float64))
    # A run must not span two tracks: look for runs within each track's rows.
    starts = _track_starts(track_id)
    ends = np.append(starts[1:], len(track_id))
    visits = []
    for start_row, end_row in zip(starts, ends):
        for i, j in _runs(inside[start_row:end_row]):
            f0, f1 = int(frame[start_row + i]), int(frame[start_row + j])
            visits.append(
                {
                    "track_id": int(track_id[start_row]),
                    "zone": polygon["id"],
                    "class": CLASS_NAMES[cls[start_row]],
                    "enter_frame": f0,
                    "exit_frame": f1,
                    "enter_s": round(f0 / fps, 6),
                    "exit_s": round(f1 / fps, 6),
                    "dwell_s": round((f1 - f0) / fps, 6),
                    "truncated": f1 == frame_count - 1,
                    "starts_inside": f0 == 0,
                }
            )
    return visits


def movements(visits: list[dict], zones: dict) -> list[dict]:
    """Per track: first origin visit -> last later destination visit."""
    roles = {z["id"]: set(z.get("roles", ())) for z in zones["polygons"]}
    by_track: dict[int, list[dict]] = {}
    for visit in sorted(visits, key=lambda v: (v["track_id"], v["enter_frame"], v["zone"])):
        by_track.setdefault(visit["track_id"], []).append(visit)
    result = []
    for tid, track_visits in by_track.items():
        origins = [v for v in track_visits if "origin" in roles[v["zone"]]]
        if not origins:
            continue
        origin = origins[0]
        later = [
            v
            for v in track_visits
            if "destination" in roles[v["zone"]] and v is not origin and v["enter_frame"] >= origin["enter_frame"]
        ]
        if not later:
            continue
        dest = max(later, key=lambda v: (v["exit_frame"], v["enter_frame"]))
        result.append(
            {
                "track_id": tid,
                "from": origin["zone"],
                "to": dest["zone"],
                "class": origin["class"],
                "start_s": origin["enter_s"],
                "end_s": dest["exit_s"],
            }
        )
    return result


def scene_truth(
    track_id: np.ndarray,
    frame: np.ndarray,
    xyxy: np.ndarray,
    cls: np.ndarray,
    zones: dict,
    fps: float,
    frame_count: int,
    ground: np.ndarray | None = None,
) -> dict:
    """Counts, crossings, visits, movements (and, with ``ground``, speeds) of tracks given as rows sorted by
    track, then frame.

    track_id, frame, cls: (M,) int. xyxy: (M, 4) unclipped boxes in pixels. zones: the camera-file dict.
    ground: (M, 2) metres, the scene's ground position of each row's anchor, or None for no speeds.
    """
    anchor = np.stack([(xyxy[:, 0] + xyxy[:, 2]) / 2, xyxy[:, 3]], axis=1)
    speed = None if ground is None else ground_speeds(track_id, frame, ground, fps)
    crossings = [e for line in zones["lines"] for e in line_crossings(track_id, frame, anchor, cls, line, fps, speed)]
    visits = [
        v for poly in zones["polygons"] for v in zone_visits(track_id, frame, anchor, cls, poly, fps, frame_count)
    ]
    line_counts = {
        line["id"]: {d: {name: 0 for name in CLASS_NAMES} for d in line["directions"]} for line in zones["lines"]
    }
    for event in crossings:
        line_counts[event["line"]][event["direction"]][event["class"]] += 1
    moves = movements(visits, zones)
    od: dict[str, dict[str, int]] = {}
    for move in moves:
        od.setdefault(move["from"], {}).setdefault(move["to"], 0)
        od[move["from"]][move["to"]] += 1
    dwell_zones = {z["id"] for z in zones["polygons"] if "dwell" in z.get("roles", ())}
    first_rows = _track_starts(track_id)
    per_class = Counter(CLASS_NAMES[c] for c in cls[first_rows])
    speeds = {}
    if ground is not None:
        width, height = zones["frame_size"]
        m = EDGE_MARGIN_PX
        inside = (xyxy[:, 0] > m) & (xyxy[:, 1] > m) & (xyxy[:, 2] < width - m) & (xyxy[:, 3] < height - m)
        speeds = {
            "mean_speed_kmh": {str(k): v for k, v in mean_track_speeds(track_id, frame, ground, inside, fps).items()}
        }
    return {
        "vehicles": {"total": len(first_rows), "per_class": {n: per_class.get(n, 0) for n in CLASS_NAMES}},
        "line_counts": line_counts,
        "line_crossings": crossings,
        "zone_visits": visits,
        "dwell": [v for v in visits if v["zone"] in dwell_zones],
        "movements": moves,
        "od_matrix": od,
        **speeds,
    }
