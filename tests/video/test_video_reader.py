"""probe and read_frames: metadata, streaming, sampling, prefetch, and one-line errors for bad files."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.errors import VideoError
from app.video.reader import frame_count_tolerance, probe, read_frames, sample_index


def test_probe_reads_the_synthetic_clip_metadata(short_clip: Path) -> None:
    info = probe(short_clip)
    assert info.path == short_clip
    assert info.fps == pytest.approx(10.0)
    assert info.frame_count == 60
    assert (info.width, info.height) == (640, 360)
    assert info.fourcc == "MJPG"
    assert info.duration_s == pytest.approx(6.0)


def test_read_frames_streams_every_frame_with_index_and_time(short_clip: Path) -> None:
    frames = list(read_frames(short_clip))
    assert [f.index for f in frames] == list(range(60))
    assert [f.t_seconds for f in frames] == pytest.approx([i / 10.0 for i in range(60)])
    assert all(f.image.shape == (360, 640, 3) and f.image.dtype == np.uint8 for f in frames)
    # Real content, and it changes: traffic moves.
    assert frames[0].image.std() > 10
    assert np.abs(frames[0].image.astype(int) - frames[30].image.astype(int)).mean() > 1.0


def test_sampling_10_fps_to_5_keeps_every_other_frame(short_clip: Path) -> None:
    full = {f.index: f.image for f in read_frames(short_clip)}
    sampled = list(read_frames(short_clip, sample_fps=5.0))
    assert [f.index for f in sampled] == list(range(0, 60, 2))
    assert [f.t_seconds for f in sampled] == pytest.approx([i / 10.0 for i in range(0, 60, 2)])
    # The kept frames are the source frames themselves, decoded identically.
    assert all(np.array_equal(f.image, full[f.index]) for f in sampled)


@pytest.mark.parametrize("sample_fps", [10.0, 30.0, None])
def test_sampling_at_or_above_the_native_rate_keeps_all_frames(short_clip: Path, sample_fps) -> None:
    assert [f.index for f in read_frames(short_clip, sample_fps=sample_fps)] == list(range(60))


def test_sampling_3_fps_keeps_the_frame_nearest_each_target(short_clip: Path) -> None:
    indices = [f.index for f in read_frames(short_clip, sample_fps=3.0)]
    # Targets j/3 s -> source frames round(j * 10 / 3): 0, 3.33->3, 6.67->7, 10, 13.33->13, ...
    assert indices[:6] == [0, 3, 7, 10, 13, 17]
    assert len(indices) == 18  # targets 0 .. 17/3 s lie inside the 6 s clip


@given(
    fps=st.floats(1.0, 120.0),
    ratio=st.floats(1.0001, 50.0),
    j=st.integers(0, 10_000),
)
def test_sample_index_is_the_nearest_frame_and_increasing(fps: float, ratio: float, j: int) -> None:
    sample_fps = fps / ratio
    i = sample_index(j, fps, sample_fps)
    # Frame i is shown at i / fps: it is within half a frame of the target time.
    assert abs(i / fps - j / sample_fps) <= 0.5 / fps + 1e-9
    assert sample_index(j + 1, fps, sample_fps) > i


def test_prefetch_gives_the_same_frames(short_clip: Path) -> None:
    plain = [(f.index, f.image) for f in read_frames(short_clip, sample_fps=5.0)]
    ahead = [(f.index, f.image) for f in read_frames(short_clip, sample_fps=5.0, prefetch=3)]
    assert [i for i, _ in ahead] == [i for i, _ in plain]
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(ahead, plain))


def _decode_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("decode ")]


def test_prefetch_thread_stops_when_the_consumer_stops_early(short_clip: Path) -> None:
    frames = read_frames(short_clip, prefetch=2)
    for frame in frames:
        if frame.index == 3:
            break
    assert _decode_threads(), "the decoding thread should still be parked on its full queue"
    frames.close()
    deadline = time.monotonic() + 5.0
    while _decode_threads() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not _decode_threads()


def test_missing_file_is_a_video_error(tmp_path: Path) -> None:
    missing = tmp_path / "nope.mp4"
    with pytest.raises(VideoError, match="nope.mp4: no such file"):
        probe(missing)
    with pytest.raises(VideoError, match="no such file"):
        read_frames(missing)  # raised at call time, before iteration


def test_zero_byte_file_is_a_video_error(tmp_path: Path) -> None:
    empty = tmp_path / "empty.avi"
    empty.write_bytes(b"")
    with pytest.raises(VideoError, match=r"empty.avi: empty file \(0 bytes\)"):
        probe(empty)


def test_text_file_is_not_a_video(tmp_path: Path) -> None:
    text = tmp_path / "notes.mp4"
    text.write_text("this is not a video\n" * 50)
    with pytest.raises(VideoError, match="notes.mp4: not a readable video") as raised:
        read_frames(text)
    assert "\n" not in str(raised.value)


def test_directory_is_not_a_video(tmp_path: Path) -> None:
    with pytest.raises(VideoError, match="not a regular file"):
        probe(tmp_path)


def test_unreadable_file_is_a_video_error(tmp_path: Path, short_clip: Path, monkeypatch) -> None:
    locked = tmp_path / "locked.avi"
    shutil.copy(short_clip, locked)
    locked.chmod(0)
    try:
        if os.access(locked, os.R_OK):
            # Root reads files whatever their mode: have the OS refusal raised as it would be for a user.
            real_open = Path.open

            def refuse(self: Path, *args, **kwargs):
                if self == locked:
                    raise PermissionError(13, "Permission denied", str(self))
                return real_open(self, *args, **kwargs)

            monkeypatch.setattr(Path, "open", refuse)
        with pytest.raises(VideoError, match="locked.avi: cannot read: permission denied"):
            probe(locked)
    finally:
        locked.chmod(0o644)


def test_video_with_no_frames_is_a_video_error(tmp_path: Path) -> None:
    path = tmp_path / "zero_frames.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    writer.release()
    assert path.stat().st_size > 0
    with pytest.raises(VideoError, match="zero_frames.avi: the container reports 0 frames"):
        probe(path)


@pytest.fixture()
def truncated_clip(tmp_path: Path, short_clip: Path) -> Path:
    """The short clip cut to half its bytes, as an interrupted copy leaves it."""
    data = short_clip.read_bytes()
    path = tmp_path / "truncated.avi"
    path.write_bytes(data[: len(data) // 2])
    return path


def test_truncated_file_raises_after_the_decodable_frames(truncated_clip: Path) -> None:
    assert probe(truncated_clip).frame_count == 60  # the header still promises the full clip
    seen = []
    with pytest.raises(VideoError, match=r"truncated.avi: decoding stopped at frame (\d+) of 60") as raised:
        for frame in read_frames(truncated_clip):
            seen.append(frame.index)
    stopped_at = int(raised.value.args[0].rsplit("frame ", 1)[1].split(" ")[0])
    assert 10 < len(seen) < 50
    assert stopped_at == len(seen)
    assert seen == list(range(len(seen)))


def test_truncated_file_with_keep_partial_just_ends(truncated_clip: Path) -> None:
    indices = [f.index for f in read_frames(truncated_clip, keep_partial=True)]
    assert 10 < len(indices) < 50
    assert indices == list(range(len(indices)))


def test_truncated_file_error_crosses_the_prefetch_thread(truncated_clip: Path) -> None:
    seen = []
    with pytest.raises(VideoError, match="decoding stopped at frame"):
        for frame in read_frames(truncated_clip, sample_fps=5.0, prefetch=2):
            seen.append(frame.index)
    assert seen and seen == list(range(0, 2 * len(seen), 2))
    assert not _decode_threads()


def test_frame_count_tolerance_is_small() -> None:
    assert frame_count_tolerance(100) == 2
    assert frame_count_tolerance(1700) == 2
    assert frame_count_tolerance(108_000) == 108  # one hour at 30 fps: 3.6 s


def test_bad_arguments_are_rejected(short_clip: Path) -> None:
    with pytest.raises(ValueError, match="sample_fps"):
        read_frames(short_clip, sample_fps=0.0)
    with pytest.raises(ValueError, match="prefetch"):
        read_frames(short_clip, prefetch=-1)


# Real footage from ../shared: an H.264 MP4 and an MPEG-4 AVI.


def test_probe_and_sample_a_real_h264_clip(shared_data: Path) -> None:
    path = shared_data / "videos" / "saoyan_vehiclecounting" / "test.mp4"
    info = probe(path)
    assert (info.width, info.height, info.frame_count) == (640, 360, 984)
    assert info.fps == pytest.approx(29.97, abs=0.01)
    assert info.fourcc.lower() in {"h264", "avc1"}
    frames = list(read_frames(path, sample_fps=5.0))
    assert len(frames) == pytest.approx(info.duration_s * 5.0, abs=1.0)
    indices = np.array([f.index for f in frames])
    assert np.all(np.diff(indices) >= 5) and np.all(np.diff(indices) <= 7)
    targets = np.arange(len(frames)) / 5.0
    assert np.all(np.abs(indices / info.fps - targets) <= 0.5 / info.fps + 1e-9)
    assert [f.t_seconds for f in frames] == pytest.approx(list(indices / info.fps))
    assert frames[-1].image.shape == (360, 640, 3)


def test_read_every_frame_of_a_real_avi(shared_data: Path) -> None:
    path = shared_data / "videos" / "vehicle_detection_haarcascades" / "video1.avi"
    info = probe(path)
    assert (info.width, info.height, info.frame_count) == (320, 240, 500)
    assert info.fps == pytest.approx(15.0, abs=0.01)
    count = 0
    for frame in read_frames(path, prefetch=4):
        assert frame.index == count
        count += 1
    assert count == 500


def test_a_header_one_frame_long_is_within_tolerance(shared_data: Path) -> None:
    # This clip's header says 1700 frames and 1699 decode: complete, not truncated.
    path = shared_data / "videos" / "bgslibrary" / "video03.avi"
    assert probe(path).frame_count == 1700
    assert sum(1 for _ in read_frames(path, sample_fps=1.0)) == 29  # 0 .. 28 s of a 28.3 s clip


QUIET_PROBE = """
import sys
from app.errors import VideoError
from app.video.reader import probe, read_frames
for path in sys.argv[1:]:
    try:
        list(read_frames(probe(path).path))
    except VideoError as exc:
        print(exc)
"""


def test_decoder_problems_reach_stderr_only_as_our_errors(short_clip: Path, tmp_path: Path) -> None:
    """FFmpeg's and OpenCV's own lines ("moov atom not found", "[ WARN:0] ...", "overread") stay out."""
    not_video, truncated = tmp_path / "notes.mp4", tmp_path / "cut.avi"
    not_video.write_text("a shopping list\n" * 50)
    truncated.write_bytes(short_clip.read_bytes()[:30_000])
    done = subprocess.run(
        [sys.executable, "-c", QUIET_PROBE, str(not_video), str(truncated)], capture_output=True, text=True, timeout=120
    )
    assert done.stderr == ""
    assert "notes.mp4: not a readable video" in done.stdout and "cut.avi: decoding stopped" in done.stdout
