"""Property-based tests of line crossings: speed, sampling, line angle and position never change the count."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from app.analytics.crossings import line_crossings
from app.analytics.zones import CountLine

from .helpers import track_points

MIN_DISTANCE = 3.0
PROPERTY = settings(max_examples=150, deadline=None)


@st.composite
def scenes(draw):
    """A random straight line segment and a unit normal pointing to its right side (image axes, y down)."""
    angle = draw(st.floats(0, 2 * math.pi))
    centre = np.array([draw(st.floats(200, 1700)), draw(st.floats(200, 900))])
    half = draw(st.floats(50, 600))
    along = np.array([math.cos(angle), math.sin(angle)])
    right = np.array([-along[1], along[0]])  # cross(along, right) > 0: the right side in image axes
    line = CountLine("l", (tuple(centre - half * along), tuple(centre + half * along)), ("to_right", "to_left"))
    hit = centre + draw(st.floats(-0.9, 0.9)) * half * along  # where a track will cross it
    return line, along, right, hit


def crossing_path(hit, along, right, sign, draw) -> np.ndarray:
    """A straight, evenly sampled path through ``hit`` from the ``-sign * right`` side to the other."""
    tilt = draw(st.floats(-1.2, 1.2))  # up to about 69 degrees off the normal
    heading = sign * (math.cos(tilt) * right + math.sin(tilt) * along)
    step = draw(st.floats(1.0, 200.0))
    before = draw(st.floats(MIN_DISTANCE + 0.5, 300.0)) / math.cos(tilt)  # path length before the line
    after = draw(st.floats(MIN_DISTANCE + 0.5, 300.0)) / math.cos(tilt)
    phase = draw(st.floats(0.0, 1.0))
    # Sample positions s along the heading: the first at least `before` behind the line, at any phase of the
    # sampling, the last at least `after` past it.
    first = -before - phase * step
    s = first + step * np.arange(math.ceil((after - first) / step) + 1)
    return hit + s[:, None] * heading


@given(scene=scenes(), sign=st.sampled_from([1, -1]), data=st.data(), fps=st.sampled_from([5.0, 12.5, 30.0]))
@PROPERTY
def test_a_straight_crossing_counts_exactly_once_in_the_right_direction(scene, sign, data, fps):
    line, along, right, hit = scene
    path = crossing_path(hit, along, right, sign, data.draw)
    found = line_crossings(track_points({1: path}, fps=fps), {}, [line], "bottom_center", MIN_DISTANCE)
    assert found.direction.tolist() == (["to_right"] if sign > 0 else ["to_left"])
    # The time lies within the step that crosses, and the line is drawn the other way round the name flips.
    side = (path - hit) @ right * sign
    k = int(np.flatnonzero(side >= 0)[0])
    slack = 1e-3 / fps  # boxes are float32: an anchor on the line may land a hair to either side
    assert (k - 1) / fps - slack <= found.t_seconds[0] <= k / fps + slack
    flipped = CountLine("l", line.points[::-1], line.directions)
    again = line_crossings(track_points({1: path}, fps=fps), {}, [flipped], "bottom_center", MIN_DISTANCE)
    assert again.direction.tolist() == (["to_left"] if sign > 0 else ["to_right"])


@given(scene=scenes(), data=st.data())
@PROPERTY
def test_wiggling_on_the_line_without_going_min_distance_past_counts_zero(scene, data):
    line, along, right, hit = scene
    n = data.draw(st.integers(2, 40))
    offsets = data.draw(st.lists(st.floats(-0.95 * MIN_DISTANCE, 0.95 * MIN_DISTANCE), min_size=n, max_size=n))
    drift = data.draw(st.lists(st.floats(-5, 5), min_size=n, max_size=n))
    wiggle = hit + np.asarray(offsets)[:, None] * right + np.cumsum(drift)[:, None] * 0.1 * along
    # Optionally arrive from, and leave to, the same side, far away.
    side = data.draw(st.sampled_from([0, 1, -1]))
    far = [hit + side * 200 * right] if side else []
    path = np.array(far + list(wiggle) + far)
    found = line_crossings(track_points({1: path}), {}, [line], "bottom_center", MIN_DISTANCE)
    assert len(found) == 0


@given(scene=scenes(), sign=st.sampled_from([1, -1]), data=st.data())
@PROPERTY
def test_a_u_turn_counts_once_each_way(scene, sign, data):
    line, along, right, hit = scene
    path = crossing_path(hit, along, right, sign, data.draw)
    back = crossing_path(hit, along, right, -sign, data.draw)
    found = line_crossings(track_points({1: np.r_[path, back]}), {}, [line], "bottom_center", MIN_DISTANCE)
    first, second = ("to_right", "to_left") if sign > 0 else ("to_left", "to_right")
    assert found.direction.tolist() == [first, second]


@given(scene=scenes(), sign=st.sampled_from([1, -1]), data=st.data(), n_tracks=st.integers(1, 6))
@PROPERTY
def test_many_tracks_are_counted_independently(scene, sign, data, n_tracks):
    line, along, right, hit = scene
    tracks = {tid: crossing_path(hit, along, right, sign, data.draw) for tid in range(n_tracks)}
    found = line_crossings(track_points(tracks), {}, [line], "bottom_center", MIN_DISTANCE)
    assert sorted(found.track_id.tolist()) == list(range(n_tracks))
    assert set(found.direction.tolist()) == {"to_right" if sign > 0 else "to_left"}


@st.composite
def x_monotone_polylines(draw):
    """A polyline drawn left to right across the screen (x strictly increasing), 2 to 8 vertices."""
    n = draw(st.integers(2, 8))
    xs = sorted(draw(st.lists(st.integers(0, 1900), min_size=n, max_size=n, unique=True)))
    ys = draw(st.lists(st.integers(300, 700), min_size=n, max_size=n))
    return CountLine("poly", tuple((float(x), float(y)) for x, y in zip(xs, ys)), ("down", "up"))


@given(line=x_monotone_polylines(), data=st.data(), down=st.booleans())
@PROPERTY
def test_a_vertical_track_crosses_a_left_to_right_polyline_once(line, data, down):
    """Any polyline drawn left to right: moving down the image is the first direction (SPEC 6), also when the track
    passes exactly through a vertex."""
    xs = [x for x, _ in line.points]
    x = data.draw(st.one_of(st.sampled_from(xs[1:-1] or xs[:1]), st.floats(xs[0] + 0.5, xs[-1] - 0.5)))
    if not xs[0] < x < xs[-1]:
        x = (xs[0] + xs[-1]) / 2
    step = data.draw(st.floats(1.0, 200.0))
    ys = np.arange(200.0 - data.draw(st.floats(0, step)), 800.0 + step, step)
    path = np.stack([np.full(len(ys), x), ys if down else ys[::-1]], 1)
    found = line_crossings(track_points({1: path}), {}, [line], "bottom_center", MIN_DISTANCE)
    assert found.direction.tolist() == (["down"] if down else ["up"])
