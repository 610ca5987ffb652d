"""detect_source: videos and image folders -> MOTChallenge det files, checked against direct detection."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.common.motfile import read_mot
from app.detect.source import detect_source
from app.errors import VideoError


@pytest.fixture(scope="module")
def detector(vehicle_detector):
    return vehicle_detector


@pytest.fixture(scope="module")
def road(yolov5n_dir) -> np.ndarray:
    return cv2.imread(str(yolov5n_dir / "saoyan_test_frame300.png"))


def test_image_folder_gives_one_file_with_1_based_frames(detector, road, tmp_path):
    folder = tmp_path / "seq01"
    folder.mkdir()
    frames = [road, np.ascontiguousarray(road[:, ::-1]), np.full_like(road, 114)]
    for i, image in enumerate(frames):
        cv2.imwrite(str(folder / f"{i:04d}.png"), image)
    (folder / "notes.txt").write_text("ignored")
    [path] = detect_source(folder, detector, tmp_path / "out")
    assert path == tmp_path / "out" / "seq01.det.txt"
    rows = read_mot(path)
    direct = detector.detect(frames)
    assert set(rows.frame.tolist()) == {1, 2}  # the grey frame has no vehicles
    for number, dets in enumerate(direct, start=1):
        mine = rows.select(rows.frame == number)
        assert len(mine) == len(dets)
        order = np.argsort(-dets.conf)
        np.testing.assert_allclose(mine.xyxy, dets.xyxy[order], atol=0.011)
        assert (mine.ids == -1).all() and (mine.cls == dets.cls[order]).all()
    first = path.read_text().splitlines()[0].split(",")
    assert len(first) == 10 and first[1] == "-1" and first[-2:] == ["-1", "-1"]


def test_video_frames_are_numbered_by_source_index(detector, road, tmp_path):
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (road.shape[1], road.shape[0]))
    for _ in range(4):
        writer.write(road)
    writer.release()
    [path] = detect_source(video, detector, tmp_path / "out", sample_fps=5.0)
    assert path.name == "clip.det.txt"
    rows = read_mot(path)
    assert sorted(set(rows.frame.tolist())) == [1, 3]  # source frames 0 and 2 at 5 of 10 fps
    assert (rows.cls == 0).all() and len(rows) >= 10


def test_folder_without_media_is_an_error(detector, tmp_path):
    with pytest.raises(VideoError, match="no images"):
        detect_source(tmp_path, detector, tmp_path / "out")


def test_first_frames_of_a_real_clip_match_the_reference_det_file(detector, shared_data):
    """The shared det files hold the reference YOLOv5n's vehicles (rect 640, conf 0.25) on every frame."""
    from itertools import islice

    from app.video.reader import read_frames

    folder = shared_data / "videos" / "saoyan_vehiclecounting"
    reference = read_mot(folder / "test.yolov5n.det.txt")
    frames = list(islice(read_frames(folder / "test.mp4"), 4))
    for frame, dets in zip(frames, detector.detect([f.image for f in frames])):
        want = reference.select(reference.frame == frame.index + 1)
        order = np.lexsort((want.xyxy[:, 0], -want.score))
        got = np.lexsort((dets.xyxy[:, 0], -dets.conf))
        assert len(dets) == len(want) > 0, frame.index
        np.testing.assert_array_equal(dets.cls[got], want.cls[order])
        np.testing.assert_allclose(dets.xyxy[got], want.xyxy[order], atol=0.02)
        np.testing.assert_allclose(dets.conf[got], want.score[order], atol=1e-3)
