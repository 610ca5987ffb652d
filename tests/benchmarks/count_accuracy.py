"""Counting accuracy: our tracker presets against BoxMOT's ByteTrack, OC-SORT and BoT-SORT on the same inputs.

    python tests/benchmarks/count_accuracy.py [--only kitti saoyan video2 synthetic lowres moving] [--quick] [--json F]

(It re-runs itself in the benchmarks' virtualenv, see ``bench_env.py``, where BoxMOT is installed.) Prints the
CPU model, flags, torch kernel capability and load average first. Sections:

1. ``kitti``: the 10 KITTI tracking sequences in ``../shared/data/kitti-tracking`` with their PointRCNN 2-D car
   detections (no images, so motion only), at 10 fps and subsampled to 5 fps (every other frame, ground truth
   too). Every tracker gets the same detections, all with probability >= 0.1, and the same confidence split:
   0.731 (PointRCNN logit 1, what ``kitti_tracking.py`` found best) is the high threshold that starts tracks
   (ours ``min_conf``; ByteTrack ``track_thresh``; OC-SORT ``det_thresh``; BoT-SORT ``track_high_thresh`` and
   ``new_track_thresh``), 0.1 the floor of the low-confidence pass (ours ``low_conf``, BoxMOT ``min_conf`` /
   ``track_low_thresh``; the paper preset has no such pass and sees only >= 0.731). BoxMOT gets its
   ``frame_rate`` where it has one, no ReID and no camera-motion compensation (there are no images).
   Scores: HOTA, MOTA, IDF1, IDSW from :mod:`app.evaluate.mot` (Van and DontCare as distractors), ours from
   ``Tracker.finish()`` (the batch output the job stores), BoxMOT's from what its ``update`` returned.
   Line counts: two vertical count lines per sequence at 1/3 and 2/3 of the image width; the truth is the
   number of ground-truth tracks whose anchor (bottom centre) crosses each line per direction, counted by
   :func:`app.analytics.crossings.line_crossings` on the ground truth (plain crossings: no entry rule, the
   tracks are complete); each tracker's output is counted by the same function with the job's analytics
   defaults; the error is the sum of |count - truth| over lines and directions, and ``KITTI rules`` the same
   without the errors KITTI's own evaluation does not score (:func:`kitti_rules_error`: boxes under 25 px high,
   predictions inside DontCare regions or on vans).
2. ``saoyan``: ``traffic-job process`` over the shared saoyan clip with the shared YOLOv5n det file
   (``--detections``) and the camera file in ``../shared/data/counts``, at native, 10 and 5 fps, against the
   hand counts there, for both presets and the video2 rows below.
3. ``video2``: the same over the shared ``vehicle_detection_haarcascades/video2.avi`` (a fixed camera over a
   divided motorway) with its YOLOv5n det file and the camera file ``tests/data/video2.yaml``, against every
   crossing of its two lines labelled by eye (``tests/data/video2_crossings.csv``, see ``tests/data/README.md``),
   per line and direction, with the error in %; and each BoxMOT tracker on the same det file sampled as the job
   samples it (the job's 0.5 / 0.1 split, as for the synthetic scenes), counted by the job's rule. The rows
   ``start 0.3`` start tracks from boxes >= 0.3 (:data:`VIDEO2_LOW_START`), the rows ``one box`` also drop the
   second box of one vehicle before tracking (:data:`DUPLICATE_IOU`); saoyan runs the same rows of ours
   (:data:`CLIP_VARIANTS`). Then the frames of the labelled crossings no counted crossing matched within
   :data:`VIDEO2_TOLERANCE_S`, and of the counted ones left over.
4. ``synthetic``: synthetic scenes (``app.video.synthetic``) at 5, 10 and 25 fps with a weak detector made from
   their ground truth: recall 0.5 (each box kept with probability 0.5), scores uniform in [0.3, 0.95] (a box
   below 0.5 is only usable by a low-confidence pass), 2 px jitter, and 0.5 false boxes a frame; counted on
   the scene's count lines against the scene's exact truth, ours and BoxMOT ByteTrack, each with the job's own
   confidence split (0.5 high, 0.1 low; the KITTI threshold would leave a third of these boxes usable). The row
   ``ours counting+weak`` is the counting preset with the weak-detector recipe of docs/tracking-and-counting.md
   (:data:`WEAK_DETECTOR`, the batch birth of :mod:`app.track.refine`, and here :data:`WEAK_MIN_CONF`); it runs on
   KITTI too, to show what it costs there. The rows ``one box`` (KITTI and synthetic) add :data:`DUPLICATE_IOU` to
   the counting preset and to the recipe; on the synthetic scenes the first also runs starting tracks at 0.3 and
   0.4, the video2 rows' thresholds.

5. ``lowres``: ``traffic-job process`` itself, detecting with the official yolov5n (:data:`LOWRES_WEIGHTS`, float32)
   instead of reading det files, on the two 320 x 240 clips with count truth: video2 (above) and CDnet's highway
   sequence (``../shared/data/cdnet-highway``, written as a 30 fps video; the camera file
   ``tests/data/highway.yaml``, the truth ``tests/data/highway_crossings.csv`` from CDnet's hand-labelled masks,
   see ``tests/data/README.md``), each without and with ``detector.own_size`` (the frame also detected at its own
   size), for the counting preset and the weak-detector recipe with one box, at native, 10 and 5 fps.

6. ``moving``: how the ``moving`` preset was chosen: each setting of :data:`MOVING_GRID` over the counting preset,
   leave-one-sequence-out on KITTI's count errors (about 10 minutes).

The rows ``ours moving`` (``moving`` on the real clips) are the preset for a camera that moves, run in every
section but ``lowres``: KITTI's camera moves, the other sections' cameras do not, and there the rows show what it costs.

Count errors by cause (KITTI and synthetic, every tracker): :func:`app.evaluate.count_errors.classify_count_errors`
matches each truth crossing to an output crossing of the same line and direction within :data:`FRAME_TOLERANCE`
frames whose track overlaps the truth vehicle's (IoU >= 0.5 in a shared frame), and names the cause of each one
left over, missed or extra (KITTI's vans and DontCare regions are the ignored vehicles); the table lists the
nonzero causes. The count error above nets misses against extras per line and direction, so it is at most the
table's ``missed + extra``. The saoyan truth is a count per line, and video2's a frame per crossing, with no
vehicles' boxes to match, so they have no table. KITTI also prints the tracks behind each tracker's counted
crossings (:func:`crossing_profiles`: counted right against ``false_track``, the share touching the image's
border, duration, score), and the count error of every tracker under other counting rules on the same tracks
(:data:`COUNT_RULES`, :func:`counted_under`: none of them the job's); saoyan prints the counting preset's stored
tracks recounted under the same rules.

Tracker speed is given in frames per CPU-second of the update calls (ours: and the batch refinement), the
calling thread's CPU time, which moves far less than wall time when the shared 2-core machine is busy.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from bench_env import ROOT, SHARED, cpu_banner, cpu_facts, reexec_inside  # noqa: E402

HIGH, LOW = 1.0 / (1.0 + math.exp(-1.0)), 0.1
SYNTHETIC_HIGH = 0.5
"""The synthetic scenes use the job's own threshold (``tracker.min_conf``) for every tracker's high split."""
KITTI_FPS = 10
KITTI_IMAGE_HW = (375, 1242)
SEQUENCES = ("0000", "0002", "0003", "0004", "0005", "0007", "0009", "0011", "0017", "0020")
QUICK_SEQUENCES = ("0000", "0002", "0003", "0004", "0017")
BOXMOT = ("bytetrack", "ocsort", "botsort")
FRAME_TOLERANCE = 3
"""How many frames apart a truth and an output crossing may be and still match, at every rate."""
BORDER_PX = 5
"""A track touches the image's border where its first or last box comes within this many pixels of a side
(:func:`_touches_border`)."""
KITTI_MIN_HEIGHT_PX = 25.0
"""KITTI's own evaluation ignores ground truth and predictions less high than this (:func:`kitti_rules_error`)."""
KITTI_DONTCARE_IOA = 0.5
"""... and predictions lying more than this share of their area inside a DontCare region."""


VIDEO2_CLIP = SHARED / "videos" / "vehicle_detection_haarcascades" / "video2.avi"
VIDEO2_ZONES = ROOT / "tests" / "data" / "video2.yaml"
VIDEO2_TRUTH = ROOT / "tests" / "data" / "video2_crossings.csv"
VIDEO2_FPS, VIDEO2_FRAMES = 25, 750
VIDEO2_RATES = ("native", "10", "5")
VIDEO2_TOLERANCE_S = 0.4
"""How far apart (seconds) a labelled and a counted crossing of video2 may be and still match, at every rate."""
VIDEO2_LOW_START = 0.3
"""video2's det file scores many vehicles near the right line 0.25-0.5, below the job's 0.5 that starts a track:
the rows ``start 0.3`` start tracks from boxes >= 0.3 (ours ``min_conf``, BoxMOT's high threshold)."""


LOWRES_WEIGHTS = SHARED / "weights" / "yolov5n-coco" / "yolov5n.pt"
"""The detector of the ``lowres`` section: the official YOLOv5n COCO weights (the det files' model)."""
HIGHWAY_FRAMES = SHARED / "cdnet-highway" / "highway" / "input"
HIGHWAY_ZONES = ROOT / "tests" / "data" / "highway.yaml"
HIGHWAY_TRUTH = ROOT / "tests" / "data" / "highway_crossings.csv"
HIGHWAY_FPS = 30.0
"""CDnet states no frame rate for the highway sequence; 30 fps, as the class benchmark writes it."""
HIGHWAY_FIRST_SCORED = 469
"""0-based frame of ``in000470.jpg``, the first of CDnet's temporal ROI, the part with hand-labelled masks: the
truth (tests/data/README.md) starts there, and crossings counted before it are not scored."""
LOWRES_VARIANTS = ("counting", "counting+weak one box")
"""Our rows of the ``lowres`` section (:data:`CLIP_VARIANTS`): the preset, and the weak-detector recipe with one box."""


WEAK_DETECTOR: dict[str, Any] = {
    "rescue_min_hits": 3,
    "rescue_min_s": 1.0,
    "rescue_min_density": 0.3,
    "tentative_max_gap_s": 0.45,
    "link_max_distance": 2.0,
}
"""The weak-detector recipe (docs/tracking-and-counting.md): the counting preset plus the batch birth."""
WEAK_MIN_CONF = 0.4
"""The recipe also starts tracks from boxes at 0.4 instead of the job's 0.5 (``min_conf``). That is a choice of
the camera's operating point, so it applies where the job's own split does (the synthetic scenes); on KITTI the
recipe row keeps the common 0.731 split of every tracker there."""
DUPLICATE_IOU = 0.7
"""The rows ``one box`` drop the lower-scored of two boxes of one frame overlapping by more than this IoU, whatever
their classes, before tracking (``tracker.duplicate_iou``): video2's det file, made with class-aware NMS, often
gives one vehicle a car and a truck box, and at ``start 0.3`` the second starts a second track."""


def ours_configs(high: float = HIGH) -> dict:
    from app.config import tracker_preset

    paper = tracker_preset("paper").with_keys(min_conf=high)
    counting = tracker_preset("counting").with_keys(min_conf=high, low_conf=LOW)
    return {
        "ours paper (xywh)": paper,
        "ours paper (xyah)": paper.with_keys(kf="xyah"),
        "ours counting (xywh)": counting,
        "ours counting (xyah)": counting.with_keys(kf="xyah"),
        "ours counting+weak": counting.with_keys(**WEAK_DETECTOR),
        "ours counting one box": counting.with_keys(duplicate_iou=DUPLICATE_IOU),
        "ours counting+weak one box": counting.with_keys(**WEAK_DETECTOR, duplicate_iou=DUPLICATE_IOU),
        "ours moving": tracker_preset("moving").with_keys(min_conf=high, low_conf=LOW),
    }


def boxmot_tracker(name: str, fps: int, high: float = HIGH):
    import logging

    import boxmot  # type: ignore[import-not-found]  # only in the bench venv, and it ships no type hints

    if name == "bytetrack":
        tracker = boxmot.ByteTrack(min_conf=LOW, track_thresh=high, frame_rate=fps)
    elif name == "ocsort":
        tracker = boxmot.OcSort(min_conf=LOW, det_thresh=high)
    else:
        tracker = boxmot.BotSort(
            track_high_thresh=high,
            track_low_thresh=LOW,
            new_track_thresh=high,
            frame_rate=fps,
            use_cmc=False,
            use_embeddings=False,
            reid_weights=None,
            det_thresh=high,
        )
    boxmot.utils.logger.setLevel(logging.WARNING)  # boxmot.utils exists once a tracker class was used
    return tracker


def run_ours(config, frames, fps: float):
    """(points, CPU seconds of the update calls and the batch refinement) of our tracker over per-frame
    Detections. CPU time of this thread, not wall time: the 2-core machine is often shared, and CPU time moves
    far less with the load."""
    from app.track.tracker import Tracker

    tracker = Tracker(config)
    start = time.thread_time()
    for i, dets in enumerate(frames):
        tracker.update(dets, i, i / fps)
    points, _ = tracker.finish()
    return points, time.thread_time() - start


def run_boxmot(name: str, frames, fps: int, image: np.ndarray, high: float = HIGH):
    """BoxMOT's per-frame output as TrackPoints (ids shifted to start at 1), and its seconds."""
    from app.values import TrackPoints

    tracker = boxmot_tracker(name, fps, high)
    parts = []
    start = time.thread_time()
    for i, dets in enumerate(frames):
        rows = np.concatenate([dets.xyxy, dets.conf[:, None], np.maximum(dets.cls, 0)[:, None]], axis=1)
        out = tracker.update(rows.astype(np.float32), image)
        if len(out):
            parts.append(
                TrackPoints(
                    out[:, 4].astype(np.int64) + 1,
                    np.full(len(out), i, np.int64),
                    np.full(len(out), i / fps),
                    out[:, :4].astype(np.float32),
                    out[:, 5].astype(np.float32),
                    out[:, 6].astype(np.int64),
                )
            )
    seconds = time.thread_time() - start
    return TrackPoints.concatenate(parts), seconds


def subsample(rows, step: int):
    """MotRows of every ``step``-th frame (1-based frames 1, 1 + step, ...), renumbered 1, 2, ..."""
    from app.common.motfile import MotRows

    keep = (rows.frame - 1) % step == 0
    picked = MotRows(*(getattr(rows, f)[keep] for f in ("frame", "ids", "xywh", "score", "cls", "visibility")))
    return dataclasses.replace(picked, frame=(picked.frame - 1) // step + 1)


def kitti_lines(width: int, height: int):
    """The zones of two vertical count lines at 1/3 and 2/3 of the width."""
    from app.camera_file import parse_zones

    return parse_zones(
        {
            "camera": "kitti",
            "frame_size": [width, height],
            "lines": [
                {
                    "id": f"x{k}",
                    "points": [[width * k / 3, 0], [width * k / 3, height]],
                    "directions": ["leftward", "rightward"],
                }
                for k in (1, 2)
            ],
        }
    )


def count_lines(points, width: int, height: int, entry_lookback_s: float):
    """Crossings (LineCrossings) of two vertical lines at 1/3 and 2/3 of the width."""
    from app.analytics.crossings import line_crossings
    from app.config import AnalyticsConfig
    from app.values import TrackSummary

    zones = kitti_lines(width, height)
    return line_crossings(
        points,
        TrackSummary.from_points(points),
        zones.lines,
        zones.anchor,
        AnalyticsConfig().min_crossing_distance_px,
        entry_lookback_s,
    )


COUNT_RULES = (
    "the job's rule",
    "no entry rule",
    "10 px past the line",
    "tracks of >= 10 points",
    "no short track inside",
    "mean path +-0.3 s",
    "mean path +-0.5 s",
    "line-fit path +-0.5 s",
)
"""Counting rules measured on the same tracks (:func:`counted_under`): the job's, and variants that are not the
job's, to show what each changes for every tracker alike (docs/count-errors.md)."""
SHORT_INSIDE_S = 2.0
"""``no short track inside``: a track that touches no border of the image (:data:`BORDER_PX`) and lasts less than
this is not counted."""


def counted_under(rule: str, points, summary, lines, anchor: str, size: tuple[int, int]):
    """LineCrossings of ``points`` (with their TrackSummary ``summary``) under one of :data:`COUNT_RULES`, the job's
    analytics defaults otherwise; size: the image's (width, height)."""
    from app.analytics.crossings import line_crossings
    from app.config import AnalyticsConfig

    analytics = AnalyticsConfig()
    min_px, entry_s = analytics.min_crossing_distance_px, analytics.entry_lookback_s
    if rule == "no entry rule":
        entry_s = 0.0
    elif rule == "10 px past the line":
        min_px = 10.0
    elif rule == "tracks of >= 10 points":
        points = points.select(np.isin(points.track_id, summary.track_id[summary.n_points >= 10]))
    elif rule == "no short track inside":
        points = points.select(~_short_inside(points, size))
    elif rule.startswith(("mean path", "line-fit path")):
        half_s = float(rule.split("+-")[1].split()[0])
        points = _smoothed(points, half_s, straight=rule.startswith("line-fit"))
    elif rule != "the job's rule":
        raise ValueError(f"unknown counting rule {rule!r}")
    return line_crossings(points, summary, lines, anchor, min_px, entry_s)  # summary: classes, looked up by track


def _track_bounds(points) -> tuple[np.ndarray, np.ndarray]:
    """First and one-past-last row of each track of ``points`` (sorted by track)."""
    starts = np.unique(points.track_id, return_index=True)[1]
    return starts, np.r_[starts[1:], len(points)].astype(int)


def _short_inside(points, size: tuple[int, int]) -> np.ndarray:
    """(M,) bool: the points of tracks whose first and last boxes stay :data:`BORDER_PX` from every side of the
    image and that last less than :data:`SHORT_INSIDE_S`."""
    width, height = size
    out = np.zeros(len(points), bool)
    for a, b in zip(*_track_bounds(points)):
        inside = not _touches_border(points.xyxy[[a, b - 1]], width, height)
        out[a:b] = inside and points.t_seconds[b - 1] - points.t_seconds[a] < SHORT_INSIDE_S
    return out


def _touches_border(ends: np.ndarray, width: int, height: int) -> bool:
    """Whether any of the boxes ``ends`` (K, 4) comes within :data:`BORDER_PX` of the left, top, right or bottom of a
    ``width`` x ``height`` image."""
    near = (ends[:, :2] < BORDER_PX).any() or (ends[:, 2] > width - BORDER_PX).any()
    return bool(near or (ends[:, 3] > height - BORDER_PX).any())


def _smoothed(points, half_s: float, straight: bool):
    """``points`` with each box replaced by the mean of its track's boxes within ``half_s`` seconds (the window
    shrinks at the track's ends), or with ``straight`` by the least-squares straight line in time through them
    evaluated at its own time (no pull at the ends)."""
    xy = points.xyxy.astype(np.float64)
    out = xy.copy()
    for a, b in zip(*_track_bounds(points)):
        t = points.t_seconds[a:b] - points.t_seconds[a]
        lo = np.searchsorted(t, t - half_s - 1e-9, "left")
        hi = np.searchsorted(t, t + half_s + 1e-9, "right")
        n = (hi - lo).astype(np.float64)
        sx = _window_sum(xy[a:b], lo, hi)
        mean_x = sx / n[:, None]
        if not straight:
            out[a:b] = mean_x
            continue
        s1, s2 = _window_sum(t, lo, hi), _window_sum(t * t, lo, hi)
        stx = _window_sum(t[:, None] * xy[a:b], lo, hi)
        spread = n * s2 - s1 * s1
        slope = (n[:, None] * stx - s1[:, None] * sx) / np.where(spread > 1e-12, spread, np.inf)[:, None]
        out[a:b] = mean_x + slope * (t - s1 / n)[:, None]
    return dataclasses.replace(points, xyxy=out.astype(np.float32))


def _window_sum(v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Sum of rows ``lo[i]:hi[i]`` of ``v`` for each i."""
    c = np.concatenate([np.zeros((1, *v.shape[1:])), np.cumsum(v, axis=0)])
    return c[hi] - c[lo]


def format_rules(title: str, errors: dict[str, dict[str, int]]) -> str:
    """One row per counting rule, one column per tracker: the count error under that rule."""
    names = list(errors)
    widths = {n: max(9, len(n.removeprefix("ours ")) + 2) for n in names}
    lines = [title, f"{'counting rule':<24}" + "".join(f"{n.removeprefix('ours '):>{widths[n]}}" for n in names)]
    for rule in COUNT_RULES:
        lines.append(f"{rule:<24}" + "".join(f"{errors[n][rule]:>{widths[n]}d}" for n in names))
    return "\n".join(lines)


def per_line(crossings) -> dict[tuple[str, str], int]:
    """Crossings per (line, direction)."""
    counts: dict[tuple[str, str], int] = {}
    for line, direction in zip(crossings.line_id, crossings.direction):
        counts[(line, direction)] = counts.get((line, direction), 0) + 1
    return counts


def error_causes(truth_points, truth, points, zones, ignored_points=None) -> dict[str, int]:
    """Missed and extra crossings by cause (:func:`count_errors`, tallied)."""
    from app.evaluate.count_errors import tally

    return tally(count_errors(truth_points, truth, points, zones, ignored_points))


def count_errors(truth_points, truth, points, zones, ignored_points=None) -> list:
    """Every missed and extra crossing with its cause (:func:`app.evaluate.count_errors.classify_count_errors`,
    the job's analytics defaults, a tolerance of :data:`FRAME_TOLERANCE` frames)."""
    from app.config import AnalyticsConfig
    from app.evaluate.count_errors import classify_count_errors

    analytics = AnalyticsConfig()
    return classify_count_errors(
        truth_points,
        truth,
        points,
        zones.lines,
        zones.anchor,
        analytics.min_crossing_distance_px,
        analytics.entry_lookback_s,
        FRAME_TOLERANCE,
        ignored_points=ignored_points,
    )


def crossing_profiles(points, found, errors, width: int, height: int) -> list[tuple[str, bool, float, float]]:
    """One (cause, touches the border, duration s, mean score) per counted crossing of ``found``: its extra cause in
    ``errors``, ``"counted right"`` if it has none; whether its track's first or last box comes within
    :data:`BORDER_PX` of a side of the image; the track's duration and its detections' mean score."""
    extra = {(e.track, e.line_id, e.direction, e.frame): e.cause for e in errors if e.kind == "extra"}
    out = []
    for track, line, direction, frame in zip(found.track_id, found.line_id, found.direction, found.frame):
        rows = np.flatnonzero(points.track_id == track)
        border = _touches_border(points.xyxy[rows[[0, -1]]], width, height)
        detected = rows[~np.asarray(points.interpolated[rows], bool)]
        score = float(points.conf[detected].mean()) if len(detected) else 0.0
        duration = float(points.t_seconds[rows[-1]] - points.t_seconds[rows[0]])
        out.append((extra.get((int(track), line, direction, int(frame)), "counted right"), border, duration, score))
    return out


def format_profiles(title: str, profiles: dict[str, list[tuple[str, bool, float, float]]]) -> str:
    """Per tracker, the counted crossings right and those of false tracks: how many, the share whose track touches
    the image's border, and the median duration and mean score of their tracks."""
    lines = [title, f"{'tracker':<28}{'crossings':>22}{'n':>5}{'at border':>11}{'duration s':>12}{'score':>7}"]
    for name, rows in profiles.items():
        for cause in ("counted right", "false_track"):
            mine = [r for r in rows if r[0] == cause]
            if mine:
                border, duration, score = (np.array([r[k] for r in mine], np.float64) for k in (1, 2, 3))
                lines.append(f"{name:<28}{cause:>22}{len(mine):5d}{100 * border.mean():10.0f}%"
                             f"{np.median(duration):12.1f}{np.median(score):7.2f}")  # fmt: skip
    return "\n".join(lines)


def add_causes(total: dict[str, int], part: dict[str, int]) -> None:
    for k, v in part.items():
        total[k] = total.get(k, 0) + v


def format_causes(title: str, causes: dict[str, dict[str, int]]) -> str:
    """One row per cause with a nonzero count, one column per tracker."""
    names = list(causes)
    shown = {n: n.removeprefix("ours ") for n in names}
    widths = {n: max(9, len(shown[n]) + 2) for n in names}
    keys = [k for k in next(iter(causes.values()), {}) if any(causes[n][k] for n in names)]
    width = max([24, *(len(k) + 2 for k in keys)])
    lines = [title, f"{'cause':<{width}}" + "".join(f"{shown[n]:>{widths[n]}}" for n in names)]
    for k in keys:
        lines.append(f"{k:<{width}}" + "".join(f"{causes[n][k]:>{widths[n]}d}" for n in names))
    lines.append(f"{'missed + extra':<{width}}" + "".join(f"{sum(causes[n].values()):>{widths[n]}d}" for n in names))
    return "\n".join(lines)


def count_error(counts: dict, truth: dict) -> int:
    return sum(abs(counts.get(k, 0) - truth.get(k, 0)) for k in set(counts) | set(truth))


def kitti_rules_error(errors: list, truth_points, points, ignored_points) -> int:
    """The count error (sum over lines and directions of abs(count - truth)) after taking out the errors that
    KITTI's own evaluation does not score: a missed crossing whose vehicle's box is under
    :data:`KITTI_MIN_HEIGHT_PX` high there; an extra one whose track's box is under that height, or lies more
    than :data:`KITTI_DONTCARE_IOA` of its area inside a DontCare region (``ignored_points`` of track id -1), or
    that overlaps only vans (the ``ignored_vehicle`` cause). Matched crossings cancel, so per line and direction
    the count is off by its extras less its misses; with nothing taken out this is the plain count error.
    (KITTI also ignores truncated and heavily occluded truth boxes, which the readers here do not keep.)"""
    dontcare = ignored_points.select(ignored_points.track_id == -1)
    off: dict[tuple[str, str], int] = {}
    for error in errors:
        if error.kind == "missed":
            if _height_at(truth_points, error.truth_track, error.frame) < KITTI_MIN_HEIGHT_PX:
                continue
        elif error.cause == "ignored_vehicle" or _kitti_ignores_prediction(points, error, dontcare):
            continue
        key = (error.line_id, error.direction)
        off[key] = off.get(key, 0) + (1 if error.kind == "extra" else -1)
    return sum(abs(v) for v in off.values())


def _box_at(points, track: int, frame: int) -> np.ndarray:
    """The box of ``track`` at its point nearest ``frame``."""
    rows = np.flatnonzero(points.track_id == track)
    return points.xyxy[rows[np.argmin(np.abs(points.frame[rows] - frame))]]


def _height_at(points, track: int, frame: int) -> float:
    box = _box_at(points, track, frame)
    return float(box[3] - box[1])


def _kitti_ignores_prediction(points, error, dontcare) -> bool:
    box = _box_at(points, error.track, error.frame)
    if box[3] - box[1] < KITTI_MIN_HEIGHT_PX:
        return True
    regions = dontcare.xyxy[dontcare.frame == error.frame]
    if not len(regions):
        return False
    low, high = np.maximum(box[:2], regions[:, :2]), np.minimum(box[2:], regions[:, 2:])
    inside = np.prod(np.clip(high - low, 0, None), axis=1) / max(float(np.prod(box[2:] - box[:2])), 1e-9)
    return bool(inside.max() > KITTI_DONTCARE_IOA)


def kitti(quick: bool, which: str = "all") -> dict:
    from app.config import AnalyticsConfig
    from app.evaluate.count_errors import tally
    from app.evaluate.mot import MotCounts, score_sequence
    from app.track.mot_tracking import points_to_rows
    from app.values import TrackSummary

    image = np.zeros((*KITTI_IMAGE_HW, 3), np.uint8)
    zones = kitti_lines(KITTI_IMAGE_HW[1], KITTI_IMAGE_HW[0])
    configs = ours_configs()
    trackers = [*(configs if which != "boxmot" else ()), *(BOXMOT if which != "ours" else ())]
    results = {}
    for fps, step in ((10, 1), (5, 2)):
        counts: dict[str, list[MotCounts]] = {name: [] for name in trackers}
        errors, seconds = dict.fromkeys(trackers, 0), dict.fromkeys(trackers, 0.0)
        under_kitti_rules = dict.fromkeys(trackers, 0)
        causes: dict[str, dict[str, int]] = {name: {} for name in trackers}
        profiles: dict[str, list[tuple[str, bool, float, float]]] = {name: [] for name in trackers}
        rule_errors = {name: dict.fromkeys(COUNT_RULES, 0) for name in trackers}
        truth_total, n_frames = 0, 0
        for seq in QUICK_SEQUENCES if quick else SEQUENCES:
            gt, distractors, frames, gt_points, truth_crossings, ignored = kitti_sequence(seq, step)
            n_frames += len(frames)
            truth = per_line(truth_crossings)
            truth_total += sum(truth.values())
            for name in trackers:
                if name in BOXMOT:
                    points, secs = run_boxmot(name, frames, fps, image)
                else:
                    points, secs = run_ours(configs[name], frames, fps)
                seconds[name] += secs
                counts[name].append(score_sequence(gt, points_to_rows(points), distractors=distractors))
                found = count_lines(points, KITTI_IMAGE_HW[1], KITTI_IMAGE_HW[0], AnalyticsConfig().entry_lookback_s)
                errors[name] += count_error(per_line(found), truth)
                errors_found = count_errors(gt_points, truth_crossings, points, zones, ignored)
                under_kitti_rules[name] += kitti_rules_error(errors_found, gt_points, points, ignored)
                add_causes(causes[name], tally(errors_found))
                profiles[name] += crossing_profiles(points, found, errors_found, KITTI_IMAGE_HW[1], KITTI_IMAGE_HW[0])
                summary = TrackSummary.from_points(points)
                for rule in COUNT_RULES:
                    counted = counted_under(rule, points, summary, zones.lines, zones.anchor, KITTI_IMAGE_HW[::-1])
                    rule_errors[name][rule] += count_error(per_line(counted), truth)
        table: dict[str, dict[str, Any]] = {}
        for name in trackers:
            summary = MotCounts.combine(counts[name]).summary()
            table[name] = {k: float(summary[k]) for k in ("HOTA", "MOTA", "IDF1", "IDSW")}
            table[name].update(
                count_error=errors[name],
                count_error_kitti_rules=under_kitti_rules[name],
                truth=truth_total,
                frames_per_s=n_frames / seconds[name],
                causes=causes[name],
                profiles=profiles[name],
                count_rules=rule_errors[name],
            )
        results[f"{fps} fps"] = table
        print(format_kitti(f"KITTI at {fps} fps ({n_frames} frames)", table), flush=True)
        print(format_causes(f"KITTI at {fps} fps: count errors by cause", causes), flush=True)
        print(format_profiles(f"KITTI at {fps} fps: the tracks of counted crossings", profiles), flush=True)
        print(format_rules(f"KITTI at {fps} fps: count errors under other counting rules", rule_errors), flush=True)
    return results


def kitti_sequence(seq: str, step: int) -> tuple:
    """One KITTI sequence at every ``step``-th frame (10 / step fps): its labels and distractors (MotRows), the
    detections per frame given to every tracker (>= :data:`LOW`, non-empty boxes), the labelled tracks as
    TrackPoints with their plain line crossings (the count truth), and the distractors as TrackPoints."""
    from app.evaluate.kitti import read_kitti_labels, read_pointrcnn_detections
    from app.track.mot_tracking import detections_per_frame
    from app.values import TrackPoints

    data, fps = SHARED / "kitti-tracking", 10 / step
    gt, distractors = read_kitti_labels(data / "label_02" / f"{seq}.txt")
    dets = read_pointrcnn_detections(data / "det_pointrcnn_car" / f"{seq}.txt")
    gt, distractors, dets = subsample(gt, step), subsample(distractors, step), subsample(dets, step)
    n = int(max(gt.frame.max(initial=0), dets.frame.max(initial=0)))
    frames = [
        d.select((d.conf >= LOW) & (d.xyxy[:, 2] > d.xyxy[:, 0]) & (d.xyxy[:, 3] > d.xyxy[:, 1]))
        for d in detections_per_frame(dets, n)
    ]

    def as_points(rows: Any) -> TrackPoints:
        xyxy = np.concatenate([rows.xywh[:, :2], rows.xywh[:, :2] + rows.xywh[:, 2:]], 1).astype(np.float32)
        ones = np.ones(len(rows), np.float32)
        return TrackPoints(rows.ids, rows.frame - 1, (rows.frame - 1) / fps, xyxy, ones, np.zeros(len(rows), np.int64))

    gt_points = as_points(gt)
    gt_points = gt_points.select(np.lexsort((gt_points.frame, gt_points.track_id)))
    truth_crossings = count_lines(gt_points, KITTI_IMAGE_HW[1], KITTI_IMAGE_HW[0], 0.0)  # complete tracks: plain
    return gt, distractors, frames, gt_points, truth_crossings, as_points(distractors)


MOVING_GRID = {
    "crowded_n_init": (5, 6, 7, 8, 9, 10),
    "tentative_max_gap_s": (0.08, 0.15),
    "max_iou_distance": (0.5, 0.6, 0.7),
    "confirm_s": (0.6, 0.8, 1.0),
}
"""The settings of the counting preset's birth the ``moving`` preset was chosen from (``--only moving``)."""


def moving(quick: bool) -> dict:
    """How the ``moving`` preset was chosen: every setting of :data:`MOVING_GRID` over the counting preset, scored by
    KITTI's count error per sequence at 10 and 5 fps; then leave-one-sequence-out, each sequence scored with the
    setting that has the fewest errors (10 plus 5 fps) on the others. ``quick``: two values per key."""
    import itertools

    from app.config import AnalyticsConfig, tracker_preset

    grid = {key: values[-2:] for key, values in MOVING_GRID.items()} if quick else MOVING_GRID
    settings = [dict(zip(grid, values)) for values in itertools.product(*grid.values())]
    base = tracker_preset("counting").with_keys(min_conf=HIGH, low_conf=LOW)
    errors = np.zeros((len(settings), len(SEQUENCES), 2), np.int64)
    for j, seq in enumerate(SEQUENCES):
        for k, step in enumerate((1, 2)):
            _, _, frames, _, truth_crossings, _ = kitti_sequence(seq, step)
            truth = per_line(truth_crossings)
            for i, keys in enumerate(settings):
                points, _ = run_ours(base.with_keys(**keys), frames, 10 / step)
                found = count_lines(points, KITTI_IMAGE_HW[1], KITTI_IMAGE_HW[0], AnalyticsConfig().entry_lookback_s)
                errors[i, j, k] = count_error(per_line(found), truth)
        print(f"  sequence {seq}: {len(settings)} settings scored", flush=True)
    preset = tracker_preset("moving").with_keys(min_conf=HIGH, low_conf=LOW)
    held_out, folds = np.zeros(2, np.int64), []
    lines = ["moving preset, leave-one-sequence-out over the KITTI count errors (10 / 5 fps):"]
    for j, seq in enumerate(SEQUENCES):
        others = errors[:, [o for o in range(len(SEQUENCES)) if o != j], :].sum(axis=(1, 2))
        best = int(np.argmin(others))
        held_out += errors[best, j]
        chosen = base.with_keys(**settings[best])
        is_preset = (chosen.lifecycle, chosen.association) == (preset.lifecycle, preset.association)
        folds.append({"sequence": seq, "setting": settings[best], "errors": errors[best, j].tolist()})
        lines.append(
            f"  held out {seq}: {errors[best, j, 0]} / {errors[best, j, 1]} with {settings[best]}"
            + (" (the moving preset)" if is_preset else "")
        )
    lines.append(f"  held-out total: {held_out[0]} / {held_out[1]}")
    print("\n".join(lines), flush=True)
    return {
        "settings": settings,
        "errors_10_5": errors.sum(axis=1).tolist(),
        "held_out": held_out.tolist(),
        "folds": folds,
    }


def format_kitti(title: str, table: dict) -> str:
    head = f"{'tracker':<28}{'HOTA':>7}{'MOTA':>7}{'IDF1':>7}{'IDSW':>6}{'count err':>11}{'KITTI rules':>12}"
    lines = [title, f"{head}{'frames/CPU-s':>13}"]
    for name, row in table.items():
        lines.append(
            f"{name:<28}{100 * row['HOTA']:7.1f}{100 * row['MOTA']:7.1f}{100 * row['IDF1']:7.1f}"
            f"{int(row['IDSW']):6d}{row['count_error']:>6d}/{row['truth']:<4d}{row['count_error_kitti_rules']:>12d}"
            f"{row['frames_per_s']:13.0f}"
        )
    return "\n".join(lines)


def process_clip(
    videos: Path,
    zones: Path,
    run: Path,
    preset: str,
    rate: str,
    keys: dict[str, float],
    own_size: bool | None = None,
) -> Path:
    """Run ``traffic-job process`` over ``videos`` with their det files (``--detections``) and the camera files in
    ``zones``, at ``rate`` ("native" or fps) with tracker ``preset`` and these ``[tracker]`` keys over it, into a
    new database under ``run``. With ``own_size`` given, the detector runs instead: the official yolov5n
    (:data:`LOWRES_WEIGHTS`) in float32, with ``detector.own_size`` as given."""
    run.mkdir()
    job = run / "job.toml"
    value = '"native"' if rate == "native" else rate
    overrides = "".join(f"{key} = {v}\n" for key, v in keys.items())
    detector, section = ["--detections", str(videos)], ""
    if own_size is not None:
        detector = ["--weights", str(LOWRES_WEIGHTS)]
        section = f'[detector]\nprecision = "float32"\nown_size = {str(own_size).lower()}\n'
    job.write_text(f'[video]\nsample_fps = {value}\n{section}[tracker]\npreset = "{preset}"\n{overrides}')
    db = run / "t.duckdb"
    subprocess.run(
        [sys.executable, "-m", "app", "process", str(videos), "--job", str(job), "--db", str(db)]
        + ["--zones", str(zones), *detector, "--quiet"],
        check=True,
        cwd=ROOT,
    )
    return db


CLIP_VARIANTS: dict[str, tuple[str, dict[str, float]]] = {
    "paper": ("paper", {}),
    "counting": ("counting", {}),
    "moving": ("moving", {}),
    f"counting start {VIDEO2_LOW_START}": ("counting", {"min_conf": VIDEO2_LOW_START}),
    f"counting start {VIDEO2_LOW_START} one box": (
        "counting",
        {"min_conf": VIDEO2_LOW_START, "duplicate_iou": DUPLICATE_IOU},
    ),
    "counting start 0.4 one box": ("counting", {"min_conf": 0.4, "duplicate_iou": DUPLICATE_IOU}),
    "counting+weak one box": (
        "counting",
        {**WEAK_DETECTOR, "min_conf": WEAK_MIN_CONF, "duplicate_iou": DUPLICATE_IOU},
    ),
}
"""Our rows on the real clips (saoyan and video2): name -> (preset, ``[tracker]`` keys over it). The start
thresholds were chosen on video2, so saoyan shows what they do elsewhere."""


def saoyan(quick: bool) -> dict:
    import duckdb

    counts_dir = SHARED / "counts"
    truth = json.loads((counts_dir / "counts.json").read_text())["vehicles_per_line"]
    clip = SHARED / "videos" / "saoyan_vehiclecounting"
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        videos, zones = Path(tmp) / "videos", Path(tmp) / "zones"
        videos.mkdir()
        zones.mkdir()
        (videos / "saoyan_20261212T060000.mp4").symlink_to(clip / "test.mp4")
        (videos / "saoyan_20261212T060000.yolov5n.det.txt").symlink_to(clip / "test.yolov5n.det.txt")
        (zones / "saoyan.yaml").write_text((counts_dir / "saoyan.yaml").read_text())
        rules: dict[str, dict[str, dict[str, int]]] = {rule: {} for rule in COUNT_RULES}
        for name, (preset, keys) in CLIP_VARIANTS.items():
            row = {}
            for rate in ("native", "10", "5"):
                db = process_clip(videos, zones, Path(tmp) / f"{name.replace(' ', '-')}-{rate}", preset, rate, keys)
                con = duckdb.connect(str(db), read_only=True)
                found = dict(
                    con.sql("SELECT line_id, count(DISTINCT track_id) FROM line_crossings GROUP BY 1").fetchall()
                )
                con.close()
                row[rate] = {line: int(found.get(line, 0)) for line in truth}
                if name == "counting":
                    for rule, counted in stored_counts_under_rules(db, counts_dir / "saoyan.yaml").items():
                        rules[rule][rate] = {line: counted.get(line, 0) for line in truth}
            results[name] = row
    lines = ["saoyan (hand counts " + ", ".join(f"{k} {v}" for k, v in truth.items()) + ")"]
    for name, row in results.items():
        lines.append(
            f"  {name:<28}" + "  ".join(f"{rate}: " + "/".join(str(v) for v in c.values()) for rate, c in row.items())
        )
    lines.append("the counting preset's tracks under other counting rules (COUNT_RULES):")
    for rule, row in rules.items():
        lines.append(
            f"  {rule:<28}" + "  ".join(f"{rate}: " + "/".join(str(v) for v in c.values()) for rate, c in row.items())
        )
    print("\n".join(lines), flush=True)
    return {"truth": truth, **results, "counting_rules": rules}


def stored_counts_under_rules(db: Path, camera_file: Path) -> dict[str, dict[str, int]]:
    """Vehicles per line of the one video stored in ``db``, recounted from its stored tracks under each of
    :data:`COUNT_RULES` with the lines of ``camera_file``."""
    from app.camera_file import load_zones
    from app.store import results
    from app.store.database import Database
    from app.store.labels import video_rows

    store = Database(db)
    (video,) = store.run(video_rows)
    points = store.run(results.read_track_points, video["video_id"])
    summary = store.run(results.read_track_summary, video["video_id"])
    zones = load_zones(camera_file)
    out = {}
    for rule in COUNT_RULES:
        counted = counted_under(rule, points, summary, zones.lines, zones.anchor, (video["width"], video["height"]))
        out[rule] = {
            str(line): len(set(counted.track_id[counted.line_id == line].tolist())) for line in set(counted.line_id)
        }
    return out


def read_video2_truth(path: Path = VIDEO2_TRUTH) -> dict[tuple[str, str], list[int]]:
    """The crossings of video2 labelled by eye (:data:`VIDEO2_TRUTH`), or of another clip in that layout: their
    source frames per (line, direction)."""
    truth: dict[tuple[str, str], list[int]] = {}
    with path.open(newline="") as file:
        for row in csv.DictReader(file):
            truth.setdefault((row["line"], row["direction"]), []).append(int(row["frame"]))
    return {key: sorted(frames) for key, frames in truth.items()}


def match_frames(truth: list[int], found: list[int], tolerance: float) -> tuple[list[int], list[int]]:
    """(missed truth frames, extra found frames) of one line and direction: in time order, each truth crossing takes
    the earliest found crossing at most ``tolerance`` frames from it (both lists sorted)."""
    missed, extra = [], []
    i = j = 0
    while i < len(truth) and j < len(found):
        if found[j] < truth[i] - tolerance:
            extra.append(found[j])
            j += 1
        elif found[j] > truth[i] + tolerance:
            missed.append(truth[i])
            i += 1
        else:
            i, j = i + 1, j + 1
    return missed + truth[i:], extra + found[j:]


def video2_boxmot(name: str, rate: str, zones, high: float) -> dict[tuple[str, str], list[int]]:
    """Source frames of the crossings that BoxMOT tracker ``name`` (tracks started from boxes >= ``high``) gives on
    video2's det file sampled at ``rate`` as the job samples it (:func:`app.video.reader.sample_index`), counted
    with the job's analytics defaults."""
    from app.analytics.crossings import line_crossings
    from app.common.motfile import read_mot
    from app.config import AnalyticsConfig
    from app.track.mot_tracking import detections_per_frame
    from app.values import TrackSummary
    from app.video.reader import sample_index

    sample_fps = None if rate == "native" else float(rate)
    frames = detections_per_frame(read_mot(VIDEO2_CLIP.with_suffix(".yolov5n.det.txt")), VIDEO2_FRAMES)
    kept: list[int] = []
    while (index := sample_index(len(kept), VIDEO2_FPS, sample_fps)) < VIDEO2_FRAMES:
        kept.append(index)
    sampled = [frames[i].select(frames[i].conf >= LOW) for i in kept]
    fps = VIDEO2_FPS if sample_fps is None else int(sample_fps)
    points, _ = run_boxmot(name, sampled, fps, np.zeros((240, 320, 3), np.uint8), high)
    analytics = AnalyticsConfig()
    crossings = line_crossings(
        points,
        TrackSummary.from_points(points),
        zones.lines,
        zones.anchor,
        analytics.min_crossing_distance_px,
        analytics.entry_lookback_s,
    )
    found: dict[tuple[str, str], list[int]] = {}
    for line, direction, frame in zip(crossings.line_id, crossings.direction, crossings.frame):
        found.setdefault((line, direction), []).append(kept[min(int(frame), len(kept) - 1)])
    return {key: sorted(frames) for key, frames in found.items()}


def video2(quick: bool) -> dict:
    """Ours (``traffic-job process``: both presets, and the counting preset starting tracks at
    :data:`VIDEO2_LOW_START`) and each BoxMOT tracker (the job's split, and starting at :data:`VIDEO2_LOW_START`)
    on video2's det file at native, 10 and 5 fps, against the crossings labelled by eye, per line and direction."""

    from app.camera_file import load_zones

    truth = read_video2_truth()
    zones = load_zones(VIDEO2_ZONES)
    found: dict[str, dict[str, dict[tuple[str, str], list[int]]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        videos, zones_dir = Path(tmp) / "videos", Path(tmp) / "zones"
        videos.mkdir()
        zones_dir.mkdir()
        (videos / "video2_20070917T120411.avi").symlink_to(VIDEO2_CLIP)
        (videos / "video2_20070917T120411.yolov5n.det.txt").symlink_to(VIDEO2_CLIP.with_suffix(".yolov5n.det.txt"))
        (zones_dir / "video2.yaml").write_text(VIDEO2_ZONES.read_text())
        for variant, (preset, keys) in CLIP_VARIANTS.items():
            name = f"ours {variant}"
            found[name] = {}
            for rate in VIDEO2_RATES:
                run = Path(tmp) / f"{name.replace(' ', '-')}-{rate}"
                db = process_clip(videos, zones_dir, run, preset, rate, keys)
                found[name][rate] = stored_crossing_frames(db)
    for high in (SYNTHETIC_HIGH, VIDEO2_LOW_START):
        for tracker in BOXMOT:
            name = tracker + ("" if high == SYNTHETIC_HIGH else f" start {high}")
            found[name] = {rate: video2_boxmot(tracker, rate, zones, high) for rate in VIDEO2_RATES}
    results = scored_crossings(truth, found, VIDEO2_TOLERANCE_S * VIDEO2_FPS)
    print(format_crossings(results), flush=True)
    return results


def stored_crossing_frames(db: Path, first: int = 0) -> dict[tuple[str, str], list[int]]:
    """The source frames of the crossings stored in ``db`` (from frame ``first`` on), per (line, direction), in
    order."""
    import duckdb

    con = duckdb.connect(str(db), read_only=True)
    rows = con.sql("SELECT line_id, direction, frame FROM line_crossings ORDER BY frame").fetchall()
    con.close()
    per_key: dict[tuple[str, str], list[int]] = {}
    for line, direction, frame in rows:
        if frame >= first:
            per_key.setdefault((line, direction), []).append(int(frame))
    return per_key


def scored_crossings(truth: dict[tuple[str, str], list[int]], found: dict, tolerance: float) -> dict:
    """``found`` (name -> rate -> (line, direction) -> counted frames) against ``truth``: per name, rate and line
    and direction the counts, the error and the frames left unmatched within ``tolerance`` frames; ``truth``
    holds the true counts."""
    results: dict = {"truth": {f"{line} {direction}": len(f) for (line, direction), f in truth.items()}}
    for name, rates in found.items():
        results[name] = {}
        for rate, per_key in rates.items():
            row = {}
            for key in sorted(set(truth) | set(per_key)):
                true, counted = truth.get(key, []), per_key.get(key, [])
                missed, extra = match_frames(true, counted, tolerance)
                row[" ".join(key)] = {
                    "counted": len(counted),
                    "truth": len(true),
                    "error": (len(counted) - len(true)) / len(true) if true else None,
                    "missed_frames": missed,
                    "extra_frames": extra,
                }
            results[name][rate] = row
    return results


def format_crossings(results: dict, title: str = "video2 (labelled by eye: ") -> str:
    """Counted / truth and the error in % per line and direction, one row per tracker and rate; then the frames
    of the crossings left unmatched (missed, extra)."""
    keys = list(results["truth"])
    lines = [
        title + ", ".join(f"{k} {v}" for k, v in results["truth"].items()) + ")",
        f"{'tracker':<28}{'rate':>7}" + "".join(f"{k:>36}" for k in keys),
    ]
    unmatched = []
    for name, rates in results.items():
        if name == "truth":
            continue
        for rate, row in rates.items():
            cells = []
            for key in keys:  # a row has every line and direction of the truth
                cell = row[key]
                cells.append(f"{cell['counted']:>3d}/{cell['truth']:<3d}{100 * cell['error']:+7.1f}%")
            lines.append(f"{name.removeprefix('ours '):<28}{rate:>7}" + "".join(f"{c:>36}" for c in cells))
            for key, cell in row.items():
                if cell["missed_frames"] or cell["extra_frames"]:
                    unmatched.append(
                        f"  {name.removeprefix('ours ')} {rate} {key}: missed {cell['missed_frames']}"
                        f" extra {cell['extra_frames']}"
                    )
    tolerance = f"{VIDEO2_TOLERANCE_S:g} s"
    return "\n".join([*lines, f"crossings unmatched within {tolerance} (source frames):", *unmatched])


def lowres(quick: bool) -> dict:
    """Ours on the two 320 x 240 clips with count truth, video2 and CDnet's highway, detected by ``process``
    itself with the official yolov5n (its 640 letterbox enlarges them), without and with ``detector.own_size``
    (:data:`LOWRES_VARIANTS`, at native, 10 and 5 fps). ``quick``: video2 only."""

    clips = {"video2": (VIDEO2_CLIP, VIDEO2_ZONES, VIDEO2_TRUTH, VIDEO2_FPS, 0)}
    if not quick:
        clips["highway"] = (None, HIGHWAY_ZONES, HIGHWAY_TRUTH, HIGHWAY_FPS, HIGHWAY_FIRST_SCORED)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for clip, (video, zones_file, truth_file, fps, first) in clips.items():
            videos, zones_dir = Path(tmp) / clip / "videos", Path(tmp) / clip / "zones"
            videos.mkdir(parents=True)
            zones_dir.mkdir()
            (zones_dir / zones_file.name).write_text(zones_file.read_text())
            name = videos / f"{zones_file.stem}_20120101T000000.avi"
            if video is None:
                images_to_video(sorted(HIGHWAY_FRAMES.glob("*.jpg")), name, fps)
            else:
                name.symlink_to(video)
            found: dict[str, dict[str, dict[tuple[str, str], list[int]]]] = {}
            for variant in LOWRES_VARIANTS:
                preset, keys = CLIP_VARIANTS[variant]
                for own in (False, True):
                    row = found.setdefault(f"ours {variant}{' own size' if own else ''}", {})
                    for rate in VIDEO2_RATES:
                        run = Path(tmp) / clip / f"{variant.replace(' ', '-')}-{own}-{rate}"
                        db = process_clip(videos, zones_dir, run, preset, rate, keys, own_size=own)
                        row[rate] = stored_crossing_frames(db, first)
            results[clip] = scored_crossings(read_video2_truth(truth_file), found, VIDEO2_TOLERANCE_S * fps)
            print(format_crossings(results[clip], f"{clip} with the detector (truth: "), flush=True)
    return results


def images_to_video(images: list[Path], video: Path, fps: float) -> None:
    """Write an image sequence as a lossless video (FFV1), for ``process``, which reads videos."""
    import cv2

    height, width = cv2.imread(str(images[0])).shape[:2]
    out = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), fps, (width, height))
    try:
        for image in images:
            out.write(cv2.imread(str(image)))
    finally:
        out.release()


def synthetic(quick: bool) -> dict:
    from app.analytics.crossings import line_crossings
    from app.camera_file import load_zones
    from app.common.motfile import read_mot
    from app.config import AnalyticsConfig
    from app.track.mot_tracking import detections_per_frame
    from app.values import TrackSummary
    from app.video.scene import SceneSpec
    from app.video.synthetic import render_scene

    analytics = AnalyticsConfig()
    configs = ours_configs(SYNTHETIC_HIGH)
    names = ("ours paper (xywh)", "ours counting (xywh)", "ours counting+weak", "ours counting one box", "ours moving")
    trackers = {name: configs[name] for name in (*names, "ours counting+weak one box")}
    for name in ("ours counting+weak", "ours counting+weak one box"):
        trackers[name] = trackers[name].with_keys(min_conf=WEAK_MIN_CONF)
    for start in (VIDEO2_LOW_START, 0.4):
        trackers[f"ours counting start {start} one box"] = configs["ours counting one box"].with_keys(min_conf=start)
    results = {}
    seeds = (1,) if quick else (1, 2)
    for fps in (5, 10, 25):
        totals = {name: [0, 0] for name in [*trackers, *BOXMOT]}
        causes: dict[str, dict[str, int]] = {name: {} for name in totals}
        for seed in seeds:
            with tempfile.TemporaryDirectory() as tmp:
                files = render_scene(
                    SceneSpec(fps=fps, duration_s=30.0 if quick else 60.0, seed=seed, width=320, height=180), Path(tmp)
                )
                truth = json.loads(files.truth.read_text())
                zones = load_zones(files.zones)
                gt = read_mot(files.gt)
                frames = weak_detections(
                    detections_per_frame(gt, int(truth["frame_count"])), np.random.default_rng(seed), (320, 180)
                )
                true_count = len(truth["line_crossings"])
                image = np.zeros((180, 320, 3), np.uint8)
                gt_points, truth_crossings = synthetic_truth(gt, truth, fps)
                for name in totals:
                    if name in BOXMOT:
                        points, _ = run_boxmot(name, frames, fps, image, SYNTHETIC_HIGH)
                    else:
                        points, _ = run_ours(trackers[name], frames, fps)
                    summary = TrackSummary.from_points(points)
                    found = line_crossings(
                        points,
                        summary,
                        zones.lines,
                        zones.anchor,
                        analytics.min_crossing_distance_px,
                        analytics.entry_lookback_s,
                    )
                    totals[name][0] += len(found)
                    totals[name][1] += true_count
                    add_causes(causes[name], error_causes(gt_points, truth_crossings, points, zones))
        results[f"{fps} fps"] = {
            name: {"counted": c, "truth": t, "error": (c - t) / max(t, 1), "causes": causes[name]}
            for name, (c, t) in totals.items()
        }
        print(
            f"synthetic weak detector at {fps} fps: "
            + ", ".join(f"{name} {c}/{t} ({100 * (c - t) / max(t, 1):+.1f}%)" for name, (c, t) in totals.items()),
            flush=True,
        )
        print(format_causes(f"synthetic at {fps} fps: count errors by cause", causes), flush=True)
    return results


def synthetic_truth(gt, truth: dict, fps: float):
    """The scene's vehicles as TrackPoints (0-based frames, as the trackers are run) and its exact crossings as
    LineCrossings, for :func:`error_causes`."""
    from app.analytics.crossings import LineCrossings
    from app.values import TrackPoints

    order = np.lexsort((gt.frame, gt.ids))
    points = TrackPoints(
        gt.ids[order],
        gt.frame[order] - 1,
        (gt.frame[order] - 1) / fps,
        gt.xyxy[order].astype(np.float32),
        np.ones(len(gt), np.float32),
        gt.cls[order],
    )
    events = truth["line_crossings"]
    crossings = LineCrossings(
        np.array([e["track_id"] for e in events], np.int64),
        np.array([e["line"] for e in events], object),
        np.array([e["direction"] for e in events], object),
        np.array([e["frame"] for e in events], np.int64),
        np.array([e["t_seconds"] for e in events], np.float64),
        np.zeros(len(events), np.int64),
    )
    return points, crossings


def weak_detections(frames, rng: np.random.Generator, size: tuple[int, int]):
    """Ground-truth boxes through a weak detector: recall 0.5, scores U[0.3, 0.95], 2 px jitter, 0.5 false
    boxes a frame (20-40 px, scores U[0.3, 0.7])."""
    from app.values import Detections

    out = []
    for dets in frames:
        keep = rng.random(len(dets)) < 0.5
        xyxy = dets.xyxy[keep] + rng.normal(0.0, 2.0, (int(keep.sum()), 4)).astype(np.float32)
        conf = rng.uniform(0.3, 0.95, len(xyxy)).astype(np.float32)
        n_false = rng.poisson(0.5)
        wh = rng.uniform(20, 40, (n_false, 2))
        xy = rng.uniform(0, 1, (n_false, 2)) * (np.array(size) - wh)
        false = np.concatenate([xy, xy + wh], axis=1).astype(np.float32)
        frame = Detections(
            np.concatenate([xyxy, false]),
            np.concatenate([conf, rng.uniform(0.3, 0.7, n_false).astype(np.float32)]),
            np.concatenate([dets.cls[keep], np.zeros(n_false, np.int64)]),
        )
        out.append(frame.select((frame.xyxy[:, 2] > frame.xyxy[:, 0] + 1) & (frame.xyxy[:, 3] > frame.xyxy[:, 1] + 1)))
    return out


SECTIONS = {
    "kitti": kitti,
    "saoyan": saoyan,
    "video2": video2,
    "synthetic": synthetic,
    "lowres": lowres,
    "moving": moving,
}


def main() -> int:
    reexec_inside(__file__)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="+", choices=list(SECTIONS), default=list(SECTIONS))
    parser.add_argument(
        "--quick", action="store_true", help="5 KITTI sequences, one 30 s synthetic scene per rate, lowres: video2 only"
    )
    parser.add_argument("--json", type=Path, help="write the results here")
    parser.add_argument("--trackers", choices=("all", "ours", "boxmot"), default="all", help="KITTI rows to run")
    args = parser.parse_args()
    if not (SHARED / "kitti-tracking").is_dir():
        print(f"needs the shared data at {SHARED}", file=sys.stderr)
        return 2
    facts = cpu_facts()
    print(cpu_banner(facts), flush=True)
    results = {"machine": facts}
    for name in args.only:
        if name == "kitti":
            results[name] = kitti(args.quick, args.trackers)
        else:
            results[name] = SECTIONS[name](args.quick)
        if args.json:
            args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
