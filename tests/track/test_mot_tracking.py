"""MOTChallenge det files in, track files out: a generated round trip, folder naming, and a real clip."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.common.motfile import read_mot, write_mot
from app.config import TrackerConfig
from app.errors import ConfigError
from app.track.mot_tracking import sequence_name, track_file, track_path


def write_two_cars(path: Path, n_frames: int = 40, gap: range = range(20, 23)) -> None:
    """Two cars crossing the frame in opposite lanes; car 0 is missed in ``gap``; frames 1-based; a low-score
    clutter box in frame 5. The last frames have no detections at all."""
    frame, xyxy, score, cls = [], [], [], []
    for f in range(1, n_frames - 4):
        for car, (y, vx, c) in enumerate([(50.0, 6.0, 0), (150.0, -5.0, 2)]):
            if car == 0 and f in gap:
                continue
            x = 20 + vx * f if vx > 0 else 400 + vx * f
            frame.append(f), xyxy.append([x, y, x + 50, y + 25]), score.append(0.8), cls.append(c)
    frame.append(5), xyxy.append([300, 300, 320, 310]), score.append(0.3), cls.append(1)
    write_mot(path, frame, np.full(len(frame), -1), xyxy, score, cls)


def test_track_file_round_trip(tmp_path):
    det = tmp_path / "clip.yolov5n.det.txt"
    write_two_cars(det)
    result = track_file(det, tmp_path / "out" / "clip.txt", TrackerConfig(), fps=25.0)
    assert (result.sequence, result.frames, result.tracks) == ("clip", 35, 2)
    assert result.detections == 2 * 35 - 3 + 1
    assert result.points == 2 * 35 - 3 and result.frames_per_s > 0
    assert json.loads(json.dumps(result.to_dict()))["out_path"] == str(tmp_path / "out" / "clip.txt")

    tracks = read_mot(result.out_path)
    assert len(tracks) == result.points
    assert sorted(np.unique(tracks.ids).tolist()) == [1, 2]
    for tid in (1, 2):
        mine = tracks.select(tracks.ids == tid)
        assert len(np.unique(mine.cls)) == 1  # each car stays in its lane, with its class
        assert mine.frame[0] == 1  # the tentative phase is in the file
    car0 = tracks.select(tracks.cls == 0)
    assert set(range(20, 23)).isdisjoint(car0.frame.tolist()) and car0.frame.max() == 35  # bridged the gap
    dets = read_mot(det)
    det0 = dets.select(dets.cls == 0)
    np.testing.assert_array_equal(car0.frame, det0.frame)  # written in frame order, one row per detection
    np.testing.assert_allclose(car0.xywh, det0.xywh, atol=0.01)  # the observed boxes, not the Kalman state


def test_track_path_on_a_folder_names_outputs_after_sequences(tmp_path):
    folder = tmp_path / "dets"
    folder.mkdir()
    write_two_cars(folder / "a.yolov5n.det.txt")
    write_two_cars(folder / "b.txt", n_frames=30)
    results = track_path(folder, tmp_path / "tracks", TrackerConfig(kf="xyah"), fps=10.0)
    assert [r.sequence for r in results] == ["a", "b"]
    assert sorted(p.name for p in (tmp_path / "tracks").iterdir()) == ["a.txt", "b.txt"]
    assert [r.tracks for r in results] == [2, 2]


def test_track_path_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        track_path(tmp_path / "missing", tmp_path, TrackerConfig(), 10.0)
    with pytest.raises(ConfigError, match="no \\*.txt"):
        track_path(tmp_path, tmp_path / "out", TrackerConfig(), 10.0)
    write_two_cars(tmp_path / "x.a.txt")
    write_two_cars(tmp_path / "x.b.txt")
    with pytest.raises(ConfigError, match="both sequence 'x'"):
        track_path(tmp_path, tmp_path / "out", TrackerConfig(), 10.0)
    with pytest.raises(ConfigError, match="fps"):
        track_file(tmp_path / "x.a.txt", tmp_path / "o.txt", TrackerConfig(), 0.0)
    write_two_cars(tmp_path / "y.txt")
    with pytest.raises(ConfigError, match="overwrite"):
        track_path(tmp_path / "y.txt", tmp_path, TrackerConfig(), 10.0)
    assert len(read_mot(tmp_path / "y.txt")) > 0


def test_sequence_name():
    assert sequence_name(Path("/d/video.yolov5n.det.txt")) == "video"
    assert sequence_name(Path("0000.txt")) == "0000"


@pytest.mark.parametrize("kf", ["xywh", "xyah"])
def test_real_clip_gives_sane_tracks(shared_data, tmp_path, kf):
    det = shared_data / "videos" / "saoyan_vehiclecounting" / "test.yolov5n.det.txt"
    result = track_file(det, tmp_path / "test.txt", TrackerConfig(kf=kf), fps=29.97)
    assert result.frames == 984
    tracks = read_mot(result.out_path)
    dets = read_mot(det)
    ids, lengths = np.unique(tracks.ids, return_counts=True)
    assert ids.tolist() == list(range(1, len(ids) + 1))  # dense ids
    assert 40 <= len(ids) <= 200  # a busy multi-lane road for 33 s, not one track per detection
    assert lengths.min() >= 6  # n_init hits at least
    assert np.median(lengths) > 25  # tracks last about a second or more
    assert len(tracks) > 0.8 * (dets.score >= 0.5).sum()  # most confident detections end up in a track
    assert (tracks.score >= 0.5).all()
    per_frame = np.unique(tracks.frame * 10_000 + tracks.ids).size
    assert per_frame == len(tracks)  # at most one point per track and frame


def test_a_det_file_in_frame_order_is_read_as_the_tracker_goes(tmp_path, monkeypatch):
    """A det file whose frames never go back is read a chunk at a time, never whole (a day's det file need not
    fit in memory); one out of order is read and sorted first; both give the same tracks file."""
    import app.detect.precomputed as precomputed

    det = tmp_path / "clip.txt"
    write_two_cars(det)
    lines = det.read_text().splitlines()
    shuffled = tmp_path / "shuffled.txt"  # frame 10's rows moved to the end, each frame's rows in their order
    tenth = [line for line in lines if line.startswith("10,")]
    shuffled.write_text("\n".join([line for line in lines if line not in tenth] + tenth) + "\n")
    expected = track_file(shuffled, tmp_path / "whole.txt", TrackerConfig(), fps=25.0)

    def whole_read(path):
        raise AssertionError(f"{path} was read whole")

    held = []
    serve = precomputed.PrecomputedDetections.frame_detections

    def serve_and_watch(self, index):
        held.append(self.held_rows)
        return serve(self, index)

    monkeypatch.setattr(precomputed, "read_mot", whole_read)
    monkeypatch.setattr(precomputed.PrecomputedDetections, "CHUNK_LINES", 10)
    monkeypatch.setattr(precomputed.PrecomputedDetections, "frame_detections", serve_and_watch)
    streamed = track_file(det, tmp_path / "streamed.txt", TrackerConfig(), fps=25.0)
    assert (streamed.frames, streamed.detections, streamed.points) == (35, len(lines), expected.points)
    assert (tmp_path / "streamed.txt").read_text() == (tmp_path / "whole.txt").read_text()
    assert 0 < max(held) <= 10 + 2  # a chunk and the rest of one frame at most
