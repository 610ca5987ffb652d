"""The synthetic scene: a readable clip whose gt.txt, zones.yaml and truth.json agree with each other and with
a brute-force recount done here from the ground-truth boxes."""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest
import yaml

from app import CLASS_NAMES
from app.common.motfile import read_mot
from app.config import InputConfig
from app.video.reader import probe, read_frames
from app.video.scene import LANE_ANCHOR_Y, SceneSpec, depth_scale
from app.video.sprites import random_look
from app.video.start_time import video_origin
from app.video.synthetic import SceneFiles, noisy_detections, render_scene

W, H = 640, 360
"""Frame size of the busy scene (``busy_spec``, tests/video/conftest.py)."""


@pytest.fixture(scope="module")
def n_frames(busy_spec: SceneSpec) -> int:
    assert (busy_spec.width, busy_spec.height) == (W, H)
    return busy_spec.frame_count


@pytest.fixture(scope="module")
def truth(busy_scene: SceneFiles) -> dict:
    return json.loads(busy_scene.truth.read_text())


@pytest.fixture(scope="module")
def zones(busy_scene: SceneFiles) -> dict:
    return yaml.safe_load(busy_scene.zones.read_text())


@pytest.fixture(scope="module")
def gt(busy_scene: SceneFiles):
    return read_mot(busy_scene.gt)


def _tracks(gt) -> dict[int, np.ndarray]:
    """Row indices of every id, in frame order."""
    order = np.lexsort((gt.frame, gt.ids))
    ids = gt.ids[order]
    return {int(i): order[ids == i] for i in np.unique(ids)}


def _anchors(gt) -> np.ndarray:
    return np.stack([gt.xywh[:, 0] + gt.xywh[:, 2] / 2, gt.xywh[:, 1] + gt.xywh[:, 3]], axis=1)


def _left_of(p0, p1, point) -> bool:
    """The SPEC's rule, written from its own example: walking along a line drawn left to right across the
    screen, the upper side is on the left. Rotating that picture gives: left <=> the 2-D cross product
    (p1 - p0) x (point - p0) is negative in image coordinates (y pointing down)."""
    return (p1[0] - p0[0]) * (point[1] - p0[1]) - (p1[1] - p0[1]) * (point[0] - p0[0]) < 0


def test_the_left_rule_matches_the_spec_example() -> None:
    assert _left_of((0, 0), (100, 0), (50, -10))  # upper side of a left-to-right line is its left
    assert not _left_of((0, 0), (100, 0), (50, 10))


def test_the_video_is_a_readable_mjpg_clip_named_for_camera_and_start(
    busy_scene: SceneFiles, busy_spec: SceneSpec, n_frames: int
) -> None:
    info = probe(busy_scene.video)
    assert (info.fourcc, info.frame_count, info.width, info.height) == ("MJPG", n_frames, W, H)
    assert info.fps == pytest.approx(busy_spec.fps)
    assert sum(1 for _ in read_frames(busy_scene.video, sample_fps=2.0)) == 40
    origin = video_origin(busy_scene.video, InputConfig())
    assert (origin.camera_id, origin.start_source) == ("synth", "filename")


def test_gt_rows_are_well_formed(gt, truth, n_frames: int) -> None:
    assert len(gt) == truth["gt_rows"] == sum(t["n_rows"] for t in truth["tracks"])
    assert gt.frame.min() >= 1 and gt.frame.max() <= n_frames
    assert np.all(gt.ids >= 1)
    assert np.all(gt.score == 1)
    assert set(np.unique(gt.cls)) <= {0, 1, 2, 3}
    x, y, w, h = gt.xywh.T
    assert np.all((w > 0) & (h > 0))
    assert np.all((x >= 0) & (y >= 0) & (x + w <= W + 1e-6) & (y + h <= H + 1e-6))  # clipped to the frame
    assert len({(f, i) for f, i in zip(gt.frame, gt.ids)}) == len(gt)  # one row per vehicle and frame
    assert np.all((gt.visibility >= 0) & (gt.visibility <= 1))
    # Occlusion really happens, and most rows are unoccluded.
    assert 0.02 < np.mean(gt.visibility < 1) < 0.5
    assert np.mean(gt.visibility < 0.5) > 0.005
    for rows in _tracks(gt).values():  # a vehicle is in view on consecutive frames, with one class
        assert np.all(np.diff(gt.frame[rows]) == 1)
        assert len(set(gt.cls[rows])) == 1


def test_vehicle_counts_match_the_gt_ids(gt, truth) -> None:
    tracks = _tracks(gt)
    per_class = Counter(CLASS_NAMES[int(gt.cls[rows[0]])] for rows in tracks.values())
    assert truth["vehicles"]["total"] == len(tracks) == len(truth["tracks"])
    assert truth["vehicles"]["per_class"] == {name: per_class.get(name, 0) for name in CLASS_NAMES}
    assert all(per_class[name] > 0 for name in CLASS_NAMES)


def test_zones_file_has_the_spec_shape(zones) -> None:
    assert zones["camera"] == "synth"
    assert zones["frame_size"] == [W, H]
    assert zones["anchor"] == "bottom_center"
    points = [p for item in zones["lines"] + zones["polygons"] for p in item["points"]]
    assert all(0 <= x <= W - 1 and 0 <= y <= H - 1 for x, y in points)
    lines = {line["id"]: line for line in zones["lines"]}
    assert len(lines["count_line"]["points"]) >= 2 and len(lines["count_line"]["directions"]) == 2
    roles = defaultdict(set)
    for polygon in zones["polygons"]:
        assert len(polygon["points"]) >= 3
        for role in polygon["roles"]:
            roles[role].add(polygon["id"])
    assert roles["dwell"] and len(roles["origin"]) >= 2 and len(roles["destination"]) >= 3


def test_count_line_spans_every_lane(zones) -> None:
    line = next(item for item in zones["lines"] if item["id"] == "count_line")
    ys = [p[1] for p in line["points"]]
    assert min(ys) < min(LANE_ANCHOR_Y) and max(ys) > max(LANE_ANCHOR_Y)


def _recount(gt, line: dict) -> dict[tuple[int, str], int]:
    """Brute force: walk each track's anchors (from the gt boxes) and note each step across the segment."""
    (ax, ay), (bx, by) = line["points"][0], line["points"][-1]
    assert len(line["points"]) == 2
    anchors = _anchors(gt)
    events = {}
    for tid, rows in _tracks(gt).items():
        for r0, r1 in zip(rows[:-1], rows[1:]):
            p, q = anchors[r0], anchors[r1]
            left0, left1 = _left_of((ax, ay), (bx, by), p), _left_of((ax, ay), (bx, by), q)
            if left0 == left1:
                continue
            # Where the step meets the infinite line must lie on the drawn segment.
            d0 = (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax)
            d1 = (bx - ax) * (q[1] - ay) - (by - ay) * (q[0] - ax)
            meet = p + d0 / (d0 - d1) * (q - p)
            u = ((meet[0] - ax) * (bx - ax) + (meet[1] - ay) * (by - ay)) / ((bx - ax) ** 2 + (by - ay) ** 2)
            if 0 <= u <= 1:
                direction = line["directions"][0] if left0 else line["directions"][1]
                assert (tid, direction) not in events, "a vehicle crosses a line once"
                events[(tid, direction)] = int(gt.frame[r1]) - 1
    return events


@pytest.mark.parametrize("line_id", ["count_line", "north_exit", "south_exit"])
def test_line_crossings_equal_a_brute_force_recount(gt, truth, zones, line_id: str) -> None:
    line = next(item for item in zones["lines"] if item["id"] == line_id)
    recount = _recount(gt, line)
    listed = {(e["track_id"], e["direction"]): e["frame"] for e in truth["line_crossings"] if e["line"] == line_id}
    assert listed == recount
    classes = {t["id"]: t["class"] for t in truth["tracks"]}
    counts = {d: {name: 0 for name in CLASS_NAMES} for d in line["directions"]}
    for tid, direction in recount:
        counts[direction][classes[tid]] += 1
    assert truth["line_counts"][line_id] == counts
    assert sum(sum(c.values()) for c in counts.values()) > 0


def test_direction_names_follow_the_spec_rule(gt, truth) -> None:
    """Eastbound vehicles move right and southbound vehicles move down: check the names against motion."""
    anchors = _anchors(gt)
    rows_of = _tracks(gt)
    for event in truth["line_crossings"]:
        rows = rows_of[event["track_id"]]
        step = anchors[rows[-1]] - anchors[rows[0]]
        expected = {
            "eastbound": step[0] > 0,
            "westbound": step[0] < 0,
            "southbound": step[1] > 0,
            "northbound": step[1] < 0,
        }[event["direction"]]
        assert expected, event


def test_every_vehicle_that_passes_the_count_line_is_counted_once(gt, truth) -> None:
    anchors = _anchors(gt)
    passed = {
        tid for tid, rows in _tracks(gt).items() if (anchors[rows[0], 0] - 320) * (anchors[rows[-1], 0] - 320) < 0
    }
    counted = Counter(e["track_id"] for e in truth["line_crossings"] if e["line"] == "count_line")
    assert set(counted) == passed
    assert set(counted.values()) == {1}
    # Both directions carry traffic.
    assert all(sum(by_class.values()) > 0 for by_class in truth["line_counts"]["count_line"].values())


def test_dwell_at_the_bus_stop_equals_a_recount(gt, truth, zones, busy_spec: SceneSpec) -> None:
    polygon = np.array(next(p for p in zones["polygons"] if p["id"] == "bus_stop")["points"])
    x0, y0 = polygon.min(axis=0)
    x1, y1 = polygon.max(axis=0)
    assert len(polygon) == 4  # a rectangle, so "inside" is a plain comparison here
    anchors = _anchors(gt)
    inside = (anchors[:, 0] > x0) & (anchors[:, 0] < x1) & (anchors[:, 1] > y0) & (anchors[:, 1] < y1)
    recount = {}
    for tid, rows in _tracks(gt).items():
        frames = gt.frame[rows][inside[rows]] - 1
        if len(frames):
            assert np.all(np.diff(frames) == 1)  # one visit: the anchor only moves forward
            recount[tid] = (int(frames[0]), int(frames[-1]))
    listed = {v["track_id"]: (v["enter_frame"], v["exit_frame"]) for v in truth["dwell"]}
    assert listed == recount
    for visit in truth["dwell"]:
        assert visit["dwell_s"] == pytest.approx((visit["exit_frame"] - visit["enter_frame"]) / busy_spec.fps)
        assert visit["truncated"] == (visit["exit_frame"] == busy_spec.frame_count - 1)
    # Vehicles that stop stand there at least their stop time (unless the clip ends first).
    stops = {t["id"]: t["stop_s"] for t in truth["tracks"] if t["stops"]}
    stood = [v for v in truth["dwell"] if v["track_id"] in stops and not v["truncated"] and not v["starts_inside"]]
    assert stood, "the busy scene has a complete bus-stop dwell"
    assert all(v["dwell_s"] >= stops[v["track_id"]] for v in stood)
    assert max(v["dwell_s"] for v in truth["dwell"]) >= busy_spec.stop_s[0]


def test_movements_follow_the_routes_and_turns_exist(truth, n_frames: int) -> None:
    zone_of_end = {"west": "west_end", "east": "east_end", "north": "north_road", "south": "south_road"}
    tracks = {t["id"]: t for t in truth["tracks"]}
    od = Counter()
    for move in truth["movements"]:
        track = tracks[move["track_id"]]
        assert move["from"] == zone_of_end[track["entry"]]
        assert move["to"] == zone_of_end[track["exit"]]
        assert move["class"] == track["class"]
        assert move["end_s"] > move["start_s"]
        od[move["from"], move["to"]] += 1
    assert {(a, b): n for a, row in truth["od_matrix"].items() for b, n in row.items()} == dict(od)
    assert od["east_end", "north_road"] > 0 and od["west_end", "south_road"] > 0
    assert od["east_end", "west_end"] > 0 and od["west_end", "east_end"] > 0
    # Tracks complete within the clip (entered at an edge after frame 0, left before the end) all have one.
    complete = {t["id"] for t in truth["tracks"] if t["first_frame"] > 0 and t["last_frame"] < n_frames - 1}
    assert complete <= {m["track_id"] for m in truth["movements"]}


def test_some_vehicles_move_more_than_15_px_per_frame(gt) -> None:
    anchors = _anchors(gt)
    steps = [np.hypot(*np.diff(anchors[rows], axis=0).T).max() for rows in _tracks(gt).values() if len(rows) > 1]
    assert max(steps) > 15


def test_classes_differ_in_size(gt) -> None:
    """Side views on the lanes, unoccluded and unclipped, sizes corrected for the depth of their lane."""
    bottom = gt.xywh[:, 1] + gt.xywh[:, 3]
    on_lane = np.min(np.abs(bottom[:, None] - np.array(LANE_ANCHOR_Y)[None, :]), axis=1) < 0.01
    whole = (gt.visibility == 1) & (gt.xywh[:, 0] > 0) & (gt.xywh[:, 0] + gt.xywh[:, 2] < W)
    scale = depth_scale(bottom)
    length, height = {}, {}
    for c, name in enumerate(CLASS_NAMES):
        m = on_lane & whole & (gt.cls == c)
        assert m.sum() > 10, name
        length[name] = np.median(gt.xywh[m, 2] / scale[m])
        height[name] = np.median(gt.xywh[m, 3] / scale[m])
    assert length["car"] < length["van"] < min(length["truck"], length["bus"])
    assert height["car"] < height["van"] < min(height["truck"], height["bus"])
    assert length["truck"] > 1.6 * length["van"]


def test_boxes_are_tight_around_the_drawn_vehicles(busy_scene: SceneFiles, gt) -> None:
    """Inside an unoccluded box the frame differs from the same place on a frame with no vehicle there;
    just outside the box's sides it does not."""
    frames = {f.index: f.image.astype(np.int16) for f in read_frames(busy_scene.video, sample_fps=5.0)}
    xyxy = gt.xyxy
    checked = 0
    for r in np.flatnonzero((gt.visibility == 1) & (gt.xywh[:, 2] > 40)):
        f = int(gt.frame[r]) - 1
        x0, y0, x1, y1 = np.round(xyxy[r]).astype(int)
        if f not in frames or x0 < 6 or x1 > W - 6:
            continue
        band = np.array([x0 - 6, y0, x1 + 6, y1])

        def in_band(g: int, band: np.ndarray = band) -> np.ndarray:
            """Rows of frame g whose box (or shadow, just below it) reaches into the band."""
            return (
                (gt.frame == g + 1)
                & (xyxy[:, 0] < band[2])
                & (xyxy[:, 2] > band[0])
                & (xyxy[:, 1] < band[3])
                & (xyxy[:, 3] + 8 > band[1])
            )

        if np.count_nonzero(in_band(f)) != 1:  # only this vehicle near its box
            continue
        empty = next((g for g in frames if not np.any(in_band(g))), None)
        if empty is None:
            continue
        diff = np.abs(frames[f] - frames[empty]).mean(axis=2)
        inside = diff[y0 + 2 : y1 - 2, x0 + 2 : x1 - 2].mean()
        beside = np.concatenate(
            [diff[y0 : y1 - 6, x0 - 6 : x0 - 2].ravel(), diff[y0 : y1 - 6, x1 + 2 : x1 + 6].ravel()]
        )
        assert inside > 20 and beside.mean() < 6, (r, inside, beside.mean())
        checked += 1
        if checked == 12:
            break
    assert checked >= 5


def test_vehicle_looks_vary() -> None:
    bodies = {random_look(seed).body for seed in range(60)}
    assert len(bodies) >= 50


def test_rendering_is_deterministic_for_a_seed(tmp_path: Path) -> None:
    spec = SceneSpec(duration_s=3.0, seed=11, arrivals_per_min=120.0, warmup_s=5.0)
    first = render_scene(spec, tmp_path / "a")
    again = render_scene(spec, tmp_path / "b")
    other = render_scene(SceneSpec(duration_s=3.0, seed=12, arrivals_per_min=120.0, warmup_s=5.0), tmp_path / "c")
    for name in ("gt", "zones", "truth"):
        assert getattr(first, name).read_bytes() == getattr(again, name).read_bytes(), name
    assert first.video.read_bytes() == again.video.read_bytes()
    assert first.gt.read_bytes() != other.gt.read_bytes()
    assert first.gt.stat().st_size > 0


def test_other_frame_sizes_scale_the_scene(tmp_path: Path) -> None:
    spec = SceneSpec(width=320, height=180, duration_s=2.0, seed=5, arrivals_per_min=120.0)
    files = render_scene(spec, tmp_path, camera="small-cam")
    info = probe(files.video)
    assert (info.width, info.height, info.frame_count) == (320, 180, 20)
    assert files.video.name.startswith("small-cam_")
    zones = yaml.safe_load(files.zones.read_text())
    assert zones["frame_size"] == [320, 180]
    count_line = next(item for item in zones["lines"] if item["id"] == "count_line")
    assert count_line["points"][0] == [160.0, 150.0]
    rows = read_mot(files.gt)
    assert len(rows) > 0 and rows.xyxy[:, 2].max() <= 320 and rows.xyxy[:, 3].max() <= 180


def test_bad_specs_and_camera_names_are_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="class_mix"):
        SceneSpec(class_mix=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="fps"):
        SceneSpec(fps=0.0)
    with pytest.raises(ValueError, match="camera id"):
        render_scene(SceneSpec(duration_s=1.0), tmp_path, camera="bad name")


def test_noisy_detections_drop_jitter_and_score(busy_scene: SceneFiles, gt, tmp_path: Path) -> None:
    det = read_mot(noisy_detections(busy_scene.gt, tmp_path / "det.txt", drop=0.0, jitter_px=2.0, seed=1))
    assert len(det) == len(gt)
    assert np.all(det.ids == -1)
    assert np.array_equal(det.frame, gt.frame) and np.array_equal(det.cls, gt.cls)
    assert np.all((det.score >= 0.6) & (det.score <= 1.0))
    free = (gt.xywh[:, 0] > 10) & (gt.xywh[:, 1] > 10)  # away from the clamp at the frame's top and left
    jitter = (det.xywh - gt.xywh)[free]
    assert jitter.std() == pytest.approx(2.0, rel=0.1)
    assert abs(jitter.mean()) < 0.2

    dropped = read_mot(noisy_detections(busy_scene.gt, tmp_path / "det2.txt", drop=0.3, seed=2))
    expected = 0.7 * len(gt)
    assert abs(len(dropped) - expected) < 4 * np.sqrt(len(gt) * 0.3 * 0.7)
    seen = read_mot(noisy_detections(busy_scene.gt, tmp_path / "det3.txt", drop=0.0, min_visibility=0.5))
    assert len(seen) == int(np.sum(gt.visibility >= 0.5))


def test_an_empty_road_renders_with_empty_ground_truth(tmp_path: Path) -> None:
    files = render_scene(SceneSpec(duration_s=1.0, arrivals_per_min=0.0), tmp_path)
    assert probe(files.video).frame_count == 10
    assert files.gt.read_text() == ""
    truth = json.loads(files.truth.read_text())
    assert truth["vehicles"]["total"] == 0 and truth["line_crossings"] == [] and truth["tracks"] == []
