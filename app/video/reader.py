"""Video files -> metadata and a stream of frames, decoded by OpenCV one at a time.

The reader never holds a video in memory: ``read_frames`` yields one :class:`~app.values.Frame` at a time, and
frames dropped by sampling are only grabbed (``VideoCapture.grab``: demuxed, and decoded only as far as the codec
needs for the next frame), never converted into BGR images.

Example::

    info = probe(path)                       # a Video with its stream facts; VideoError if it is not usable
    for frame in read_frames(path, sample_fps=5.0, prefetch=8):
        ...                                  # frame.index is the source index, frame.t_seconds = index / fps
"""

from __future__ import annotations

import math
import os
from collections.abc import Generator
from dataclasses import replace
from pathlib import Path

import cv2

from app.config import MAX_FPS
from app.errors import VideoError
from app.values import Frame, Video
from app.video.prefetch import prefetched

FRAME_COUNT_TOLERANCE_FRACTION = 0.001
"""Share of the container's frame count a decode may fall short by and still count as complete.

OpenCV's ``CAP_PROP_FRAME_COUNT`` comes from the container header or from duration x fps, so it can be off by
a frame or two (one of the shared test clips reports 1700 and decodes 1699). A decode that stops within
``max(FRAME_COUNT_TOLERANCE_MIN, ceil(FRAME_COUNT_TOLERANCE_FRACTION * frame_count))`` frames of the end is
taken as complete: 2 frames for clips up to 2000 frames, 0.1 % beyond (108 frames, 3.6 s, for an hour at
30 fps). A truncated or corrupt file stops far earlier than that and is reported.
"""
FRAME_COUNT_TOLERANCE_MIN = 2


def frame_count_tolerance(frame_count: int) -> int:
    """How many frames short of ``frame_count`` a decode may stop and still be complete."""
    return max(FRAME_COUNT_TOLERANCE_MIN, math.ceil(FRAME_COUNT_TOLERANCE_FRACTION * frame_count))


def _check_file(path: Path) -> None:
    """Fail with one clear line for the cases OpenCV would only report as 'cannot open'."""
    if not path.exists():
        raise VideoError(f"{path}: no such file")
    if not path.is_file():
        raise VideoError(f"{path}: not a regular file")
    try:
        with path.open("rb") as handle:
            handle.read(1)
    except PermissionError as exc:
        raise VideoError(f"{path}: cannot read: permission denied") from exc
    except OSError as exc:
        raise VideoError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    if path.stat().st_size == 0:
        raise VideoError(f"{path}: empty file (0 bytes)")


def _sniff_container(head: bytes) -> tuple[str | None, str | None]:
    """(container, codec fourcc) from a file's first bytes, as far as the headers there tell; None when unknown."""

    def fourcc_at(i: int) -> str | None:
        code = head[i : i + 4]
        text = code.decode("latin-1")
        return text.strip() if len(code) == 4 and text.isprintable() and text.strip() else None

    if head[:4] == b"RIFF" and head[8:12] == b"AVI ":
        strh = head.find(b"strh")
        vids = head.find(b"vids", strh) if strh >= 0 else -1
        return "AVI", fourcc_at(vids + 4) if vids >= 0 else None
    if head[4:8] == b"ftyp":
        stsd = head.find(b"stsd")  # sample description: version/flags, count, entry size, then the codec
        return "MP4/QuickTime", fourcc_at(stsd + 16) if stsd >= 0 else None
    if head[:4] == b"\x1a\x45\xdf\xa3":
        return "Matroska/WebM", None
    return None, None


def _cannot_open(path: Path) -> VideoError:
    """Why FFmpeg refused ``path``: a known container whose codec this build cannot decode, or no video at all."""
    try:
        with path.open("rb") as handle:
            container, codec = _sniff_container(handle.read(1 << 16))
    except OSError:
        container, codec = None, None
    if container is None:
        return VideoError(f"{path}: not a readable video (no known video container; OpenCV/FFmpeg cannot open it)")
    what = f"codec {codec!r}" if codec else "its codec"
    return VideoError(
        f"{path}: not a readable video ({container} container, but {what} is not supported by this OpenCV/FFmpeg "
        "build, or the headers are damaged)"
    )


def quiet_decoder_logs() -> None:
    """Silence OpenCV's and FFmpeg's own log lines ("moov atom not found", "overread 8", "[ WARN:0] ...") on
    stderr: every problem they describe reaches the user as this module's one-line VideoError instead.
    FFmpeg's level is read when OpenCV first opens a file with it, so this runs before every open."""
    os.environ["OPENCV_FFMPEG_LOGLEVEL"] = "-8"  # AV_LOG_QUIET
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)


def _open_capture(path: Path) -> cv2.VideoCapture:
    # The FFmpeg backend explicitly: the default backend list also tries the image-sequence reader, which
    # treats some file names as printf patterns.
    quiet_decoder_logs()
    capture = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    if not capture.isOpened():
        capture.release()
        raise _cannot_open(path)
    return capture


def _fourcc_text(code: float) -> str:
    value = int(code)
    if value <= 0:
        return ""
    return value.to_bytes(4, "little").decode("latin-1").strip("\x00 ")


MIN_NATIVE_FPS = 0.01
"""Slowest native frame rate taken (one frame per 100 s, a time-lapse camera); a header giving less is broken."""


def probe(video: Video | Path | str) -> Video:
    """Open the file once and read its stream facts: ``video`` (or a new :class:`~app.values.Video` of the path)
    with ``fps`` (> 0), ``frame_count`` (> 0; may be off by a frame or two, see
    :data:`FRAME_COUNT_TOLERANCE_FRACTION`), ``width``, ``height`` and ``fourcc``. Raises :class:`VideoError` for
    anything unusable.

    Unusable: missing, not a file, unreadable, 0 bytes, not a video FFmpeg can open, a frame rate that is 0,
    undefined or implausible (outside [MIN_NATIVE_FPS, MAX_FPS]), 0 frames, or 0 x 0 frames. The message is one
    line naming the file.
    """
    known = video if isinstance(video, Video) else Video(Path(video))
    path = known.path
    _check_file(path)
    capture = _open_capture(path)
    try:
        fps = float(capture.get(cv2.CAP_PROP_FPS))
        frame_count = int(round(capture.get(cv2.CAP_PROP_FRAME_COUNT)))
        width = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH))
        height = int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
        fourcc = _fourcc_text(capture.get(cv2.CAP_PROP_FOURCC))
    finally:
        capture.release()
    if not math.isfinite(fps) or fps <= 0:
        raise VideoError(f"{path}: frame rate is {fps:g} fps (broken header or not a video)")
    if not MIN_NATIVE_FPS <= fps <= MAX_FPS:
        raise VideoError(
            f"{path}: frame rate is {fps:g} fps, not between {MIN_NATIVE_FPS:g} and {MAX_FPS:g} (broken header)"
        )
    if frame_count <= 0:
        raise VideoError(f"{path}: the container reports {frame_count} frames (empty or broken video)")
    if width <= 0 or height <= 0:
        raise VideoError(f"{path}: frame size is {width}x{height} (broken header)")
    return replace(known, fps=fps, frame_count=frame_count, width=width, height=height, fourcc=fourcc)


def sample_index(j: int, fps: float, sample_fps: float | None) -> int:
    """Source frame index kept for the ``j``-th sample: the frame nearest the target time ``j / sample_fps``.

    Frame ``i`` is shown at ``i / fps``, so the nearest one is ``round(j * fps / sample_fps)`` (halves round up,
    which keeps it deterministic). ``sample_fps`` None or >= ``fps`` keeps every frame (``j`` itself).
    """
    if sample_fps is None or sample_fps >= fps:
        return j
    return math.floor(j * fps / sample_fps + 0.5)


def read_frames(
    path: Path | str,
    sample_fps: float | None = None,
    *,
    keep_partial: bool = False,
    prefetch: int = 0,
    info: Video | None = None,
) -> Generator[Frame, None, None]:
    """Stream the frames of a video, optionally sampled to ``sample_fps``.

    Yields :class:`Frame` objects with the 0-based source index, ``t_seconds = index / fps`` and the BGR image
    (H, W, 3) uint8. With ``sample_fps`` below the native rate, the frame nearest each target time
    ``j / sample_fps`` is kept (:func:`sample_index`); the others are grabbed but never retrieved as images.

    The file is probed at call time (unless the caller passes its :func:`probe` result as ``info``), so a missing
    or unusable video raises :class:`VideoError` here, before iteration. A decode that stops more than
    :func:`frame_count_tolerance` frames before the container's frame
    count (a truncated or corrupt file) raises ``VideoError("<path>: decoding stopped at frame X of Y")`` once
    the decodable frames have been yielded, unless ``keep_partial`` is true, in which case the stream just ends.

    ``prefetch > 0`` decodes in a background thread, up to that many frames ahead, so decoding overlaps the
    consumer's work; errors reach the consumer in order, and closing the iterator (or dropping it after a
    ``break``) stops the thread.
    """
    if sample_fps is not None and not sample_fps > 0:
        raise ValueError(f"sample_fps must be > 0 or None, got {sample_fps}")
    if prefetch < 0:
        raise ValueError(f"prefetch must be >= 0, got {prefetch}")
    info = info if info is not None else probe(path)
    frames = _decode(info, sample_fps, keep_partial)
    return prefetched(frames, prefetch, name=f"decode {info.path.name}") if prefetch else frames


def _decode(info: Video, sample_fps: float | None, keep_partial: bool) -> Generator[Frame, None, None]:
    capture = _open_capture(info.path)
    try:
        index = 0  # source frames consumed so far
        j = 0  # samples emitted so far
        wanted = sample_index(0, info.fps, sample_fps)
        while True:
            if index == wanted:
                ok, image = capture.read()
                if not ok or image is None:
                    break
                yield Frame(index, index / info.fps, image)
                j += 1
                wanted = sample_index(j, info.fps, sample_fps)
            elif not capture.grab():  # skipped frame: no retrieve, no BGR conversion
                break
            index += 1
    finally:
        capture.release()
    shortfall = info.frame_count - index
    if shortfall > frame_count_tolerance(info.frame_count) and not keep_partial:
        hint = f" (no frame decodes: corrupt data, or codec {info.fourcc!r} unsupported)" if index == 0 else ""
        raise VideoError(f"{info.path}: decoding stopped at frame {index} of {info.frame_count}{hint}")
