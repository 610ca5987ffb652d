"""Which det file belongs to a video (``process --detections DIR``): names matched literally, never another
video's file, and an ambiguous or missing one is that video's error."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.detect.precomputed import find_detection_file
from app.errors import InputFormatError


@pytest.fixture()
def folders(tmp_path: Path) -> tuple[Path, Path]:
    videos, dets = tmp_path / "videos", tmp_path / "det"
    videos.mkdir()
    dets.mkdir()
    for name in ("x [2].avi", "x.avi", "x.v2.avi", "y.avi", "z.avi", "w.avi"):
        (videos / name).write_bytes(b"")
    for name in ("x [2].yolov5n.det.txt", "x2.yolov5n.det.txt", "x.v2.det.txt", "z.txt", "z.yolov5n.det.txt",
                 "w.yolov5n.det.txt"):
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
