"""The detector runs ahead of the tracker in a thread of its own (``DETECT_AHEAD`` batches, no more),
and an error on either side reaches the caller and stops both threads."""

from __future__ import annotations

import threading
import time
from datetime import datetime

import pytest

from app.config import load_job
from app.job.video_pipeline import DETECT_AHEAD, DetectorSource, analyse_video
from app.track.tracker import Tracker
from app.video.reader import probe
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene

BATCH = 4


class Recording:
    """A frame detector that counts its calls and notes the threads it ran in."""

    def __init__(self, inner, fail_at: int | None = None) -> None:
        self.inner = inner
        self.model_sha256 = inner.model_sha256
        self.calls = 0
        self.threads: set[str] = set()
        self.fail_at = fail_at

    def detect_frames(self, frames):
        self.threads.add(threading.current_thread().name)
        if self.calls == self.fail_at:
            raise RuntimeError("detector broke")
        self.calls += 1
        return self.inner.detect_frames(frames)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("ahead")
    files = render_scene(SceneSpec(duration_s=6, seed=5), root / "videos", camera="cam1", start=datetime(2026, 3, 2))
    dets = root / "dets"
    noisy_detections(files.gt, dets / f"{files.video.stem}.txt", drop=0.1, jitter_px=2.0, seed=1)
    config = load_job(None, {"detector": {"detections_dir": str(dets), "batch_size": BATCH}})
    return files, config


def _run(scene, detector, sink=None):
    files, config = scene
    found = []
    outcome = analyse_video(
        probe(files.video), detector, config, None, sink or (lambda points, summary, events: found.append(summary))
    )
    return outcome, found


def _no_pipeline_threads() -> bool:
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        if not [t for t in threading.enumerate() if t.name == "detect" or t.name.startswith("decode ")]:
            return True
        time.sleep(0.01)
    return False


def test_the_detector_runs_ahead_of_the_tracker_by_a_bounded_number_of_batches(scene, monkeypatch) -> None:
    files, config = scene
    detector = Recording(DetectorSource(config).for_video(files.video))
    update = Tracker.update
    ahead: list[int] = []
    tracked = [0]

    def slow_update(self, dets, frame, t, image):
        update(self, dets, frame, t, image)
        tracked[0] += 1
        if tracked[0] % BATCH == 0:  # the last frame of a batch: how far has the detector got meanwhile?
            batches = tracked[0] // BATCH
            deadline = time.monotonic() + 5
            while detector.calls < batches + 1 and time.monotonic() < deadline and batches < 30:
                time.sleep(0.005)
            time.sleep(0.02)  # time enough to run as far ahead as it may
            ahead.append(detector.calls - batches)

    monkeypatch.setattr(Tracker, "update", slow_update)
    outcome, _ = _run(scene, detector)
    assert detector.threads == {"detect"}  # never in the tracker's thread
    assert max(ahead[:-3]) >= 1  # batch k + 1 was detected before the tracker had finished batch k
    assert max(ahead) <= DETECT_AHEAD + 1  # one queued, one held by the blocked thread: the frames held are bounded
    assert outcome.seconds["waiting"] >= 0 and outcome.seconds["detect"] > 0
    assert _no_pipeline_threads()


def test_a_detector_error_reaches_the_caller_and_stops_both_threads(scene) -> None:
    files, config = scene
    detector = Recording(DetectorSource(config).for_video(files.video), fail_at=3)
    with pytest.raises(RuntimeError, match="detector broke"):
        _run(scene, detector)
    assert _no_pipeline_threads()


def test_an_error_in_the_tracker_thread_stops_the_detector_and_the_decoder(scene, monkeypatch) -> None:
    files, config = scene
    detector = Recording(DetectorSource(config).for_video(files.video))
    update = Tracker.update

    def failing_update(self, dets, frame, t, image):
        if frame == 20:
            raise OSError("out of memory, say")
        update(self, dets, frame, t, image)

    monkeypatch.setattr(Tracker, "update", failing_update)
    with pytest.raises(OSError, match="out of memory"):
        _run(scene, detector)
    assert detector.calls < 20  # stopped mid-video, not left to run through it
    assert _no_pipeline_threads()


class TwoLanes:
    """A frame detector that may run two batches at once (as ONNX Runtime on a CPU does), noting how many ran at
    once and in which threads. Its answers are those a serial run recorded, looked up by each batch's first frame
    (a det file is read in order, so it cannot itself be called from two threads); each call takes a little while
    so that two overlap."""

    lanes = 2

    def __init__(self, answers: dict[int, list], model_sha256: str, fail_at: int | None = None) -> None:
        self.answers = answers
        self.model_sha256 = model_sha256
        self.fail_at = fail_at
        self.calls = 0
        self.running = 0
        self.most = 0
        self.threads: set[str] = set()
        self.guard = threading.Lock()

    def detect_frames(self, frames):
        with self.guard:
            self.running += 1
            self.most = max(self.most, self.running)
            call = self.calls
            self.calls += 1
            self.threads.add(threading.current_thread().name)
        try:
            time.sleep(0.01)
            if call == self.fail_at:
                raise RuntimeError("detector broke")
            return self.answers[frames[0].index]
        finally:
            with self.guard:
                self.running -= 1


class Answers(Recording):
    """A serial frame detector that keeps its answer for each batch, by the batch's first frame."""

    def __init__(self, inner) -> None:
        super().__init__(inner)
        self.answers: dict[int, list] = {}

    def detect_frames(self, frames):
        self.answers[frames[0].index] = super().detect_frames(frames)
        return self.answers[frames[0].index]


def _lanes_leave_no_thread() -> bool:
    return _no_pipeline_threads() and not [t for t in threading.enumerate() if t.name.startswith("detect lane")]


def test_a_detector_with_two_lanes_runs_two_batches_at_once_and_the_tracks_stay_the_same(scene) -> None:
    files, config = scene
    serial = Answers(DetectorSource(config).for_video(files.video))
    _, expected = _run(scene, serial)
    lanes = TwoLanes(serial.answers, serial.model_sha256)
    outcome, found = _run(scene, lanes)
    assert lanes.most == 2 and all(name.startswith("detect lane") for name in lanes.threads)
    assert lanes.calls == serial.calls
    assert len(found) == len(expected) == 1
    assert found[0].track_id.tolist() == expected[0].track_id.tolist()
    assert (
        found[0].cls.tolist() == expected[0].cls.tolist()
        and found[0].n_points.tolist() == expected[0].n_points.tolist()
    )
    assert outcome.seconds["detect"] > 0
    assert _lanes_leave_no_thread()


def test_an_error_in_a_lane_reaches_the_caller_and_stops_every_thread(scene) -> None:
    files, config = scene
    serial = Answers(DetectorSource(config).for_video(files.video))
    _run(scene, serial)
    with pytest.raises(RuntimeError, match="detector broke"):
        _run(scene, TwoLanes(serial.answers, serial.model_sha256, fail_at=3))
    assert _lanes_leave_no_thread()
