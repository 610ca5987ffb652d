"""Speeds: ground positions, the smoothed series, crossing and track speeds; against a synthetic scene's truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.analytics import line_crossings
from app.analytics.calibration import Calibration
from app.analytics.points import anchor_points
from app.analytics.speeds import crossing_speeds, inside_frame, smoothed_speed, speed_series, track_speeds
from app.analytics.zones import CountLine
from app.camera_file import load_zones
from app.common.motfile import read_mot
from app.values import TrackPoints, TrackSummary
from app.video.scene import SceneSpec, ground_from_image
from app.video.scene_truth import ground_speeds
from app.video.synthetic import render_scene
from tests.analytics.helpers import track_points

# 10 px per metre, no perspective: the simplest plane, so expected speeds are plain arithmetic.
FLAT = Calibration(
    ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0)), ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))
)
FRAME = (1000, 500)


def test_constant_and_accelerating_motion():
    t = np.arange(40) / 10.0
    steady = np.c_[100 + 150.0 * t, np.full_like(t, 300.0)]  # 15 m/s = 54 km/h
    braking = np.c_[100 + 10 * (12.0 * t - 1.0 * t**2), np.full_like(t, 200.0)]  # v = 12 - 2t m/s
    points = track_points({1: steady, 2: braking})
    series = speed_series(points, FLAT, FRAME, window_s=1.0)
    np.testing.assert_allclose(series.speed_kmh[points.track_id == 1], 54.0, rtol=1e-6)
    # The centred fit is exact for constant acceleration; at the ends the window is one-sided.
    inner = (points.track_id == 2) & (points.t_seconds >= 0.5) & (points.t_seconds <= 3.4)
    np.testing.assert_allclose(series.speed_kmh[inner], (12 - 2 * points.t_seconds[inner]) * 3.6, rtol=1e-6)
    np.testing.assert_allclose(series.ground[points.track_id == 1][:, 0], (100 + 150 * t) / 10, rtol=1e-6)
    means = track_speeds(points, series)
    assert means.track_id.tolist() == [1, 2]
    assert means.mean_speed_kmh[0] == pytest.approx(54.0)
    assert means.distance_m[0] == pytest.approx(15.0 * 3.9)


def test_points_at_the_border_and_sparse_windows_have_no_speed():
    boxes = np.array([[0, 10, 20, 40], [50, 10, 70, 40], [980, 10, 1000, 40]], np.float64)
    assert inside_frame(boxes, FRAME).tolist() == [False, True, False]
    tid = np.array([1, 1, 1, 2, 2])
    t = np.array([0.0, 0.1, 0.2, 0.0, 5.0])
    ground = np.c_[t * 10, np.zeros(5)]
    speed = smoothed_speed(tid, t, ground, np.ones(5, bool), window_s=1.0)
    np.testing.assert_allclose(speed[:3], 10.0)
    assert np.isnan(speed[3:]).all()  # two points 5 s apart: no window holds three


def test_crossing_speed_is_interpolated_at_the_crossing_time():
    t = np.arange(50) / 10.0
    x = 100 + 10 * (5.0 * t + 1.0 * t**2)  # v = 5 + 2t m/s
    points = track_points({7: np.c_[x, np.full_like(t, 300.0)]})
    line = CountLine("l", ((300.0, 100.0), (300.0, 400.0)), ("east", "west"))
    crossings = line_crossings(points, {7: 0}, [line])
    series = speed_series(points, FLAT, FRAME)
    (speed,) = crossing_speeds(crossings, points, series)
    t_cross = crossings.t_seconds[0]  # 5t + t^2 = 20 -> t = 2.62 s
    assert t_cross == pytest.approx((-5 + np.sqrt(25 + 80)) / 2, abs=0.01)
    assert speed == pytest.approx((5 + 2 * t_cross) * 3.6, rel=1e-3)


@pytest.fixture(scope="module")
def straight_scene(tmp_path_factory):
    """A 12 s clip with straight routes only, bus-stop stops included (braking and pulling away)."""
    spec = SceneSpec(duration_s=12.0, seed=5, arrivals_per_min=80.0, turn_fraction=0.0, stop_fraction=0.4)
    return render_scene(spec, tmp_path_factory.mktemp("speed_scene"))


def gt_points(path, jitter_px: float = 0.0) -> TrackPoints:
    gt = read_mot(path)
    order = np.lexsort((gt.frame, gt.ids))
    xyxy = np.c_[gt.xywh[:, :2], gt.xywh[:, :2] + gt.xywh[:, 2:]][order]
    xyxy = xyxy + np.random.default_rng(0).normal(0.0, jitter_px, xyxy.shape)
    frame = gt.frame[order] - 1
    return TrackPoints(
        gt.ids[order],
        frame,
        frame / 10.0,
        xyxy.astype(np.float32),
        np.ones(len(order), np.float32),
        gt.cls[order].astype(np.int64),
    )


def truth_speed_range(points: TrackPoints, track_id: int, t: float) -> tuple[float, float]:
    """(min, max) km/h of the scene's own speed of a track within half a second of ``t`` (from the exact ground
    plane, gt boxes without jitter)."""
    rows = points.track_id == track_id
    ground = ground_from_image(SceneSpec(), anchor_points(points.xyxy[rows]))
    speed = ground_speeds(points.track_id[rows], points.frame[rows], ground, 10.0) * 3.6
    near = np.abs(points.t_seconds[rows] - t) <= 0.5
    return float(speed[near].min()), float(speed[near].max())


@pytest.mark.parametrize("jitter_px", [0.0, 1.0])
def test_speeds_on_a_synthetic_scene_are_within_3_percent_of_truth(straight_scene, jitter_px):
    truth = json.loads(straight_scene.truth.read_text())
    zones = load_zones(straight_scene.zones)
    assert zones.calibration is not None and zones.calibration.residuals_m().max() < 0.02
    exact = gt_points(straight_scene.gt)
    points = gt_points(straight_scene.gt, jitter_px)
    series = speed_series(points, zones.calibration, zones.frame_size, zones.anchor)
    crossings = line_crossings(points, TrackSummary.from_points(points), zones.lines, zones.anchor)
    measured = crossing_speeds(crossings, points, series)
    expected = {(e["track_id"], e["line"], e["direction"]): e["speed_kmh"] for e in truth["line_crossings"]}
    steady, unsteady = [], []
    for i in range(len(crossings)):
        key = (int(crossings.track_id[i]), crossings.line_id[i], crossings.direction[i])
        if key not in expected:
            continue
        low, high = truth_speed_range(exact, key[0], crossings.t_seconds[i])
        # A follower that closes up on its leader changes speed within one frame in the generator; no 1 s
        # smoothing follows that, so such crossings are held to the range of speeds around them instead.
        (steady if high <= 1.03 * low else unsteady).append((measured[i], expected[key], low, high))
    assert len(steady) + len(unsteady) >= max(10, 0.9 * len(expected))  # the counting rule may differ at an end
    assert len(steady) >= 0.8 * (len(steady) + len(unsteady))
    got, want, _, _ = np.array(steady).T
    assert np.abs(got / want - 1).max() < 0.03
    for got, _, low, high in unsteady:
        assert 0.97 * low <= got <= 1.03 * high
    means = track_speeds(points, series)
    truth_means = truth["mean_speed_kmh"]
    # Over a short track the one-sided windows at its ends weigh in; over 3 s they do not.
    ratio = [
        v / truth_means[str(k)]
        for k, v, d in zip(means.track_id, means.mean_speed_kmh, means.duration_s)
        if str(k) in truth_means and d >= 3.0
    ]
    assert len(ratio) >= 10 and np.abs(np.array(ratio) - 1).max() < 0.03
