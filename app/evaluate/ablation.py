"""The tracker ablation in the shape of the paper's Table 8: Kalman state x appearance model, scored per sequence.

Combinations: Kalman state ``xyah`` (original DeepSORT, eq. 9) or ``xywh`` (the paper's, eq. 10) times appearance
``none`` (motion only), ``cnn`` (the original DeepSORT net, Table 2) or ``resnet36`` (the improved net, Table 3).
Table 8's "YOLOv5s and DeepSORT" is the ``xyah`` + ``cnn`` row and "YOLOv5s and Improved DeepSORT" the ``xywh`` +
``resnet36`` row; the detector is held fixed here (ground truth plus noise), so only the tracker varies.

Sequences: a freshly rendered synthetic clip (:func:`app.video.synthetic.render_scene`, with occlusions between
lanes, a bus stop and turning traffic) on a seed the demo embedders were not trained on, and any MOTChallenge
ground truth with its video. Detections are the ground truth with 10 % of boxes dropped and 2 px jitter
(:func:`app.video.synthetic.noisy_detections`), the same for every combination.

Each video is decoded once: all six trackers advance in lockstep over its frames, and a
:class:`FrameFeatureCache` per embedder embeds each detection once per frame, whichever trackers ask for it.

Example::

    result = run_ablation(duration_s=60, seed=ABLATION_SEED)
    print(format_ablation(result))
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from app.common.motfile import MotRows, read_mot, rows_from_points
from app.config import TrackerConfig
from app.evaluate.mot import evaluate_sequence
from app.track.embedder import Embedder
from app.track.mot_tracking import detections_per_frame
from app.track.tracker import Tracker
from app.values import Detections
from app.video.reader import probe, read_frames
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene

KF_STATES: tuple[str, ...] = ("xyah", "xywh")
APPEARANCE: tuple[str, ...] = ("none", "cnn", "resnet36")
METRICS: tuple[str, ...] = ("MOTA", "MOTP", "IDF1", "HOTA", "IDSW", "Frag")
"""The columns of the table: Table 8's MOTA, MOTP and Frag, plus IDF1, HOTA and IDSW."""
ABLATION_SEED = 2026
"""Default scene seed: the demo embedders were trained on seeds 101-103 (and the tracker tuned on 11-13)."""
PAPER_ROWS = {("xyah", "cnn"): "DeepSORT (Table 8 row 1)", ("xywh", "resnet36"): "improved DeepSORT (row 2)"}
_PAPER = TrackerConfig()
"""The tracker the ablation starts from: the paper's (5.1)."""


@dataclass(frozen=True)
class AblationSequence:
    """One clip to track: name, video, ground truth rows, detections of every frame (item i is 0-based frame
    i) and frame rate."""

    name: str
    video: Path
    gt: MotRows
    detections: list[Detections]
    fps: float


@dataclass(frozen=True)
class AblationRow:
    sequence: str
    kf: str
    reid: str
    metrics: dict[str, float | int]


@dataclass(frozen=True)
class EmbedderCost:
    """What one embedder spent on one sequence: ``crops`` embedded over ``frames`` frames in ``seconds``."""

    sequence: str
    reid: str
    frames: int
    crops: int
    seconds: float

    @property
    def ms_per_crop(self) -> float:
        return 1e3 * self.seconds / max(self.crops, 1)

    @property
    def ms_per_frame(self) -> float:
        return 1e3 * self.seconds / max(self.frames, 1)


@dataclass
class AblationResult:
    rows: list[AblationRow] = field(default_factory=list)
    costs: list[EmbedderCost] = field(default_factory=list)

    def row(self, sequence: str, kf: str, reid: str) -> AblationRow:
        return next(r for r in self.rows if (r.sequence, r.kf, r.reid) == (sequence, kf, reid))

    def to_dict(self) -> dict[str, Any]:
        costs = [
            {**dataclasses.asdict(c), "ms_per_crop": round(c.ms_per_crop, 3), "ms_per_frame": round(c.ms_per_frame, 3)}
            for c in self.costs
        ]
        return {"rows": [dataclasses.asdict(r) for r in self.rows], "embedder_cost": costs}


class FrameFeatureCache:
    """An Embedder shared by several trackers stepping through the same frames: each box of a frame is embedded
    once, on the first request; later requests for the same frame reuse the features.

    Call :meth:`start_frame` before the trackers' updates of each frame. ``crops`` and ``seconds`` count the
    real embedding work.
    """

    def __init__(self, embedder: Embedder) -> None:
        self.embedder = embedder
        self.dim = embedder.dim
        self.crops = 0
        self.seconds = 0.0
        self._boxes = np.zeros((0, 4), np.float32)
        self._features = np.zeros((0, self.dim), np.float32)

    def start_frame(self) -> None:
        self._boxes = np.zeros((0, 4), np.float32)
        self._features = np.zeros((0, self.dim), np.float32)

    def embed(self, image: np.ndarray, xyxy: np.ndarray) -> np.ndarray:
        xyxy = np.asarray(xyxy, np.float32).reshape(-1, 4)
        same = (xyxy[:, None, :] == self._boxes[None, :, :]).all(axis=2)  # (N, cached)
        missing = ~same.any(axis=1)
        if missing.any():
            started = time.perf_counter()
            new = np.asarray(self.embedder.embed(image, xyxy[missing]), np.float32).reshape(-1, self.dim)
            self.seconds += time.perf_counter() - started
            self.crops += int(missing.sum())
            self._boxes = np.concatenate([self._boxes, xyxy[missing]])
            self._features = np.concatenate([self._features, new])
            same = (xyxy[:, None, :] == self._boxes[None, :, :]).all(axis=2)
        return self._features[same.argmax(axis=1)]


class _RunView:
    """One run's view of a shared :class:`FrameFeatureCache`: counts the crops that run asked for."""

    def __init__(self, cache: FrameFeatureCache) -> None:
        self.cache = cache
        self.dim = cache.dim
        self.crops = 0

    def embed(self, image: np.ndarray, xyxy: np.ndarray) -> np.ndarray:
        self.crops += len(xyxy)
        return self.cache.embed(image, xyxy)


def synthetic_sequence(work_dir: Path, duration_s: float, seed: int) -> AblationSequence:
    """Render a clip of ``duration_s`` seconds with ``seed`` into ``work_dir`` and make its noisy detections."""
    files = render_scene(SceneSpec(duration_s=duration_s, seed=seed), Path(work_dir) / f"synthetic-{seed}")
    return mot_sequence(files.video, files.gt, Path(work_dir), seed, name=f"synthetic-{seed}")


def mot_sequence(
    video: Path, gt_path: Path, work_dir: Path, seed: int = 0, name: str | None = None
) -> AblationSequence:
    """A MOTChallenge ground truth with its video; detections are the gt with 10 % dropped and 2 px jitter."""
    info = probe(video)
    name = name or Path(video).stem
    det_path = noisy_detections(gt_path, Path(work_dir) / f"{name}.det.txt", seed=seed)
    detections = detections_per_frame(read_mot(det_path), info.frame_count)
    return AblationSequence(name, Path(video), read_mot(gt_path), detections, info.fps)


def load_demo_embedders() -> dict[str, Embedder]:
    """The bundled demo embedders, ``cnn`` and ``resnet36`` (:mod:`app.reid.demo`)."""
    from app.reid.demo import DEMO_WEIGHTS
    from app.reid.embedder import load_embedder

    embedders: dict[str, Embedder] = {}
    for kind, path in DEMO_WEIGHTS.items():
        embedder = load_embedder(kind, path)
        assert embedder is not None, "only tracker.reid = none loads no embedder"
        embedders[kind] = embedder
    return embedders


def track_in_lockstep(
    sequence: AblationSequence,
    runs: dict[Any, tuple[TrackerConfig, str]],
    embedders: dict[str, Embedder],
    progress: bool = False,
) -> tuple[dict[Any, dict[str, float | int]], dict[Any, int], list[EmbedderCost]]:
    """Track ``sequence`` once per run, all runs advancing together over one decoding of the video.

    runs: key -> (tracker config, appearance name: ``none`` or a key of ``embedders``). Returns each run's
    metrics (:data:`app.evaluate.mot.METRIC_KEYS`), the crops each run asked its embedder for (what it would
    embed on its own; fewer with crop skipping), and what each embedder really spent (each detection embedded
    once per frame, whichever runs asked for it).
    """
    caches = {kind: FrameFeatureCache(e) for kind, e in embedders.items()}
    views = {key: _RunView(caches[reid]) for key, (_, reid) in runs.items() if reid != "none"}
    trackers = {key: Tracker(config, views.get(key)) for key, (config, _) in runs.items()}
    empty = Detections.empty()
    frames = 0
    for frame in tqdm(read_frames(sequence.video), desc=sequence.name, unit="frame", leave=False, disable=not progress):
        dets = sequence.detections[frame.index] if frame.index < len(sequence.detections) else empty
        for cache in caches.values():
            cache.start_frame()
        for tracker in trackers.values():
            tracker.update(dets, frame.index, frame.t_seconds, frame.image)
        frames += 1
    scores = {}
    for key, tracker in trackers.items():
        points, _ = tracker.finish()
        scores[key] = evaluate_sequence(sequence.gt, rows_from_points(points))
    costs = [EmbedderCost(sequence.name, kind, frames, c.crops, c.seconds) for kind, c in caches.items()]
    return scores, {key: view.crops for key, view in views.items()}, costs


def ablate_sequence(
    sequence: AblationSequence,
    embedders: dict[str, Embedder],
    config: TrackerConfig = _PAPER,
    progress: bool = False,
) -> tuple[list[AblationRow], list[EmbedderCost]]:
    """Track ``sequence`` with every combination of :data:`KF_STATES` and ``none`` + ``embedders``, decoding it once."""
    runs = {(kf, reid): (config.with_keys(kf=kf, reid=reid), reid) for kf in KF_STATES for reid in ("none", *embedders)}
    scores, _, costs = track_in_lockstep(sequence, runs, embedders, progress)
    rows = [AblationRow(sequence.name, kf, reid, {k: scores[kf, reid][k] for k in METRICS}) for kf, reid in runs]
    return rows, costs


def run_ablation(
    duration_s: float | None = 60.0,
    seed: int = ABLATION_SEED,
    mot: Sequence[tuple[Path, Path]] = (),
    work_dir: Path | None = None,
    embedders: dict[str, Embedder] | None = None,
    config: TrackerConfig = _PAPER,
    progress: bool = False,
) -> AblationResult:
    """The ablation on a synthetic clip of ``duration_s`` seconds (None: none) and on each ``(video, gt)``.

    embedders: appearance models by name (default: the demo ``cnn`` and ``resnet36``). config: the tracker
    parameters every combination shares (``kf`` and ``reid`` are set per combination).
    """
    embedders = load_demo_embedders() if embedders is None else embedders
    result = AblationResult()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(work_dir) if work_dir is not None else Path(tmp)
        sequences = [synthetic_sequence(work, duration_s, seed)] if duration_s else []
        sequences += [mot_sequence(video, gt, work, seed) for video, gt in mot]
        for sequence in sequences:
            rows, costs = ablate_sequence(sequence, embedders, config, progress)
            result.rows.extend(rows)
            result.costs.extend(costs)
    return result


def format_ablation(result: AblationResult) -> str:
    """Table 8 shape: one row per sequence and combination (scores in %), then embedder cost and IDSW change."""
    header = f"{'sequence':<20} {'kf':<5} {'reid':<9} " + " ".join(f"{m:>6}" for m in METRICS) + "  paper"
    lines = [header]
    for r in result.rows:
        cells = " ".join(
            f"{r.metrics[m]:>6}" if m in ("IDSW", "Frag") else f"{100 * r.metrics[m]:>6.1f}" for m in METRICS
        )
        lines.append(f"{r.sequence[:20]:<20} {r.kf:<5} {r.reid:<9} {cells}  {PAPER_ROWS.get((r.kf, r.reid), '')}")
    lines.append("(MOTA MOTP IDF1 HOTA in %; MOTP is the mean IoU of matches; detections: ground truth + noise)")
    for c in result.costs:
        lines.append(
            f"{c.sequence}: {c.reid} embedded {c.crops} crops in {c.seconds:.1f} s "
            f"({c.ms_per_crop:.2f} ms/crop, {c.ms_per_frame:.1f} ms/frame)"
        )
    for sequence in dict.fromkeys(r.sequence for r in result.rows):
        for kf in KF_STATES:
            base = result.row(sequence, kf, "none").metrics["IDSW"]
            same = [r for r in result.rows if (r.sequence, r.kf) == (sequence, kf) and r.reid != "none"]
            changes = ", ".join(f"{r.reid} {r.metrics['IDSW']}" for r in same)
            lines.append(f"{sequence} {kf}: IDSW none {base} -> {changes}")
    return "\n".join(lines)
