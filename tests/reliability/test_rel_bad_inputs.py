"""Hostile inputs beside the videos (sidecars, headers, names): each fails only its own video with a one-line
reason, the rest of the run goes on, and the reports still work on the database afterwards."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import pytest

from rel_support import Archive, assert_no_half_written_video, query, run_cli

SIDECARS = {
    "nested.avi": ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    "late-offset.avi": ('{"recorded_at": "9999-12-31T23:59:59-05:00"}', "is not between 1970 and 2100"),
    "early-offset.avi": ('{"recorded_at": "0001-01-01T00:00:00+05:00"}', "is not between 1970 and 2100"),
    "year-9999.avi": ('{"recorded_at": "9999-12-31T23:59:59"}', "is not between 1970 and 2100"),
}
"""Video name -> (its sidecar ``<name>.json``, words of its error). Each once aborted the run or the reports."""


def _with_fps(data: bytes, scale: int, rate: int) -> bytes:
    """An AVI whose stream header says ``rate / scale`` frames per second (``strh`` dwScale, dwRate)."""
    out = bytearray(data)
    at = out.index(b"strh") + 28  # 'strh', size, fccType, fccHandler, dwFlags, wPriority+wLanguage, dwInitialFrames
    out[at:at + 8] = struct.pack("<II", scale, rate)
    return bytes(out)


@pytest.fixture(scope="module")
def hostile(archive: Archive, tmp_path_factory) -> tuple[Archive, Path]:
    """One good clip of ``archive`` and a video for each hostile input, each with its own content and det file."""
    root = tmp_path_factory.mktemp("hostile")
    hostile = Archive(root)
    for folder in (hostile.videos, hostile.detections, hostile.zones):
        folder.mkdir()
    good = archive.clips()[0]
    shutil.copy(good, hostile.videos)
    shutil.copy(archive.zones / "cam1.yaml", hostile.zones)
    det = archive.detections / f"{good.stem}.txt"
    shutil.copy(det, hostile.detections)
    data = good.read_bytes()
    for i, (name, (sidecar, _)) in enumerate(SIDECARS.items()):
        (hostile.videos / name).write_bytes(data + bytes(i + 1))  # trailing bytes: its own content hash
        (hostile.videos / f"{name}.json").write_text(sidecar)
        shutil.copy(det, hostile.detections / f"{Path(name).stem}.txt")
    (hostile.videos / "slow.avi").write_bytes(_with_fps(data, 1_000_000_000, 1))  # 1e-9 fps
    shutil.copy(det, hostile.detections / "slow.txt")
    return hostile, good


def test_each_hostile_input_fails_alone_and_the_reports_still_work(hostile, tmp_path):
    archive, good = hostile
    db = tmp_path / "traffic.duckdb"
    result = run_cli(archive.process_args(db))
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    errors = dict(query(db, "SELECT regexp_extract(path, '[^/]+$'), error FROM videos WHERE status = 'failed'"))
    expected = {name: words for name, (_, words) in SIDECARS.items()}
    expected["slow.avi"] = "frame rate is 1e-09 fps, not between 0.01 and 1000"
    assert set(errors) == set(expected), errors
    for name, words in expected.items():
        assert words in errors[name] and "\n" not in errors[name], (name, errors[name])
    assert query(db, "SELECT regexp_extract(path, '[^/]+$') FROM videos WHERE status = 'done'") == [(good.name,)]
    assert_no_half_written_video(db)
    for kind in ("flows", "summary"):
        report = run_cli(["report", kind, "--db", str(db), "--out", str(tmp_path / f"{kind}.csv")])
        assert report.returncode == 0, report.stderr
