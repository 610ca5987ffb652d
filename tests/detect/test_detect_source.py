"""detect_source: videos and image folders -> MOTChallenge det files, checked against direct detection."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.common.motfile import read_mot
from app.config import DetectorConfig
from app.detect.source import detect_source
from app.errors import ConfigError, VideoError
from app.values import Detections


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
    [done] = detect_source(folder, detector, tmp_path / "out")
    path = done.det_file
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
    [done] = detect_source(video, detector, tmp_path / "out", sample_fps=5.0)
    path = done.det_file
    assert path.name == "clip.det.txt"
    rows = read_mot(path)
    assert sorted(set(rows.frame.tolist())) == [1, 3]  # source frames 0 and 2 at 5 of 10 fps
    assert (rows.cls == 0).all() and len(rows) >= 10


class _GreyLevel:
    """A stand-in detector: one box per image, its score the image's grey level / 255 (which image it was)."""

    config = DetectorConfig(batch_size=2)

    def detect(self, images: list[np.ndarray]) -> list[Detections]:
        return [Detections.from_arrays([[1, 1, 9, 9]], [image.mean() / 255], [0]) for image in images]


def _video(path, levels: list[int]) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for level in levels:
        writer.write(np.full((48, 64, 3), level, np.uint8))
    writer.release()


def test_folder_without_media_is_an_error(tmp_path):
    with pytest.raises(ConfigError, match="no images"):
        detect_source(tmp_path, _GreyLevel(), tmp_path / "out")


def test_images_are_frames_in_natural_name_order(tmp_path):
    folder = tmp_path / "seq"
    folder.mkdir()
    for name, level in (("frame_1.png", 10), ("frame_2.png", 20), ("frame_10.png", 100), ("frame_9.png", 90)):
        cv2.imwrite(str(folder / name), np.full((48, 64, 3), level, np.uint8))
    [done] = detect_source(folder, _GreyLevel(), tmp_path / "out")
    rows = read_mot(done.det_file)
    assert rows.frame.tolist() == [1, 2, 3, 4]
    np.testing.assert_allclose(rows.score * 255, [10, 20, 90, 100], atol=0.5)  # 9 before 10, not after 1


def test_an_image_of_another_size_fails_the_sequence(tmp_path):
    folder = tmp_path / "seq"
    folder.mkdir()
    cv2.imwrite(str(folder / "1.png"), np.zeros((48, 64, 3), np.uint8))
    cv2.imwrite(str(folder / "2.png"), np.zeros((96, 128, 3), np.uint8))
    with pytest.raises(VideoError, match="2.png: 128x96 where 1.png is 64x48"):
        detect_source(folder, _GreyLevel(), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_refused_before_anything_is_detected(tmp_path):
    videos = tmp_path / "videos"
    videos.mkdir()
    _video(videos / "a.avi", [50])
    _video(videos / "a.mp4", [60])
    with pytest.raises(ConfigError, match=r"a.avi and a.mp4 would both write a.det.txt"):
        detect_source(videos, _GreyLevel(), tmp_path / "out")
    (videos / "a.mp4").unlink()
    cv2.imwrite(str(videos / "still.png"), np.zeros((48, 64, 3), np.uint8))
    with pytest.raises(ConfigError, match="both images .* and videos"):
        detect_source(videos, _GreyLevel(), tmp_path / "out")
    (videos / "still.png").unlink()
    (tmp_path / "taken").write_text("")
    with pytest.raises(ConfigError, match="is a file, expected the folder"):
        detect_source(videos, _GreyLevel(), tmp_path / "taken")
    assert not (tmp_path / "out").exists()


def test_a_video_that_cannot_be_read_fails_alone(tmp_path):
    videos = tmp_path / "videos"
    videos.mkdir()
    _video(videos / "a.avi", [50, 50])
    (videos / "b.mp4").write_bytes(b"not a video")
    _video(videos / "c.avi", [70])
    done = detect_source(videos, _GreyLevel(), tmp_path / "out")
    assert [d.source.name for d in done] == ["a.avi", "b.mp4", "c.avi"]
    assert done[1].det_file is None and "b.mp4" in done[1].error
    assert [d.det_file.name for d in (done[0], done[2])] == ["a.det.txt", "c.det.txt"]
    assert len(read_mot(done[2].det_file)) == 1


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


def test_names_equal_as_numbers_keep_one_order():
    from pathlib import Path

    from app.detect.source import natural_order

    names = ["frame_10.jpg", "frame_02.jpg", "frame_2.jpg", "Frame_1.jpg", "frame_1.jpg"]
    assert [p.name for p in sorted(map(Path, names), key=natural_order)] == [
        "Frame_1.jpg", "frame_1.jpg", "frame_02.jpg", "frame_2.jpg", "frame_10.jpg",
    ]  # fmt: skip
