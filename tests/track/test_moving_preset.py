"""The ``moving`` preset: the counting preset for a camera that moves, whose young tracks must be seen in every sampled
frame for a second before they are vehicles (issue 28)."""

from __future__ import annotations

import dataclasses

import numpy as np
from click.testing import CliRunner

from app.cli import main
from app.cli_common import TRACKER_PRESETS as CLI_PRESETS
from app.config import TRACKER_PRESETS, load_job, tracker_preset
from app.track.tracker import Tracker
from app.values import Detections

FPS = 10.0


def _box(cx: float, bottom: float) -> list[float]:
    return [cx - 20, bottom - 30, cx + 20, bottom]


def _track_ids(preset: str, frames: list[list[list[float]]]) -> list[int]:
    """Track ids of the finished points of these per-frame box lists at 10 fps, one per point."""
    tracker = Tracker(tracker_preset(preset))
    for i, boxes in enumerate(frames):
        tracker.update(
            Detections.from_arrays(np.reshape(boxes, (-1, 4)), [0.9] * len(boxes), [0] * len(boxes)), i, i / FPS
        )
    points, _ = tracker.finish()
    return points.track_id.tolist()


def test_the_moving_preset_is_the_counting_preset_with_a_stricter_birth():
    counting, moving = tracker_preset("counting"), tracker_preset("moving")
    assert moving.preset == "moving" and load_job(None, {"tracker": {"preset": "moving"}}).tracker == moving
    assert dataclasses.replace(moving, preset="counting", lifecycle=counting.lifecycle) == counting
    assert moving.lifecycle == dataclasses.replace(
        counting.lifecycle, confirm_s=1.0, crowded_n_init=9, tentative_max_gap_s=0.08
    )
    assert CLI_PRESETS == TRACKER_PRESETS


def test_a_box_seen_every_other_frame_is_a_vehicle_on_a_fixed_camera_only():
    """On a moving camera a false box on the background slides through the image like a vehicle; one seen in every
    other frame confirms under the counting preset (a 0.15 s tentative gap) and not under the moving one."""
    flicker = [[_box(50 + 8 * i, 200)] if i % 2 == 0 else [] for i in range(40)]
    assert len(set(_track_ids("counting", flicker))) == 1
    assert _track_ids("moving", flicker) == []


def test_a_vehicle_seen_for_a_second_is_tracked_from_its_first_box_and_a_shorter_one_only_on_a_fixed_camera():
    seen_1_2_s = [[_box(50 + 8 * i, 200)] for i in range(12)]
    assert _track_ids("moving", seen_1_2_s) == [1] * 12
    seen_0_7_s = seen_1_2_s[:7]  # the saoyan far road's vehicles: the detector finds them for under a second
    assert _track_ids("counting", seen_0_7_s) == [1] * 7
    assert _track_ids("moving", seen_0_7_s) == []


def test_track_and_process_take_the_moving_preset(tmp_path):
    det = tmp_path / "seq.txt"
    rows = [f"{f},-1,{10 + 8 * f},100,40,30,0.9,-1,-1,-1" for f in range(1, 31)]
    rows += [f"{f},-1,{10 + 8 * f},200,40,30,0.9,-1,-1,-1" for f in range(1, 31, 2)]
    det.write_text("\n".join(rows) + "\n")
    ids = {}
    for preset in ("counting", "moving"):
        out = tmp_path / preset
        result = CliRunner().invoke(
            main, ["track", "--detections", str(det), "--out", str(out), "--preset", preset, "--fps", "10"]
        )
        assert result.exit_code == 0, result.output
        ids[preset] = {line.split(",")[1] for line in (out / "seq.txt").read_text().splitlines()}
    assert len(ids["counting"]) == 2 and len(ids["moving"]) == 1
    for command in ("process", "track"):
        (option,) = [param for param in main.commands[command].params if param.name == "preset"]
        assert tuple(option.type.choices) == TRACKER_PRESETS, command
