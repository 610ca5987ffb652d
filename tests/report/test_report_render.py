"""Annotated video: a synthetic clip stored with its ground-truth tracks, rendered back and read again."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from app.errors import DatabaseError
from app.report import render_video
from app.store import Database
from app.video.scene import SceneSpec
from app.video.synthetic import render_scene

from .report_builders import store_scene

SPEC = SceneSpec(duration_s=3.0, fps=10.0, seed=5, arrivals_per_min=80)


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory):
    return render_scene(SPEC, tmp_path_factory.mktemp("scene"))


def _frames(path: Path) -> list[np.ndarray]:
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, image = capture.read()
        if not ok:
            break
        frames.append(image)
    capture.release()
    return frames


def test_render_writes_every_frame_with_boxes(scene, tmp_path: Path) -> None:
    db = Database(tmp_path / "t.duckdb")
    db.ensure_schema()
    store_scene(db, scene, SPEC)
    result = render_video(scene.video, db.path, tmp_path / "annotated.mp4")
    assert result.frames == SPEC.frame_count and result.tracks > 0
    written = _frames(result.path)
    source = _frames(scene.video)
    assert len(written) == len(source) == SPEC.frame_count
    assert written[0].shape == source[0].shape
    # boxes, zones and the counts panel change the picture a lot more than mp4v's loss does
    assert all(np.abs(w.astype(int) - s.astype(int)).mean() > 3 for w, s in zip(written, source))
    panel = written[-1][8:40, 8:120].astype(int)
    assert panel.mean() < source[-1][8:40, 8:120].astype(int).mean()  # darkened behind the text


def test_a_render_stopped_midway_leaves_the_file_there_as_it_was(scene, tmp_path: Path, monkeypatch) -> None:
    import app.report.render as render_module

    db = Database(tmp_path / "t.duckdb")
    db.ensure_schema()
    store_scene(db, scene, SPEC)
    out = tmp_path / "keep.mp4"
    out.write_bytes(b"an earlier render")
    real = render_module.read_frames

    def interrupted(*args, **kwargs):
        for n, frame in enumerate(real(*args, **kwargs)):
            if n == 5:
                raise KeyboardInterrupt
            yield frame

    monkeypatch.setattr(render_module, "read_frames", interrupted)
    with pytest.raises(KeyboardInterrupt):
        render_video(scene.video, db.path, out)
    assert out.read_bytes() == b"an earlier render" and sorted(p.name for p in tmp_path.iterdir()) == [
        "keep.mp4",
        "t.duckdb",
    ]
    monkeypatch.setattr(render_module, "read_frames", real)
    assert render_video(scene.video, db.path, out).frames == SPEC.frame_count == len(_frames(out))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.mp4", "t.duckdb"]


def test_render_finds_a_moved_video_by_its_content(scene, tmp_path: Path) -> None:
    db = Database(tmp_path / "t.duckdb")
    db.ensure_schema()
    record = store_scene(db, scene, SPEC, path="/old/place/clip.avi")
    result = render_video(scene.video, db, tmp_path / "moved.mp4")
    assert result.video_id == record.video_id and result.frames == SPEC.frame_count


def test_render_refuses_a_video_the_database_does_not_know(scene, tmp_path: Path) -> None:
    db = Database(tmp_path / "t.duckdb")
    db.ensure_schema()
    with pytest.raises(DatabaseError, match="process it first"):
        render_video(scene.video, db.path, tmp_path / "x.mp4")


def test_boxes_are_held_over_the_frames_sampling_skipped() -> None:
    from app.report.render import _FramePoints, _sampling_step
    from app.values import TrackPoints

    frames = np.array([0, 3, 6, 3, 6], np.int64)
    points = TrackPoints(
        np.array([1, 1, 1, 2, 2], np.int64),
        frames,
        frames / 30.0,
        np.tile(np.array([[0, 0, 10, 10]], np.float32), (5, 1)),
        np.ones(5, np.float32),
        np.zeros(5, np.int64),
    )
    step = _sampling_step(points)
    assert step == 3
    held = _FramePoints(points, hold=step - 1)
    assert [sorted(held.at(f).tolist()) for f in range(10)] == [
        [0],
        [0],
        [0],
        [1, 3],
        [1, 3],
        [1, 3],
        [2, 4],
        [2, 4],
        [2, 4],
        [],
    ]


def test_the_panel_goes_to_the_corner_the_paths_cross_least() -> None:
    from app.report.drawing import quietest_corner

    shape, size = (360, 640), (200, 60)
    busy = {"top-left": (50, 30), "top-right": (590, 30), "bottom-left": (50, 330), "bottom-right": (590, 330)}
    for quiet, expected in [("bottom-right", (432, 292)), ("top-left", (8, 8)), ("bottom-left", (8, 292))]:
        paths = np.array([xy for corner, xy in busy.items() if corner != quiet for _ in range(5)], np.float64)
        assert quietest_corner(shape, size, paths) == expected, quiet
    assert quietest_corner(shape, size, np.zeros((0, 2))) == (8, 8)  # nothing to avoid: the top left


def test_arrows_carry_short_tags_that_the_panel_spells_out() -> None:
    from app.analytics.zones import CameraZones, CountLine, Polygon
    from app.report.drawing import blank_canvas, draw_zones
    from app.report.render import _panel

    line = CountLine("near", ((100.0, 200.0), (540.0, 200.0)), ("southbound", "northbound"))
    zone = Polygon("stop", ((200.0, 250.0), (440.0, 250.0), (440.0, 330.0), (200.0, 330.0)), ("dwell",))
    zones = CameraZones("c1", (640, 360), lines=(line,), polygons=(zone,))
    background = blank_canvas(640, 360)
    named, tagged = (draw_zones(background.copy(), zones, alpha=0.0, tags=tags) for tags in (False, True))
    changed = [int((np.abs(image.astype(int) - background).sum(axis=2) > 0).sum()) for image in (named, tagged)]
    assert changed[1] < 0.9 * changed[0], changed  # the names and roles covered more of the picture
    rows = _panel(
        ["near"], {"near": ["southbound", "northbound"]}, {"near": line.directions}, {("near", "southbound"): 4}
    )
    assert rows == ["near: 1 southbound 4  2 northbound 0"]
