"""MOTChallenge detection files in, MOTChallenge track files out (the ``traffic-job track`` command).

A det file holds ``frame,-1,x,y,w,h,score,class,...`` rows (frames 1-based); the tracks file gets
``frame,id,x,y,w,h,score,class,-1,-1`` rows, one per confirmed track and matched frame, with the matched
detection's box, score and class. There are no images here, so tracking is motion only whatever
``config.appearance.reid`` says.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from app.common.motfile import MotRows, write_mot
from app.config import TrackerConfig
from app.detect.precomputed import PrecomputedDetections
from app.errors import ConfigError
from app.track.tracker import Tracker
from app.values import Detections, TrackPoints, TrackSummary


@dataclass(frozen=True)
class TrackFileResult:
    """What tracking one det file produced.

    frames: frames tracked (1 .. the last frame with a detection). detections: rows read. tracks: confirmed
    tracks written. points: rows written. wall_s: seconds spent in the tracker (file I/O excluded).
    frames_per_s: tracker speed, frames / wall_s.
    """

    sequence: str
    det_path: Path
    out_path: Path
    frames: int
    detections: int
    tracks: int
    points: int
    wall_s: float
    frames_per_s: float

    def to_dict(self) -> dict[str, str | int | float]:
        """JSON-ready fields (paths as strings), for ``--json``."""
        fields = asdict(self)
        fields["det_path"], fields["out_path"] = str(self.det_path), str(self.out_path)
        return fields


def sequence_name(path: Path) -> str:
    """The sequence a det file belongs to: its name up to the first dot (``video.yolov5n.det.txt`` -> ``video``)."""
    return Path(path).name.split(".")[0]


def detections_per_frame(rows: MotRows, n_frames: int) -> list[Detections]:
    """Detections of frames 1 .. ``n_frames`` of MotRows (item 0 is frame 1; frames without rows are empty).

    The score column becomes the confidence and the class column the class id.
    """
    order = np.argsort(rows.frame, kind="stable")
    frame = rows.frame[order]
    xyxy = rows.xyxy[order].astype(np.float32)
    conf = rows.score[order].astype(np.float32)
    cls = rows.cls[order]
    bounds = np.searchsorted(frame, np.arange(1, n_frames + 2))  # rows of frame f: bounds[f-1]:bounds[f]
    return [Detections(xyxy[a:b], conf[a:b], cls[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]


def run_tracker(
    config: TrackerConfig, frames: Iterable[Detections], fps: float
) -> tuple[TrackPoints, TrackSummary, float]:
    """Track a whole sequence of per-frame detections (item i is 0-based frame i, at ``i / fps`` seconds).

    Returns the tracker's points and summary and the seconds spent in the tracker (its updates and its batch
    refinement; the time ``frames`` takes to give each item, reading a file for instance, is left out).
    """
    tracker = Tracker(config)
    seconds = 0.0
    for index, detections in enumerate(frames):
        start = time.perf_counter()
        tracker.update(detections, index, index / fps)
        seconds += time.perf_counter() - start
    start = time.perf_counter()
    points, summary = tracker.finish()
    return points, summary, seconds + time.perf_counter() - start


def points_to_rows(points: TrackPoints) -> MotRows:
    """Track points as 1-based MotRows (ids are track ids), as a tracks file would read back."""
    xyxy = points.xyxy.astype(np.float64)
    return MotRows(
        frame=points.frame + 1,
        ids=points.track_id,
        xywh=np.concatenate([xyxy[:, :2], xyxy[:, 2:] - xyxy[:, :2]], axis=1),
        score=points.conf.astype(np.float64),
        cls=points.cls,
        visibility=np.full(len(points), -1.0),
    )


def track_file(det_path: Path, out_path: Path, config: TrackerConfig, fps: float) -> TrackFileResult:
    """Track every frame 1 .. max frame of ``det_path`` (frames without detections included) into ``out_path``.

    fps: frame rate of the source, giving each frame its time ``(frame - 1) / fps`` seconds. A file whose frames
    never go back is read as the tracker goes, a chunk of lines at a time, as ``process --detections`` reads it;
    any other is read and sorted whole (:class:`app.detect.precomputed.PrecomputedDetections`).
    """
    if not fps > 0:
        raise ConfigError(f"fps: must be positive, got {fps}")
    det_path, out_path = Path(det_path), Path(out_path)
    source = PrecomputedDetections(det_path)
    n_frames = n_rows = 0

    def frames() -> Iterator[Detections]:
        nonlocal n_frames, n_rows
        while source.rows_left():
            detections = source.frame_detections(n_frames)
            n_frames += 1
            n_rows += len(detections)
            yield detections

    points, summary, wall_s = run_tracker(config, frames(), fps)
    write_mot(out_path, points.frame + 1, points.track_id, points.xyxy, points.conf, points.cls)
    return TrackFileResult(
        sequence=sequence_name(det_path),
        det_path=det_path,
        out_path=out_path,
        frames=n_frames,
        detections=n_rows,
        tracks=len(summary),
        points=len(points),
        wall_s=wall_s,
        frames_per_s=n_frames / wall_s if wall_s > 0 else float("inf"),
    )


def track_path(detections: Path, out_dir: Path, config: TrackerConfig, fps: float) -> list[TrackFileResult]:
    """Track one det file, or every ``*.txt`` in a folder, into ``out_dir/<sequence>.txt`` each."""
    detections, out_dir = Path(detections), Path(out_dir)
    if detections.is_file():
        inputs = [detections]
    elif detections.is_dir():
        inputs = sorted(detections.glob("*.txt"))
        if not inputs:
            raise ConfigError(f"--detections: no *.txt files in {detections}")
    else:
        raise ConfigError(f"--detections: {detections} does not exist")

    outputs: dict[str, Path] = {}
    for det_path in inputs:
        name = sequence_name(det_path)
        if name in outputs:
            raise ConfigError(f"--detections: {outputs[name].name} and {det_path.name} are both sequence {name!r}")
        out_path = out_dir / f"{name}.txt"
        if out_path.resolve() == det_path.resolve():
            raise ConfigError(f"--out: writing {out_path} would overwrite its own detections")
        outputs[name] = det_path
    return [track_file(det_path, out_dir / f"{name}.txt", config, fps) for name, det_path in outputs.items()]
