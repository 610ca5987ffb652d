"""The appearance path (eqs. 13-16) with a fake embedder: it keeps identities where motion alone swaps them."""

from __future__ import annotations

import numpy as np
import pytest

from app.common.boxes import box_iou
from app.config import AppearanceConfig, LifecycleConfig, TrackerConfig
from app.track.embedder import Embedder
from app.track.tracker import Tracker
from app.values import Detections
from tests.fake_embedders import TruthEmbedder, WrongWidthEmbedder

IMAGE = np.zeros((8, 8, 3), np.uint8)


def meet_and_turn_back(n_frames: int = 60, meet: int = 30, speed: float = 4.0) -> list[np.ndarray]:
    """(2, 4) true boxes per frame: A drives right and B left along nearly the same line; they meet, overlap
    and both turn back. A constant-velocity model expects each to carry on through the other."""
    frames = []
    for f in range(n_frames):
        s = f if f <= meet else 2 * meet - f
        xa, xb = 20 + speed * s, 20 + speed * (2 * meet - s)
        frames.append(np.array([[xa, 100, xa + 40, 130], [xb, 102, xb + 40, 132]], np.float32))
    return frames


def ids_on_each_object(embedder: TruthEmbedder | None, z: float = 0.5) -> tuple[list[int], list[int]]:
    """The track id on object A and on object B in every frame where both are output."""
    tracker = Tracker(
        TrackerConfig(lifecycle=LifecycleConfig(n_init=3), appearance=AppearanceConfig(appearance_weight_z=z)), embedder
    )
    on_a, on_b = [], []
    for f, truth in enumerate(meet_and_turn_back()):
        if embedder is not None:
            embedder.truth = truth
        out = tracker.update(Detections.from_arrays(truth, [0.9, 0.9], [0, 0]), f, f / 25, IMAGE)
        if len(out) == 2:
            obj = box_iou(out.xyxy, truth).argmax(axis=1)
            on_a.append(int(out.track_id[obj == 0][0]))
            on_b.append(int(out.track_id[obj == 1][0]))
    return on_a, on_b


def test_fake_embedder_satisfies_the_protocol():
    assert isinstance(TruthEmbedder(), Embedder)


def test_motion_only_swaps_identities_when_the_objects_turn_back():
    on_a, on_b = ids_on_each_object(None)
    assert len(set(on_a)) == 2 and len(set(on_b)) == 2  # an id switch on each object
    assert on_a[0] == on_b[-1] and on_b[0] == on_a[-1]


def test_appearance_keeps_identities_through_the_same_scene():
    embedder = TruthEmbedder()
    on_a, on_b = ids_on_each_object(embedder)
    assert set(on_a) == {1} and set(on_b) == {2}
    assert len(on_a) >= 55  # no frames lost either
    assert embedder.calls == 60  # one batched call per frame


@pytest.mark.parametrize("with_appearance", [False, True])
def test_appearance_picks_the_right_detection_among_two_inside_the_motion_gate(with_appearance):
    embedder = TruthEmbedder()
    tracker = Tracker(TrackerConfig(lifecycle=LifecycleConfig(n_init=2)), embedder if with_appearance else None)
    box = np.array([[100, 100, 160, 130]], np.float32)
    for f in range(4):
        embedder.truth = box + [4 * f, 0, 4 * f, 0]
        tracker.update(Detections.from_arrays(embedder.truth, [0.9], [0]), f, f / 10, IMAGE)
    # frame 4: a stranger (object 1) exactly where the track is predicted, our object (0) 5 px behind
    embedder.truth = np.concatenate([box + [11, 0, 11, 0], box + [16, 0, 16, 0]]).astype(np.float32)
    out = tracker.update(Detections.from_arrays(embedder.truth[::-1], [0.9, 0.9], [0, 0]), 4, 0.4, IMAGE)
    expected = embedder.truth[0] if with_appearance else embedder.truth[1]
    assert out.track_id.tolist() == [1]
    np.testing.assert_allclose(out.xyxy[0], expected)
    assert len(tracker.tracks) == 2  # the other detection started a tentative track


def test_embedder_needs_the_image_and_the_right_shape():
    detections = Detections.from_arrays([[0, 0, 10, 10]], [0.9], [0])
    with pytest.raises(ValueError, match="image"):
        Tracker(TrackerConfig(), TruthEmbedder()).update(detections, 0, 0.0)
    with pytest.raises(ValueError, match="shape"):
        Tracker(TrackerConfig(), WrongWidthEmbedder()).update(detections, 0, 0.0, IMAGE)


def test_with_z_one_the_cost_is_motion_but_the_appearance_gate_still_holds():
    # eq. 16 with z = 1 drops d_cos from the cost; eq. 15 still needs both gates, so no switch either
    on_a, on_b = ids_on_each_object(TruthEmbedder(), z=1.0)
    assert set(on_a) == {1} and set(on_b) == {2}
