"""One video through the stages: decode -> detect -> track -> events, without touching the database.

:func:`analyse_video` is pure in the sense of the job: a probed video, a detector and the configs in, its tracks
and events out to a sink as they become final, and a :class:`~app.job.lifecycle.VideoOutcome` (frames decoded,
seconds per stage) returned; it knows nothing of the store. The worker
(:mod:`app.job.worker`) runs it for each claimed video; :class:`DetectorSource` gives each video its detector
(the loaded model, or the video's precomputed det file) and :func:`load_embedder` the tracker's appearance model.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from app.analytics.events import VideoEvents, compute_events
from app.analytics.zones import CameraZones
from app.common.files import file_sha256
from app.common.progress import progress as progress_bar
from app.common.stage_clock import StageClock
from app.config import JobConfig
from app.detect.letterbox import Region
from app.detect.precomputed import PrecomputedDetections, find_detection_file
from app.errors import VideoError, WeightsError
from app.job.lifecycle import VideoOutcome
from app.store.arrow_tables import stored_times
from app.values import Detections, Frame, TrackPoints, TrackSummary, Video, VideoStatus
from app.video.prefetch import prefetched
from app.video.reader import frame_count_tolerance, read_frames

if TYPE_CHECKING:  # torch is imported only when a classifier is used; the tracker (scipy) only to track
    from app.classify.classifier import TypeClassifier
    from app.detect.detector import Detector
    from app.track.embedder import Embedder
    from app.track.tracker import Tracker


class FrameDetector(Protocol):
    """What the job needs of a detector: detections for a batch of frames, and a hash of its weights. One that
    may detect several batches at once from as many threads also says how many as ``lanes`` (default 1)."""

    model_sha256: str

    def detect_frames(self, frames: list[Frame]) -> list[Detections]: ...


TrackSink = Callable[[TrackPoints, TrackSummary, "VideoEvents | None"], None]
"""Takes a part of a video's result as it becomes final: tracks (their points and summary rows) and their events."""


def _batches(frames: Iterator[Frame], size: int) -> Iterator[list[Frame]]:
    batch: list[Frame] = []
    for frame in frames:
        batch.append(frame)
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch


DETECT_AHEAD = 1
"""Batches detected ahead of the tracker. The detector runs in its own thread (ONNX Runtime and torch release the
GIL), so batch k + 1 is detected while the tracker and the events take batch k: about 4 % off a whole ``process``
of the saoyan clip on 2 cores (5 alternating runs, ``tests/benchmarks/clip_speed.py --variants process``). One
batch ahead holds ``2 x batch_size`` more frames than a serial loop (and a detector in two lanes two more batches,
:func:`_detected`); a deeper queue measured no faster."""


def _detected(
    batches: Iterator[list[Frame]], detector: FrameDetector, clock: StageClock
) -> Iterator[tuple[list[Frame], list[Detections]]]:
    """Each batch of frames with its detections, in order (run in the detection thread: ``clock`` is that
    thread's). A detector with ``lanes`` > 1 (ONNX Runtime on a CPU, :data:`app.detect.onnx_backend.LANES`)
    detects that many batches at once in threads of its own; ``detect`` is then this thread's wait for them."""
    lanes = int(getattr(detector, "lanes", 1))
    if lanes == 1:
        while True:
            with clock("decode"):  # waiting for the decoding thread
                batch = next(batches, None)
            if batch is None:
                return
            with clock("detect"):
                detections = detector.detect_frames(batch)
            yield batch, detections
    with ThreadPoolExecutor(lanes, thread_name_prefix="detect lane") as lane:
        pending: deque[tuple[list[Frame], Future[list[Detections]]]] = deque()
        try:
            while True:
                with clock("decode"):
                    batch = next(batches, None)
                if batch is not None:
                    pending.append((batch, lane.submit(detector.detect_frames, batch)))
                    if len(pending) < lanes:
                        continue
                if not pending:
                    return
                done, future = pending.popleft()
                with clock("detect"):
                    detections = future.result()
                yield done, detections
        finally:  # closed early (an error, a signal): drop what has not started; the pool joins what has
            for _, future in pending:
                future.cancel()


def analyse_video(
    video: Video,
    detector: FrameDetector,
    config: JobConfig,
    zones: CameraZones | None,
    sink: TrackSink,
    embedder: Embedder | None = None,
    progress: bool = False,
    classifier: TypeClassifier | None = None,
) -> VideoOutcome:
    """Decode, detect, track and derive events for ``video`` (probed: :func:`app.video.reader.probe`); with a
    type ``classifier``, each track's class is then its crops' vote where that is sure (``config.classifier``).

    The tracks go to ``sink`` as the tracker hands them on (:meth:`Tracker.drain`, every
    ``tracker.refine_window_s`` of video) with their events: a long video is never held whole. A classifier
    (which reads the whole video's crops) and ``keep_partial`` (whose end is known only at the end) make that one
    call at the end. The detector runs one batch ahead in a thread of its own (:data:`DETECT_AHEAD`), in as many
    lanes as it has (``lanes``, two batches at once with ONNX Runtime on a CPU). Returns the
    ``DONE`` outcome: the video with ``frames_decoded``, and the seconds per stage (decode: the detection thread
    waiting for frames, detect: preprocess + detector + postprocess with a neural detector, both in that thread;
    waiting: the tracker waiting for detections; track: reid + tracker; analytics), so detect and track overlap and
    their seconds may add up to more than the video's wall time. Raises VideoError when it cannot be read."""
    from app.track.tracker import Tracker

    tracker = Tracker(config.tracker, embedder)
    if isinstance(detector, PrecomputedDetections):
        detector.frame_size = (video.width, video.height)
    region = detection_region(config, zones)
    if region is not None and isinstance(detector, _ModelFrames):
        detector = _ModelFrames(detector.detector, region)
    detector_clock = getattr(detector, "clock", None)
    detector_before = detector_clock.snapshot() if detector_clock is not None else {}
    clock = StageClock()
    path = video.path
    frames = read_frames(
        path, sample_fps=config.video.sample_fps, keep_partial=config.video.keep_partial, prefetch=4, info=video
    )
    expected = video.frame_count
    if config.video.sample_fps and video.fps > config.video.sample_fps:
        expected = int(video.frame_count * config.video.sample_fps / video.fps) + 1
    bar = progress_bar(expected, path.name, "frame", progress, leave=False)
    n_frames = last_index = 0
    last_t = 0.0
    streaming = classifier is None and not config.video.keep_partial

    def hand_on(points: TrackPoints, summary: TrackSummary) -> None:
        with clock("analytics"):
            events = _events(points, summary, zones, config, video, video.duration_s)
        sink(points, summary, events)

    detect_clock = StageClock()  # the detection thread's own, merged into the video's seconds at the end
    detected = prefetched(
        _detected(_batches(frames, config.detector.batch_size), detector, detect_clock), DETECT_AHEAD, "detect"
    )
    try:
        while True:
            with clock("waiting"):  # for the detection thread
                item = next(detected, None)
            if item is None:
                break
            batch, detections = item
            with clock("track"):
                for frame, dets in zip(batch, detections):
                    tracker.update(dets, frame.index, frame.t_seconds, frame.image)
                if streaming:
                    points, summary = tracker.drain()
            if streaming and len(summary):
                hand_on(points, summary)
            n_frames += len(batch)
            last_t, last_index = batch[-1].t_seconds, batch[-1].index
            bar.update(len(batch))
    finally:
        detected.close()  # stops and joins the detection thread, also on an error or a signal
        frames.close()  # and then the decoding thread
        bar.close()
    clock.seconds.update(detect_clock.seconds)
    if n_frames == 0:
        raise VideoError(f"{path}: no frame could be decoded")
    if isinstance(detector, PrecomputedDetections) and not config.video.keep_partial:  # a cut video keeps its part
        _check_det_file_ends(detector, path, last_index, video.fps)
    with clock("track"):
        points, summary = stored_times(*tracker.finish())  # the times the store keeps, so a re-analysis agrees
    if classifier is not None:
        with clock("classify"):
            cls = classifier.classify_video(
                path, 0, points, summary, (video.width, video.height), config.classifier.min_confidence
            )
            summary = replace(summary, cls=cls)
    note = ""
    step = video.fps / config.video.sample_fps if config.video.sample_fps and video.fps > config.video.sample_fps else 1
    if (
        config.video.keep_partial
        and video.frame_count - (last_index + 1) > frame_count_tolerance(video.frame_count) + step
    ):
        # The file ends early and is kept: it is a video of the frames it holds, for the reports' minutes of video
        # and for `analyze`, not of the frame count its header claims.
        note = (
            f"the file ends at frame {last_index + 1} of the {video.frame_count} its header gives: kept as a "
            f"{(last_index + 1) / video.fps:.1f} s video (video.keep_partial)"
        )
        video = replace(video, frame_count=last_index + 1)
    with clock("analytics"):
        # The video's end as its header gives it (frame_count / fps), so `analyze` can recompute the same events.
        video_end_s = video.duration_s if not config.video.keep_partial else min(video.duration_s, last_t)
        events = _events(points, summary, zones, config, video, video_end_s)
    sink(points, summary, events)
    seconds = _seconds(clock, tracker, detector_clock, detector_before)
    return VideoOutcome(replace(video, frames_decoded=n_frames), VideoStatus.DONE, seconds=seconds, note=note)


def _check_det_file_ends(detections: PrecomputedDetections, path: Path, last_index: int, fps: float) -> None:
    """VideoError when the det file holds detections over a second past the video's last frame: it is another
    video's (or the video was cut short), and the frames it and the video share would be tracked on the wrong
    boxes, or on none. A frame or two past the end, as a container's frame count may be off, is fine."""
    last = detections.last_frame_after(last_index + max(1, round(fps)))
    if last is not None:
        raise VideoError(
            f"{path}: its det file {detections.path} has detections up to frame {last}, but the video ends at frame "
            f"{last_index + 1}: it is another video's det file, or the video was cut short"
        )


def _events(
    points: TrackPoints,
    summary: TrackSummary,
    zones: CameraZones | None,
    config: JobConfig,
    video: Video,
    video_end_s: float,
) -> VideoEvents | None:
    """The events of these tracks over the camera's zones (None without a camera file)."""
    if zones is None:
        return None
    return compute_events(points, summary, zones, config.analytics, video_end_s, frame_size=(video.width, video.height))


def _seconds(
    clock: StageClock, tracker: Tracker, detector_clock: StageClock | None, detector_before: dict[str, float]
) -> dict[str, float]:
    """Wall seconds per stage of one video (see :func:`analyse_video`)."""
    seconds = clock.snapshot()
    if detector_clock is not None:
        seconds.update(detector_clock.since(detector_before))
    seconds["reid"] = tracker.clock.seconds.get("reid", 0.0)
    seconds["tracker"] = seconds["track"] - seconds["reid"]
    return seconds


def detector_sha256(config: JobConfig, video: Path, sha256: Callable[[Path], str] = file_sha256) -> str:
    """The hash a video's detections depend on, without loading anything: the weights file's sha256, or that of
    the video's det file (InputFormatError when it has none). Equal to the loaded detector's ``model_sha256``.
    ``sha256`` hashes a file (:meth:`app.common.files.FileHashes.sha256` to hash each file once per run)."""
    if config.detector.detections_dir is not None:
        return sha256(find_detection_file(config.detector.detections_dir, video))
    return sha256(detector_weights(config))


def detector_weights(config: JobConfig) -> Path:
    """The detector's weights file, which a job without ``detector.detections_dir`` names (WeightsError if not)."""
    if config.detector.weights is None:
        raise WeightsError("no weights file set (detector.weights, --weights)")
    return config.detector.weights


class DetectorSource:
    """Gives each video its detector: the loaded model, or the video's own precomputed det file."""

    def __init__(self, config: JobConfig) -> None:
        self.config = config
        self._model: _ModelFrames | None = None
        if config.detector.detections_dir is None:
            from app.detect.detector import load_detector
            from app.detect.onnx_backend import LANES

            detector = load_detector(detector_weights(config), config.detector_for_tracker(), lanes=LANES)
            self._model = _ModelFrames(detector)

    @property
    def maps_van(self) -> bool | None:
        """Whether the loaded model gives vans (None with precomputed detections: their files say)."""
        return None if self._model is None else self._model.detector.class_map.maps_van

    @property
    def img_size(self) -> int | None:
        """The loaded model's letterbox size; None with precomputed detections."""
        return None if self._model is None else self._model.detector.img_size

    @property
    def model_sha256(self) -> str:
        """The loaded model's weights hash; "" with precomputed detections (each det file has its own)."""
        return self._model.model_sha256 if self._model is not None else ""

    @property
    def description(self) -> str:
        """What runs the network and why (``onnxruntime float32 (auto: ...)``); "" with precomputed detections."""
        runtime = None if self._model is None else self._model.detector.runtime
        return "" if runtime is None else runtime.describe()

    def for_video(self, path: Path) -> FrameDetector:
        if self._model is not None:
            return self._model
        detections_dir = self.config.detector.detections_dir
        assert detections_dir is not None  # the model is loaded whenever there is none
        found = find_detection_file(detections_dir, path)
        return PrecomputedDetections(found, extra_classes=self.config.detector.extra_classes)


def detection_region(config: JobConfig, zones: CameraZones | None) -> Region | None:
    """The part of the frame the detector runs on (``detector.roi``): the bounding box of the camera's lines and
    polygons plus ``detector.roi_margin``; None for the whole frame (roi ``full``, no zones, precomputed
    detections, or zones that leave little of the frame out). Fractions of the frame, so any video size."""
    if zones is None or config.detector.roi != "zones" or config.detector.detections_dir is not None:
        return None
    shapes = [line.coords for line in zones.lines] + [np.asarray(p.points, np.float64) for p in zones.polygons]
    if not shapes:
        return None
    width, height = zones.frame_size
    return Region.around(np.concatenate(shapes), (width, height), config.detector.roi_margin)


class _ModelFrames:
    """Adapts a neural detector (images in) to the FrameDetector protocol (frames in), on ``region`` of each frame
    (None: all of it)."""

    def __init__(self, detector: Detector, region: Region | None = None) -> None:
        self.detector = detector
        self.region = region
        self.model_sha256 = detector.model_sha256
        self.clock = detector.clock
        self.lanes = detector.lanes

    def detect_frames(self, frames: list[Frame]) -> list[Detections]:
        return self.detector.detect([f.image for f in frames], self.region)


def load_type_classifier(config: JobConfig) -> TypeClassifier | None:
    """The ``[classifier]`` type classifier, None when none is set."""
    path = config.classifier.type_classifier
    if path is None:
        return None
    from app.classify.classifier import TypeClassifier

    return TypeClassifier.load(path)


def load_embedder(config: JobConfig) -> Embedder | None:
    appearance = config.tracker.appearance
    if appearance.reid == "none":
        return None
    from app.reid.embedder import load_embedder

    return load_embedder(appearance.reid, appearance.reid_weights, device=config.detector.device)
