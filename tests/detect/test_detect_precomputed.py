"""Which det file belongs to a video (``process --detections DIR``): names matched literally, never another
video's file, and an ambiguous or missing one is that video's error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.common.motfile import read_mot
from app.detect.precomputed import PrecomputedDetections, find_detection_file
from app.errors import InputFormatError
from app.values import Frame


@pytest.fixture()
def folders(tmp_path: Path) -> tuple[Path, Path]:
    videos, dets = tmp_path / "videos", tmp_path / "det"
    videos.mkdir()
    dets.mkdir()
    for name in ("x [2].avi", "x.avi", "x.v2.avi", "y.avi", "z.avi", "w.avi"):
        (videos / name).write_bytes(b"")
    for name in (
        "x [2].yolov5n.det.txt",
        "x2.yolov5n.det.txt",
        "x.v2.det.txt",
        "z.txt",
        "z.yolov5n.det.txt",
        "w.yolov5n.det.txt",
    ):
        (dets / name).write_text("")
    return videos, dets


def test_a_name_with_glob_characters_finds_its_own_file(folders):
    videos, dets = folders
    assert find_detection_file(dets, videos / "x [2].avi") == dets / "x [2].yolov5n.det.txt"
    assert find_detection_file(dets, videos / "w.avi") == dets / "w.yolov5n.det.txt"


def test_a_video_without_a_det_file_never_takes_another_videos(folders):
    videos, dets = folders
    assert find_detection_file(dets, videos / "x.v2.avi") == dets / "x.v2.det.txt"
    with pytest.raises(InputFormatError, match=r"x\.avi: no detections file x\.txt"):
        find_detection_file(dets, videos / "x.avi")  # x.v2.det.txt is the file of x.v2.avi
    with pytest.raises(InputFormatError, match="no detections file y.txt"):
        find_detection_file(dets, videos / "y.avi")


def test_two_files_that_could_be_a_videos_fail_it(folders):
    videos, dets = folders
    with pytest.raises(InputFormatError, match=r"z\.avi: more than one .*: z\.txt, z\.yolov5n\.det\.txt"):
        find_detection_file(dets, videos / "z.avi")


def _det_lines(n_frames: int, seed: int) -> list[str]:
    rng = np.random.default_rng(seed)
    return [
        f"{f},-1,{rng.uniform(0, 600):.2f},{rng.uniform(0, 300):.2f},40,30,{rng.uniform(0.3, 1):.3f},{k % 3},-1,-1"
        for f in range(1, n_frames + 1)
        for k in range(int(rng.integers(0, 4)))
    ]


@pytest.mark.parametrize("shuffled", [False, True], ids=["in-frame-order", "shuffled"])
def test_a_det_file_is_served_frame_by_frame_as_read_whole(tmp_path, monkeypatch, shuffled):
    lines = _det_lines(600, seed=1)
    if shuffled:
        lines = [lines[i] for i in np.random.default_rng(2).permutation(len(lines))]
    path = tmp_path / "v.txt"
    path.write_text("\n".join(lines) + "\n")
    whole = read_mot(path)  # a frame's rows in file order, as the whole-file reader served them
    monkeypatch.setattr(PrecomputedDetections, "CHUNK_LINES", 50)
    reader = PrecomputedDetections(path)
    held = 0
    for start in range(0, 600, 7):  # in batches, every other frame (sampling), as the job asks
        frames = [Frame(i, i / 10, np.zeros((1, 1, 3), np.uint8)) for i in range(start, min(start + 7, 600), 2)]
        for frame, dets in zip(frames, reader.detect_frames(frames)):
            mine = whole.frame == frame.index + 1
            assert np.array_equal(dets.xyxy, whole.xyxy[mine].astype(np.float32))
            assert np.array_equal(dets.conf, whole.score[mine].astype(np.float32))
            assert np.array_equal(dets.cls, whole.cls[mine])
        held = max(held, reader.held_rows)
    assert held <= (len(lines) if shuffled else 50 + 8)  # a file in frame order: one chunk, never the file


def test_class_ids_outside_traffic_jobs_are_refused_and_two_wheelers_kept_only_when_named(tmp_path):
    """A det file numbered as COCO (7 truck) would count every vehicle in a wrong class: it is refused, naming the
    frame and the id; two-wheelers (4, 5) are served only when ``extra_classes`` names them."""
    path = tmp_path / "v.txt"
    rows = [(1, 0), (1, 4), (2, 5), (2, -1), (3, 3)]
    path.write_text("".join(f"{f},-1,10,10,20,20,0.9,{c},-1,-1\n" for f, c in rows))
    served = lambda source: [source.frame_detections(i).cls.tolist() for i in range(3)]  # noqa: E731
    assert served(PrecomputedDetections(path)) == [[0, 4], [5, -1], [3]]
    assert served(PrecomputedDetections(path, extra_classes=("bicycle",))) == [[0], [5, -1], [3]]
    assert served(PrecomputedDetections(path, extra_classes=())) == [[0], [-1], [3]]
    path.write_text("1,-1,10,10,20,20,0.9,2,-1,-1\n2,-1,10,10,20,20,0.9,7,-1,-1\n")
    with pytest.raises(InputFormatError, match=r"v.txt: frame 2: class id 7 is none of traffic-job's \(0 car, 1 bus"):
        PrecomputedDetections(path).frame_detections(0)
