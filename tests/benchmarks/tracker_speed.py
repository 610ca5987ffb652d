"""Speed of our motion-only tracker against BoxMOT 25.0.0's ByteTrack and OC-SORT, in one process, side by side.

    python tests/benchmarks/tracker_speed.py [--quick] [--json out.json]

(It re-runs itself in the benchmarks' virtualenv, see ``bench_env.py``, where BoxMOT is installed.)

1. KITTI: the PointRCNN 2-D car detections of the 10 sequences in ``../shared/data/kitti-tracking`` (no images),
   read and thresholded as ``kitti_tracking.py`` does (logit >= 1.0, i.e. probability >= 0.731), are given to
   :class:`app.track.tracker.Tracker` (TrackerConfig defaults, embedder None) and to ``boxmot.ByteTrack`` and
   ``boxmot.OcSort``. Every tracker gets the same detection arrays; BoxMOT's ``update`` also gets one
   preallocated 1242x375 zero image. Only the per-frame update calls are timed (``time.perf_counter``, and
   ``time.thread_time`` for CPU seconds), summed over all frames of all sequences; the best of 3 repeats
   (quick: 1) is reported. For context each tracker's output is scored with :mod:`app.evaluate.mot` as
   ``kitti_tracking.py`` scores ours: ours from ``Tracker.finish()`` (confirmed tracks, their tentative frames
   included), and also from what ``update`` returned frame by frame ("online"), which is what BoxMOT's scores
   are taken from (its returned boxes and ids per frame).
2. Cost growth: N = 10, 50, 200 synthetic 40x30 px boxes moving at constant velocity (up to 6 px a frame per
   axis) with 0.5 px jitter on each corner across a 1920x1080 frame, respawned at a random place and velocity
   when they leave it, seed 2026, confidence 0.6-0.95, 300 frames per N (quick: 100), at 30 fps. Reported as
   update milliseconds per frame and the growth factor ms(200) / ms(10).

``--quick`` uses KITTI sequences 0000, 0002, 0003, 0004 and 0017 (990 of the 4,100 frames), one repeat, and 100
synthetic frames per N.

BoxMOT settings (its constructor defaults otherwise, ``asso_func`` iou, no ReID):

- ByteTrack: ``frame_rate=10`` on KITTI (30 on the synthetic frames, its default), so its lost-track buffer is
  int(10 / 30 * 25) = 8 frames; ``min_conf=0.1`` and ``track_thresh=0.45`` (its defaults), both below our
  0.731, so every detection we feed enters its first (high-score) association and may start a track.
- OC-SORT: it has no frame-rate parameter (``max_age`` 30 frames, ``min_hits`` 3, ``delta_t`` 3);
  ``min_conf=0.1`` and ``det_thresh=0.3`` (its defaults), again below 0.731, so nothing we keep is dropped.
- Class 0 for every detection (PointRCNN rows have no class; ours gets -1 as in ``kitti_tracking.py``).

BoxMOT 25 also ships optional C++ ports (``create_tracker`` with its native backend, built by CMake on first use);
those are not measured here: ``boxmot.ByteTrack`` and ``boxmot.OcSort`` are its Python (numpy) trackers.

Measured on the 2-core shared runner with other jobs running (load average 2-4.5), so wall frames/s move by
tens of percent between runs, and the ratios less (ours/ByteTrack 3.0-3.4, ours/OC-SORT 4.6-7.3 over three
runs). Full run (best of 3, wall clock; CPU-time frames/s in brackets), trackers interleaved sequence by sequence:

  KITTI, 4,100 frames   frames/s         ours/this  MOTA  IDF1  HOTA  IDSW
  ours                  1,740 (2,272)    1.00       69.3  74.9  62.4  489   (scored from finish())
  ours, online output                               64.4  71.3  58.9  487   (scored from update()'s return)
  BoxMOT ByteTrack        576   (714)    3.02       65.0  79.0  63.1  142
  BoxMOT OC-SORT          376   (466)    4.63       69.4  81.1  66.7   60

  synthetic ms/frame    N=10  N=50   N=200  growth 200/10
  ours                  0.54   1.30   8.08  14.8x
  BoxMOT ByteTrack      2.84  10.54  32.80  11.6x
  BoxMOT OC-SORT        3.03  11.88  35.91  11.9x

An earlier full run (trackers one after another, not interleaved) gave ours 2,775 frames/s, ByteTrack 811,
OC-SORT 382 (ratios 3.4 and 7.3). ``--quick`` (990 frames, 18 s in all): ours 3,020 frames/s, ByteTrack 968
(3.1), OC-SORT 543 (5.6). Ours is above the 1,000 frames/s target on KITTI. Where its time goes (cProfile):
on KITTI it is spread over many small numpy calls per frame (``np.stack`` of match arrays, ``flatnonzero``,
the cascade's per-age ``min_cost_matching``, ``KalmanFilter._size_scales``); at N = 200 ``gating_distance``'s
batched ``np.linalg.solve`` of (T, 4, N) right-hand sides is about a third of the update time, which grows
with tracks x detections.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(Path(__file__).parent)]

from bench_env import SHARED, reexec_inside  # noqa: E402

from app.common.motfile import MotRows  # noqa: E402
from app.config import TrackerConfig  # noqa: E402
from app.evaluate.kitti import read_kitti_labels, read_pointrcnn_detections  # noqa: E402
from app.evaluate.mot import MotCounts, score_sequence  # noqa: E402
from app.track.mot_tracking import detections_per_frame, points_to_rows  # noqa: E402
from app.track.tracker import Tracker  # noqa: E402
from app.values import Detections  # noqa: E402

DATA = SHARED / "kitti-tracking"
SEQUENCES = ("0000", "0002", "0003", "0004", "0005", "0007", "0009", "0011", "0017", "0020")
QUICK_SEQUENCES = ("0000", "0002", "0003", "0004", "0017")
KITTI_FPS = 10
KITTI_IMAGE_HW = (375, 1242)
MIN_SCORE_LOGIT = 1.0  # kitti_tracking.DEFAULT_MIN_SCORE
SYNTH_IMAGE_HW = (1080, 1920)
SYNTH_FPS = 30
SYNTH_BOX_WH = (40.0, 30.0)
SYNTH_MAX_SPEED_PX = 6.0
SYNTH_JITTER_PX = 0.5
SYNTH_SEED = 2026
OBJECT_COUNTS = (10, 50, 200)
TRACKERS = {"ours": "ours (DeepSORT, motion only)", "bytetrack": "BoxMOT ByteTrack", "ocsort": "BoxMOT OC-SORT"}
BOXMOT_SETTINGS = {
    "bytetrack": {"min_conf": 0.1, "track_thresh": 0.45},  # + frame_rate: 10 on KITTI, 30 synthetic
    "ocsort": {"min_conf": 0.1, "det_thresh": 0.3},
}


@dataclass(frozen=True)
class Sequence:
    """One clip's per-frame inputs, built before any timing.

    ours: T Detections (cls -1). boxmot: T (N_t, 6) float32 ``x1 y1 x2 y2 conf cls`` rows (cls 0).
    gt, distractors: KITTI labels (None for synthetic clips).
    """

    name: str
    ours: list[Detections]
    boxmot: list[np.ndarray]
    gt: MotRows | None = None
    distractors: MotRows | None = None

    def __len__(self) -> int:
        return len(self.ours)


@dataclass(frozen=True)
class Timed:
    """What one tracker did on one clip: wall and CPU seconds of the update calls, and rows to score."""

    wall_s: float
    cpu_s: float
    rows: MotRows
    online_rows: MotRows | None = None


def sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def _sequence(name: str, frames: list[Detections], gt=None, distractors=None) -> Sequence:
    boxmot = [
        np.concatenate([d.xyxy, d.conf[:, None], np.zeros((len(d), 1), np.float32)], axis=1).astype(np.float32)
        for d in frames
    ]
    return Sequence(name, frames, boxmot, gt, distractors)


def kitti_sequence(name: str, data: Path, min_conf: float) -> Sequence:
    """Sequence ``name`` with the detections at or above ``min_conf`` (a probability), frames 0 .. last label."""
    gt, distractors = read_kitti_labels(data / "label_02" / f"{name}.txt")
    dets = read_pointrcnn_detections(data / "det_pointrcnn_car" / f"{name}.txt")
    n_frames = int(max(gt.frame.max(initial=0), dets.frame.max(initial=0)))
    kept = dets.score >= min_conf
    dets = MotRows(*(getattr(dets, f)[kept] for f in ("frame", "ids", "xywh", "score", "cls", "visibility")))
    return _sequence(name, detections_per_frame(dets, n_frames), gt, distractors)


def synthetic_sequence(n_objects: int, n_frames: int, seed: int = SYNTH_SEED) -> Sequence:
    """``n_objects`` boxes at constant velocity with corner jitter, respawned when their centre leaves the frame."""
    rng = np.random.default_rng([seed, n_objects])
    size = np.array([SYNTH_IMAGE_HW[1], SYNTH_IMAGE_HW[0]], np.float64)
    half = np.array(SYNTH_BOX_WH) / 2

    def spawn(k: int) -> tuple[np.ndarray, np.ndarray]:
        return rng.uniform(half, size - half, (k, 2)), rng.uniform(-SYNTH_MAX_SPEED_PX, SYNTH_MAX_SPEED_PX, (k, 2))

    centre, velocity = spawn(n_objects)
    frames = []
    for _ in range(n_frames):
        centre = centre + velocity
        gone = ((centre < 0) | (centre > size)).any(axis=1)
        if gone.any():
            centre[gone], velocity[gone] = spawn(int(gone.sum()))
        xyxy = np.concatenate([centre - half, centre + half], axis=1)
        xyxy += rng.normal(0.0, SYNTH_JITTER_PX, xyxy.shape)
        conf = rng.uniform(0.6, 0.95, n_objects)
        frames.append(Detections(xyxy.astype(np.float32), conf.astype(np.float32), np.zeros(n_objects, np.int64)))
    return _sequence(f"synthetic-{n_objects}", frames)


def _timed_updates(update: Callable[[int], object], n_frames: int) -> tuple[float, float, list]:
    """Call ``update(i)`` for i in 0 .. n_frames - 1; (wall seconds, CPU seconds, outputs) of the calls alone."""
    wall = cpu = 0.0
    outputs = []
    for i in range(n_frames):
        w0, c0 = time.perf_counter(), time.thread_time()
        out = update(i)
        cpu += time.thread_time() - c0
        wall += time.perf_counter() - w0
        outputs.append(out)
    return wall, cpu, outputs


def _rows(frame0: list[np.ndarray], ids: list[np.ndarray], xyxy: list[np.ndarray], conf: list[np.ndarray]) -> MotRows:
    """1-based MotRows from per-frame output arrays (lists may be empty)."""
    box = np.concatenate([np.zeros((0, 4)), *xyxy]).astype(np.float64)
    n = len(box)
    return MotRows(
        frame=np.concatenate([np.zeros(0), *frame0]).astype(np.int64) + 1,
        ids=np.concatenate([np.zeros(0), *ids]).astype(np.int64),
        xywh=np.concatenate([box[:, :2], box[:, 2:] - box[:, :2]], axis=1),
        score=np.concatenate([np.zeros(0), *conf]).astype(np.float64),
        cls=np.full(n, -1, np.int64),
        visibility=np.full(n, -1.0),
    )


def run_ours(seq: Sequence, config: TrackerConfig, fps: float) -> Timed:
    tracker = Tracker(config)
    wall, cpu, outs = _timed_updates(lambda i: tracker.update(seq.ours[i], i, i / fps), len(seq))
    points, _ = tracker.finish()
    frame0 = [np.full(len(o), i) for i, o in enumerate(outs)]
    online = _rows(frame0, [o.track_id for o in outs], [o.xyxy for o in outs], [o.conf for o in outs])
    return Timed(wall, cpu, points_to_rows(points), online)


def boxmot_tracker(name: str, fps: int):
    import boxmot

    tracker_class = boxmot.ByteTrack if name == "bytetrack" else boxmot.OcSort  # imports boxmot.utils
    boxmot.utils.logger.setLevel(logging.WARNING)  # an INFO block per constructed tracker otherwise
    if name == "bytetrack":
        return tracker_class(frame_rate=fps, **BOXMOT_SETTINGS[name])
    return tracker_class(**BOXMOT_SETTINGS[name])


def run_boxmot(seq: Sequence, name: str, fps: int, image: np.ndarray) -> Timed:
    """BoxMOT output rows are ``x1 y1 x2 y2 id conf cls det_index``; ids start at 0, so they are shifted to 1."""
    tracker = boxmot_tracker(name, fps)
    wall, cpu, outs = _timed_updates(lambda i: tracker.update(seq.boxmot[i], image), len(seq))
    frame0 = [np.full(len(o), i) for i, o in enumerate(outs)]
    rows = _rows(frame0, [o[:, 4] + 1 for o in outs], [o[:, :4] for o in outs], [o[:, 5] for o in outs])
    return Timed(wall, cpu, rows)


def run_clip(tracker: str, seq: Sequence, config: TrackerConfig, fps: int, image: np.ndarray) -> Timed:
    return run_ours(seq, config, fps) if tracker == "ours" else run_boxmot(seq, tracker, fps, image)


def _scores(counts: list[MotCounts]) -> dict[str, float]:
    summary = MotCounts.combine(counts).summary()
    return {k: float(summary[k]) for k in ("MOTA", "IDF1", "HOTA", "IDSW")}


def kitti_benchmark(sequences: list[Sequence], config: TrackerConfig, repeats: int) -> dict:
    """Per tracker: best-of-``repeats`` update seconds over all sequences, frames/s and combined scores.

    Within a repeat the trackers take turns sequence by sequence, so that a change in the machine's load
    falls on all three alike.
    """
    image = np.zeros((*KITTI_IMAGE_HW, 3), np.uint8)
    n_frames = sum(len(s) for s in sequences)
    best: dict[str, tuple[float, float]] = {}
    counts: dict[str, list[MotCounts]] = {key: [] for key in (*TRACKERS, "ours_online")}
    for repeat in range(repeats):
        wall, cpu = dict.fromkeys(TRACKERS, 0.0), dict.fromkeys(TRACKERS, 0.0)
        for seq in sequences:
            for tracker in TRACKERS:
                result = run_clip(tracker, seq, config, KITTI_FPS, image)
                wall[tracker] += result.wall_s
                cpu[tracker] += result.cpu_s
                if repeat == 0:  # every tracker is deterministic: the outputs are the same each repeat
                    counts[tracker].append(score_sequence(seq.gt, result.rows, distractors=seq.distractors))
                    if result.online_rows is not None:
                        counts["ours_online"].append(
                            score_sequence(seq.gt, result.online_rows, distractors=seq.distractors)
                        )
        for tracker in TRACKERS:
            if tracker not in best or wall[tracker] < best[tracker][0]:
                best[tracker] = (wall[tracker], cpu[tracker])
        speeds = ", ".join(f"{t} {n_frames / wall[t]:.0f}" for t in TRACKERS)
        print(f"  KITTI repeat {repeat + 1}/{repeats}: frames/s {speeds}", file=sys.stderr, flush=True)
    scored = {key: _scores(parts) for key, parts in counts.items()}
    ours_fps = n_frames / best["ours"][0]
    trackers = {}
    for tracker, (wall, cpu) in best.items():
        fps = n_frames / wall
        trackers[tracker] = {"wall_s": wall, "cpu_s": cpu, "frames_per_s": fps, "cpu_frames_per_s": n_frames / cpu,
                             "ours_speed_ratio": ours_fps / fps, **scored[tracker]}  # fmt: skip
    return {"sequences": [s.name for s in sequences], "frames": n_frames, "repeats": repeats,
            "trackers": trackers, "ours_online_scores": scored["ours_online"]}  # fmt: skip


def growth_benchmark(n_frames: int, config: TrackerConfig) -> dict:
    """Update ms per frame for each object count and tracker, and the growth from the fewest to the most objects."""
    image = np.zeros((*SYNTH_IMAGE_HW, 3), np.uint8)
    ms: dict[str, dict[str, float]] = {t: {} for t in TRACKERS}
    for n in OBJECT_COUNTS:
        seq = synthetic_sequence(n, n_frames)
        for tracker in TRACKERS:
            run = run_clip(tracker, seq, config, SYNTH_FPS, image)
            ms[tracker][str(n)] = 1e3 * run.wall_s / n_frames
            print(f"  synthetic N={n} {tracker}: {ms[tracker][str(n)]:.2f} ms/frame", file=sys.stderr, flush=True)
    lo, hi = str(OBJECT_COUNTS[0]), str(OBJECT_COUNTS[-1])
    return {"frames_per_n": n_frames, "object_counts": list(OBJECT_COUNTS),
            "trackers": {t: {"ms_per_frame": v, "growth": v[hi] / v[lo]} for t, v in ms.items()}}  # fmt: skip


def run(quick: bool) -> dict:
    """Both benchmarks; a JSON-ready dict (see :func:`format_tables`). Progress goes to stderr."""
    if not (DATA / "label_02").is_dir():
        sys.exit(f"tracker_speed: no KITTI tracking data at {DATA}, skipped")
    import boxmot

    min_conf = sigmoid(MIN_SCORE_LOGIT)
    config = TrackerConfig().with_keys(min_conf=min_conf)
    print(f"tracker_speed: loading KITTI ({'quick' if quick else 'full'})", file=sys.stderr, flush=True)
    sequences = [kitti_sequence(name, DATA, min_conf) for name in (QUICK_SEQUENCES if quick else SEQUENCES)]
    kitti = kitti_benchmark(sequences, config, repeats=1 if quick else 3)
    growth = growth_benchmark(100 if quick else 300, TrackerConfig())
    settings = {"quick": quick, "boxmot": boxmot.__version__, "min_score_logit": MIN_SCORE_LOGIT,
                "min_conf": min_conf, "boxmot_settings": BOXMOT_SETTINGS, "kitti_frame_rate": KITTI_FPS,
                "synthetic_frame_rate": SYNTH_FPS}  # fmt: skip
    return {"settings": settings, "kitti": kitti, "growth": growth}


def format_tables(results: dict) -> str:
    """Markdown tables of :func:`run`'s results."""
    kitti, growth = results["kitti"], results["growth"]
    lines = [
        f"KITTI, PointRCNN cars (logit >= {results['settings']['min_score_logit']}), {kitti['frames']} frames of "
        f"{len(kitti['sequences'])} sequences, update calls only, best of {kitti['repeats']}:",
        "",
        "| tracker | frames/s | CPU frames/s | ours / this (frames/s) | MOTA | IDF1 | HOTA | IDSW |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for key, row in kitti["trackers"].items():
        label = TRACKERS[key] + (" (scored from finish())" if key == "ours" else "")
        lines.append(f"| {label} | {row['frames_per_s']:.0f} | {row['cpu_frames_per_s']:.0f} | "
                     f"{row['ours_speed_ratio']:.2f} | {100 * row['MOTA']:.1f} | {100 * row['IDF1']:.1f} | "
                     f"{100 * row['HOTA']:.1f} | {int(row['IDSW'])} |")  # fmt: skip
    online = kitti["ours_online_scores"]
    lines.append(f"| ours, scored from update() output | | | | {100 * online['MOTA']:.1f} | "
                 f"{100 * online['IDF1']:.1f} | {100 * online['HOTA']:.1f} | {int(online['IDSW'])} |")  # fmt: skip
    counts = [str(n) for n in growth["object_counts"]]
    lines += [
        "",
        f"Synthetic 1920x1080, 40x30 px boxes, {growth['frames_per_n']} frames per N: update ms per frame:",
        "",
        "| tracker | " + " | ".join(f"N={n}" for n in counts) + f" | growth N={counts[-1]} / N={counts[0]} |",
        "|---|" + "---:|" * (len(counts) + 1),
    ]
    for key, row in growth["trackers"].items():
        cells = " | ".join(f"{row['ms_per_frame'][n]:.2f}" for n in counts)
        lines.append(f"| {TRACKERS[key]} | {cells} | {row['growth']:.1f}x |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    reexec_inside(__file__)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="5 KITTI sequences, 1 repeat, 100 synthetic frames")
    parser.add_argument("--json", type=Path, metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)
    results = run(args.quick)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    print(format_tables(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
