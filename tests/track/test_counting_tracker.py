"""The counting preset: a lifecycle in seconds, association that survives gaps, batch refinement (issue 14)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.config import LifecycleConfig, RefinementConfig, TrackerConfig, load_job, tracker_preset
from app.track.association import ObservationCentric
from app.track.observation_matching import match_by_observation, reach_cost
from app.track.refine import Fragments, interpolate_gaps, link_fragments, refine_tracks
from app.track.tracker import Tracker
from app.values import Detections, TrackPoints

COUNTING = tracker_preset("counting")


def _box(cx: float, bottom: float, w: float = 40.0, h: float = 30.0) -> list[float]:
    return [cx - w / 2, bottom - h, cx + w / 2, bottom]


def _run(config: TrackerConfig, frames: list[list[list[float]]], fps: float, conf: float = 0.9):
    """Track per-frame box lists (frame i at i / fps seconds); returns the finished points and summary."""
    tracker = Tracker(config)
    for i, boxes in enumerate(frames):
        tracker.update(
            Detections.from_arrays(np.reshape(boxes, (-1, 4)), [conf] * len(boxes), [0] * len(boxes)), i, i / fps
        )
    return tracker.finish()


def _moving(fps: float, seconds: float, speed_px_s: float, missing: set[int] = frozenset()) -> list[list[list[float]]]:
    frames = []
    for i in range(int(seconds * fps)):
        frames.append([] if i in missing else [_box(50 + speed_px_s * i / fps, 200)])
    return frames


def test_paper_preset_is_the_default_tracker_config_and_the_job_default_is_counting():
    assert tracker_preset("paper") == TrackerConfig()
    assert load_job(None).tracker == COUNTING


def test_a_job_file_preset_starts_from_that_preset_and_its_keys_override_it(tmp_path):
    job = tmp_path / "job.toml"
    job.write_text('[tracker]\nn_init = 4\npreset = "paper"\n')
    assert load_job(job).tracker == TrackerConfig(lifecycle=LifecycleConfig(n_init=4))


@pytest.mark.parametrize("fps", [5.0, 10.0, 30.0])
def test_confirmation_takes_the_same_time_at_every_sampling_rate(fps):
    points, summary = _run(COUNTING, _moving(fps, 3.0, 60.0), fps)
    assert summary.track_id.tolist() == [1]
    # confirmed after confirm_s worth of hits, at least n_init: its points start at the first frame anyway
    tracker = Tracker(COUNTING)
    confirmed_at = None
    for i, boxes in enumerate(_moving(fps, 3.0, 60.0)):
        out = tracker.update(Detections.from_arrays(boxes, [0.9], [0]), i, i / fps)
        if len(out) and confirmed_at is None:
            confirmed_at = i / fps
    lifecycle = COUNTING.lifecycle
    assert lifecycle.confirm_s is not None
    assert confirmed_at == pytest.approx(max(lifecycle.confirm_s, (lifecycle.n_init - 1) / fps), abs=1.01 / fps)


def _first_output_frames(
    config: TrackerConfig, neighbour_dx: float, neighbour_conf: float, fps: float = 5.0
) -> dict[int, int]:
    """At ``fps``: a vehicle moving right and a second one ``neighbour_dx`` px ahead of it (20 x 30 px boxes, apart),
    detected at confidence 0.9 and ``neighbour_conf``; the frame each track id is first output in."""
    tracker, first = Tracker(config), {}
    for i in range(12):
        x = 50 + 4 * i
        boxes = [_box(x, 200, w=20.0), _box(x + neighbour_dx, 200, w=20.0)]
        dets = Detections.from_arrays(boxes, [0.9, neighbour_conf], [0, 0])
        for track_id in tracker.update(dets, i, i / fps).track_id.tolist():
            first.setdefault(track_id, i)
    return first


def test_a_young_track_in_a_crowd_needs_more_hits_before_it_is_confirmed():
    lifecycle = COUNTING.lifecycle
    assert lifecycle.crowded_n_init > lifecycle.n_init
    # 25 px apart with 30 px high boxes: each detection crowds the other, so both wait for crowded_n_init hits
    assert sorted(_first_output_frames(COUNTING, 25.0, 0.9).values()) == [lifecycle.crowded_n_init - 1] * 2
    # from 15 fps up those hits take less than confirm_s, so the crowd changes nothing at real clips' native rates
    crowded, apart = (sorted(_first_output_frames(COUNTING, dx, 0.9, 15.0).values()) for dx in (25.0, 60.0))
    assert crowded == apart and len(crowded) == 2
    # 60 px apart (2 heights): not crowded, confirmed after n_init hits as before
    assert sorted(_first_output_frames(COUNTING, 60.0, 0.9).values()) == [lifecycle.n_init - 1] * 2
    # a neighbour below min_conf could start no track: it crowds nobody (it only continues tracks itself)
    assert list(_first_output_frames(COUNTING, 25.0, 0.3).values()) == [lifecycle.n_init - 1]
    # off: the crowd changes nothing
    off = dataclasses.replace(COUNTING, lifecycle=dataclasses.replace(lifecycle, crowded_n_init=0))
    assert sorted(_first_output_frames(off, 25.0, 0.9).values()) == [lifecycle.n_init - 1] * 2


def test_a_two_frame_miss_does_not_split_a_track_at_5_fps():
    frames = _moving(5.0, 4.0, 150.0, missing={8, 9})
    unrefined = dataclasses.replace(COUNTING, refinement=dataclasses.replace(COUNTING.refinement, enabled=False))
    points, summary = _run(unrefined, frames, 5.0)
    assert summary.track_id.tolist() == [1]
    assert len(points) == len(frames) - 2


def _receding(n: int) -> list[list[list[float]]]:
    """A vehicle driving away at 5 fps seen from above: 80 px up the image in its first step, each frame 15 %
    smaller and slower (no IoU between consecutive boxes at first)."""
    return [[_box(300, 350 - sum(80 * 0.85**k for k in range(i)), w=60 * 0.85**i, h=70 * 0.85**i)] for i in range(n)]


def test_a_fast_vehicle_at_5_fps_is_followed_from_its_first_detection():
    # 1.1 box widths a frame: no IoU between consecutive boxes, nor with a newborn's prediction
    points, summary = _run(COUNTING, _moving(5.0, 3.0, 220.0), 5.0)
    assert summary.track_id.tolist() == [1] and len(points) == 15
    _, summary = _run(COUNTING, _receding(10), 5.0)
    assert summary.n_points.tolist() == [10]


def test_the_paper_preset_loses_a_receding_vehicle_at_5_fps():
    _, summary = _run(TrackerConfig(), _receding(10), 5.0)
    assert len(summary) == 0


def test_a_parked_vehicle_keeps_its_id_across_a_20_s_occlusion_while_a_bus_passes():
    fps, parked = 10.0, _box(300, 200)
    frames = []
    for i in range(int(30 * fps)):
        t = i / fps
        boxes = [] if 5.0 <= t < 25.0 else [parked]
        bus_x = -100 + 40 * (t - 5.0)  # a bus 160 px long drives past in front of it meanwhile
        if 5.0 <= t < 25.0 and -80 < bus_x < 700:
            boxes.append(_box(bus_x, 215, w=160, h=90))
        frames.append(boxes)
    points, summary = _run(COUNTING, frames, fps)
    car = np.all(np.abs(points.xyxy - np.float32(parked)) < 1, axis=1)
    parked_ids = np.unique(points.track_id[car])
    assert len(parked_ids) == 1
    assert points.t_seconds[points.track_id == parked_ids[0]].max() == pytest.approx(29.9)


def test_a_lost_moving_vehicle_is_forgotten_and_does_not_take_a_later_one():
    # a car leaves view at t=2 s; another appears at the same place 5 s later: two tracks
    fps = 10.0
    frames = [[_box(100 + 20 * i / fps, 200)] if i < 20 else [] for i in range(100)]
    frames += [[_box(100 + 20 * i / fps, 200)] for i in range(40)]
    _, summary = _run(COUNTING, frames, fps)
    assert len(summary) == 2


def test_low_confidence_boxes_continue_a_track_but_never_start_one():
    fps = 10.0
    tracker = Tracker(COUNTING)
    for i in range(40):
        conf = 0.9 if i < 10 else 0.3  # the vehicle is partly hidden from frame 10 on
        tracker.update(Detections.from_arrays([_box(50 + 3 * i, 200)], [conf], [0]), i, i / fps)
    tracker.update(Detections.from_arrays([_box(500, 100)], [0.3], [0]), 40, 4.0)
    points, summary = tracker.finish()
    assert summary.track_id.tolist() == [1]
    assert points.frame.max() == 39


def test_the_detector_hands_low_confidence_boxes_to_a_tracker_that_uses_them():
    config = load_job(None)
    assert config.detector.conf_threshold == 0.5
    assert config.detector_for_tracker().conf_threshold == COUNTING.association.low_conf
    paper = dataclasses.replace(config, tracker=TrackerConfig())
    assert paper.detector_for_tracker().conf_threshold == 0.5


def test_observation_stages_low_pass_and_recovery_against_the_last_observed_box():
    predicted = np.array([[0, 0, 10, 10], [100, 0, 110, 10]], np.float32)
    observed = np.array([[0, 0, 10, 10], [50, 0, 60, 10]], np.float32)  # track 1 drifted while coasting
    detections = np.array([[1, 0, 11, 10], [51, 0, 61, 10]], np.float32)
    high = np.array([False, True])
    matches, unmatched, free = match_by_observation(
        predicted, observed, np.array([True, True]), detections, high, 0.7, 0.5, recovery_iou=0.3
    )
    assert matches.tolist() == [[0, 0], [1, 1]] and unmatched.size == 0 and free.size == 0
    matches, _, free = match_by_observation(
        predicted, observed, np.array([True, True]), detections, high, 0.7, 0.5, recovery_iou=0.0
    )
    assert matches.tolist() == [[0, 0]] and free.tolist() == [1]


def test_reach_cost_scales_with_box_size_and_refuses_a_very_different_height():
    boxes = np.array([[0, 0, 40, 30]], np.float32)
    dets = np.array([[50, 0, 90, 30], [200, 0, 240, 30], [50, 0, 90, 90]], np.float32)
    cost = reach_cost(boxes, dets, reach=1.6)
    assert cost[0, 0] == pytest.approx(50 / (1.6 * 40))
    assert cost[0, 1] > 1 and cost[0, 2] > 1
    assert (reach_cost(boxes, dets, reach=0.0) > 1).all()


def _points(rows: list[tuple[int, int, list[float]]], fps: float = 10.0) -> TrackPoints:
    rows = sorted(rows, key=lambda r: (r[0], r[1]))
    return TrackPoints(
        np.array([r[0] for r in rows], np.int64),
        np.array([r[1] for r in rows], np.int64),
        np.array([r[1] / fps for r in rows]),
        np.array([r[2] for r in rows], np.float32),
        np.full(len(rows), 0.8, np.float32),
        np.zeros(len(rows), np.int64),
    )


def test_refinement_links_two_fragments_of_one_vehicle_and_fills_the_gap():
    # vehicle at 10 px/frame: frames 0-9 as track 1, unseen 10-14, frames 15-24 as track 2; track 3 elsewhere
    rows = [(1, f, _box(10 * f, 200)) for f in range(10)] + [(2, f, _box(10 * f, 200)) for f in range(15, 25)]
    rows += [(3, f, _box(400, 100 + 0 * f)) for f in range(12, 20)]
    points = _points(rows)
    frames = np.arange(25)
    config = RefinementConfig(link_max_gap_s=2.0, link_max_distance=1.0, interpolate_max_gap_s=0.0)
    refined = refine_tracks(points, frames, frames / 10.0, config)
    assert sorted(np.unique(refined.track_id).tolist()) == [1, 3]
    one = refined.track_id == 1
    assert refined.frame[one].tolist() == list(range(25))
    assert refined.interpolated[one].tolist() == [False] * 10 + [True] * 5 + [False] * 10
    filled = refined.xyxy[one][refined.frame[one] == 12][0]
    np.testing.assert_allclose(filled, _box(120, 200), atol=1e-4)
    assert refined.conf[refined.interpolated].max() == 0.0


def test_refinement_does_not_link_fragments_that_disagree():
    # second fragment moves the other way, or starts far away, or after the gap limit
    base = [(1, f, _box(10 * f, 200)) for f in range(10)]
    for second in (
        [(2, f, _box(200 - 10 * (f - 15), 200)) for f in range(15, 25)],
        [(2, f, _box(600 + 10 * f, 200)) for f in range(15, 25)],
        [(2, f, _box(10 * f, 200)) for f in range(40, 50)],
    ):
        fragments = Fragments.of(_points(base + second))
        assert link_fragments(fragments, max_gap_s=2.0, max_distance=1.0) == {}


def test_refinement_does_not_link_a_vehicle_to_one_going_the_other_way_where_it_left():
    """At a frame edge a leaving box slows as it is clipped and an entering one in the other lane grows from the
    same edge: their extrapolations meet, but a vehicle does not reverse across a gap (a false U-turn that lost
    both vehicles' movements). Standing fragments, whose jitter points anywhere, still link."""
    leaving = [(1, f, _box(66 - 3 * f, 200)) for f in range(12)]  # 1 box height a second, to the left, 1.1 s
    entering = [(2, f, _box(33 + 3 * (f - 13), 220)) for f in range(13, 25)]  # back to the right, 20 px lower
    assert link_fragments(Fragments.of(_points(leaving + entering)), max_gap_s=2.0, max_distance=1.0) == {}
    onward = [(2, f, _box(27 - 3 * (f - 13), 220)) for f in range(13, 25)]  # the same place, going on left
    assert link_fragments(Fragments.of(_points(leaving + onward)), max_gap_s=2.0, max_distance=1.0) == {1: 2}
    standing = [(1, f, _box(100 + (-1) ** f, 200)) for f in range(12)]
    jittered = [(2, f, _box(100 - (-1) ** f, 202)) for f in range(14, 26)]
    short = [(2, f, _box(33 + 3 * (f - 13), 220)) for f in range(13, 18)]  # 0.4 s: too short to trust its heading
    assert link_fragments(Fragments.of(_points(leaving + short)), max_gap_s=2.0, max_distance=1.0) == {1: 2}
    assert link_fragments(Fragments.of(_points(standing + jittered)), max_gap_s=2.0, max_distance=1.0) == {1: 2}


def test_a_lone_hit_borrows_the_velocity_of_the_fragment_it_may_continue():
    # 40 px/frame on a 30 px high box: after a 5-frame gap the lone hit is 6.7 box heights from where A was seen
    fast = [(1, f, _box(40 * f, 200)) for f in range(5)]
    lone = [(2, 9, _box(40 * 9, 200))]
    assert link_fragments(Fragments.of(_points(fast + lone)), max_gap_s=2.0, max_distance=1.0) == {1: 2}
    elsewhere = [(2, 9, _box(40 * 4, 200))]  # where A stopped: A's own velocity says it is 5.3 heights off
    assert link_fragments(Fragments.of(_points(fast + elsewhere)), max_gap_s=2.0, max_distance=1.0) == {}


def test_interpolation_inside_a_track_only_up_to_its_limit():
    points = _points([(1, 0, _box(0, 100)), (1, 3, _box(30, 100)), (1, 20, _box(200, 100))])
    frames = np.arange(21)
    filled = interpolate_gaps(points, frames, frames / 10.0, max_gap_s=0.5)
    assert filled.frame.tolist() == [0, 1, 2, 3, 20]
    assert filled.interpolated.tolist() == [False, True, True, False, False]


WEAK = dataclasses.replace(
    COUNTING,
    lifecycle=dataclasses.replace(COUNTING.lifecycle, tentative_max_gap_s=0.45),
    refinement=dataclasses.replace(
        COUNTING.refinement, rescue_min_hits=3, rescue_min_s=1.0, link_max_distance=2.0, rescue_min_density=0.2
    ),
)


def _refined(config: TrackerConfig, **settings: float) -> TrackerConfig:
    """``config`` with these refinement settings."""
    return dataclasses.replace(config, refinement=dataclasses.replace(config.refinement, **settings))


def _scattered(fps: float, seconds: float, speed_px_s: float, every: int) -> list[list[list[float]]]:
    """One vehicle moving right, detected only in every ``every``-th frame: never two hits in a row."""
    return [[_box(50 + speed_px_s * i / fps, 200)] if i % every == 0 else [] for i in range(int(seconds * fps))]


def test_the_batch_birth_makes_one_track_of_a_vehicle_seen_in_scattered_frames():
    frames = _scattered(10.0, 4.0, 60.0, every=3)  # 14 hits, each alone: no online confirmation
    points, summary = _run(COUNTING, frames, 10.0)
    assert len(summary) == 0  # the online rule never confirms it
    points, summary = _run(WEAK, frames, 10.0)
    assert summary.track_id.tolist() == [1] and summary.n_points.tolist() == [14]
    assert not points.interpolated.any()  # sparse hits are linked, not filled in


def test_the_batch_birth_drops_short_candidates_and_duplicates_of_a_confirmed_track():
    fps = 10.0
    blip = [[[300.0, 50.0, 330.0, 80.0]] if i in (5, 8, 11) else [] for i in range(40)]  # 3 hits within 0.6 s
    steady = _moving(fps, 4.0, 30.0)
    frames = [a + b for a, b in zip(steady, blip)]
    for i in (20, 23, 26, 29, 32):  # a second box on the followed vehicle, never matched to it
        frames[i].append([v + 3 for v in frames[i][0]])
    points, summary = _run(WEAK, frames, fps)
    assert summary.track_id.tolist() == [1] and summary.n_points.tolist() == [40]
    assert (points.xyxy[:, 0] < 250).all()  # neither the blip nor the duplicate became a track


def test_the_batch_birth_drops_a_chain_too_sparse_to_be_a_vehicle():
    frames = _scattered(10.0, 4.0, 40.0, every=7)  # 6 hits on one path over 3.5 s: one frame in six
    points, summary = _run(_refined(WEAK, rescue_min_density=0.0), frames, 10.0)
    assert summary.n_points.tolist() == [6]  # linked into one path, long and with hits enough
    points, summary = _run(WEAK, frames, 10.0)
    assert len(summary) == 0 and len(points) == 0  # but 6 of the 36 frames it spans: under 0.2
    points, summary = _run(_refined(WEAK, rescue_min_density=0.16), frames, 10.0)
    assert summary.n_points.tolist() == [6]


def test_the_batch_birth_is_off_in_both_presets_and_leaves_their_tracks_unchanged():
    assert COUNTING.refinement.rescue_min_hits == 0 and TrackerConfig().refinement.rescue_min_hits == 0
    frames = [a + b for a, b in zip(_moving(10.0, 3.0, 60.0), _scattered(10.0, 3.0, 40.0, every=3))]
    kept, _ = _run(COUNTING, frames, 10.0)
    again, _ = _run(_refined(COUNTING, rescue_min_s=5.0), frames, 10.0)  # inert while min_hits is 0
    assert kept.track_id.tolist() == again.track_id.tolist() and np.array_equal(kept.xyxy, again.xyxy)


def _lane_change_scene() -> list[list[list[float]]]:
    """A slow vehicle A (80 x 60 px) moving right along y = 200; at frame 6 it is missed and a box B appears
    60 px below where A is headed (reachable, but beside A, not ahead); then both are seen again."""
    frames = []
    for i in range(14):
        a = _box(100 + 10 * i, 200, 80, 60)
        b = _box(100 + 10 * 6, 260, 80, 60)
        frames.append([b] if i == 6 else [a, b] if i > 6 else [a])
    return frames


def test_a_lost_track_reaches_only_ahead_not_onto_a_neighbour_beside_it():
    fps = 5.0  # B is within reach (4 box sizes/s x 0.2 s x 80 px) of A's prediction but beyond IoU's
    points, _ = _run(COUNTING, _lane_change_scene(), fps)
    first = points.track_id[(points.frame == 0)][0]
    own = points.xyxy[points.track_id == first]
    assert (own[:, 3] == 200).all()  # A's track never took B's box
    anywhere = dataclasses.replace(
        COUNTING, association=dataclasses.replace(COUNTING.association, reach_max_angle_deg=180.0)
    )
    points, _ = _run(anywhere, _lane_change_scene(), fps)
    first = points.track_id[(points.frame == 0)][0]
    assert (points.xyxy[points.track_id == first][:, 3] == 260).any()  # without the heading gate it jumps


def test_the_heading_angle_is_0_ahead_half_beside_and_1_behind():
    tracker = Tracker(COUNTING)
    for i in range(4):
        tracker.update(Detections.from_arrays([_box(100 + 10 * i, 200)], [0.9], [0]), i, i / 10)
    ahead, beside, behind = _box(160, 200), _box(130, 260), _box(60, 200)
    angle = ObservationCentric.heading_angle(
        tracker.tracks, Detections.from_arrays([ahead, beside, behind], [0.9] * 3, [0] * 3)
    )
    assert angle.round(3).tolist() == [[0.0, 0.5, 1.0]]


def _fragments(rows: list[dict]) -> Fragments:
    """Fragments given end by end: each row's track_id, start/end time, centre and velocity (height 30 px)."""
    n = len(rows)
    vector = lambda key: np.array([r[key] for r in rows], np.float64)  # noqa: E731
    return Fragments(
        track_id=np.array([r["id"] for r in rows], np.int64),
        first=np.arange(n) * 10,
        last=np.arange(n) * 10 + 5,
        start_t=vector("t0"),
        end_t=vector("t1"),
        start_xy=vector("xy0"),
        end_xy=vector("xy1"),
        start_v=vector("v0"),
        end_v=vector("v1"),
        start_h=np.full(n, 30.0),
        end_h=np.full(n, 30.0),
        start_cls=np.zeros(n, np.int64),
        end_cls=np.zeros(n, np.int64),
    )


def test_a_short_fragment_in_the_gap_that_took_the_continuation_joins_the_chain():
    """The demo's car hidden twice: A (seen before the first occlusion), a short half-hidden piece B between the
    two, and C after. B -> C is the cheapest link and takes C; A -> B misses (B's first boxes were partial, its
    start velocity points back), so A was left without a successor and the vehicle's origin on A: B lies on the
    straight path from A's end to C's start, so the chain is A -> B -> C."""
    a = {"id": 1, "t0": 0.0, "t1": 1.0, "xy0": (20, 200), "xy1": (100, 200), "v0": (80, 0), "v1": (80, 0)}
    b = {"id": 2, "t0": 1.5, "t1": 2.0, "xy0": (150, 200), "xy1": (200, 200), "v0": (-100, 0), "v1": (100, 0)}
    c = {"id": 3, "t0": 3.0, "t1": 4.0, "xy0": (300, 200), "xy1": (400, 200), "v0": (100, 0), "v1": (100, 0)}
    assert link_fragments(_fragments([a, b, c]), max_gap_s=3.0, max_distance=1.0) == {1: 2, 2: 3}
    # 1.2 box heights beside A's path, heading for C: another vehicle's piece, which C continues
    aside = {**b, "xy0": (150, 235), "xy1": (200, 235), "v1": (100, -35)}
    assert link_fragments(_fragments([a, aside, c]), max_gap_s=3.0, max_distance=1.0) == {2: 3}
    long = {**b, "t0": 1.05, "t1": 2.2, "xy0": (110, 200), "xy1": (220, 200)}  # 1.15 s: a fragment in its own right
    assert link_fragments(_fragments([a, long, c]), max_gap_s=3.0, max_distance=1.0) == {2: 3}
    candidate = {**b, "id": -2}  # a batch-birth candidate (scattered hits of a weak detector): no second chance
    assert link_fragments(_fragments([a, candidate, c]), max_gap_s=3.0, max_distance=1.0) == {-2: 3}
