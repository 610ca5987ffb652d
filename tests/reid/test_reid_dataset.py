"""Crop sources (MOT ground truth + video, VeRi folder, plain pairs) and the PK sampler."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from reid_builders import COLOURS, write_mot_clip

from app.errors import InputFormatError
from app.reid.dataset import (
    CropSet,
    crops_from_mot,
    crops_from_sources,
    crops_from_track_points,
    crops_from_veri_folder,
    pk_batches,
    query_gallery_split,
    split_identities,
)
from app.values import TrackPoints


def mean_bgr(crops: np.ndarray) -> np.ndarray:
    return crops.reshape(len(crops), -1, 3).mean(axis=1)


def test_crops_from_mot_filters_and_cuts(tmp_path):
    video, gt = write_mot_clip(tmp_path, n_frames=6)
    crops = crops_from_mot(video, gt, min_visibility=0.6, max_per_id=None, input_hw=(16, 32))
    # id 1 is below the visibility bar; id 3 touches the left border in frame 1 only.
    assert sorted(np.unique(crops.identity)) == [2, 3]
    assert (crops.identity == 2).sum() == 6 and (crops.identity == 3).sum() == 5
    assert crops.crops.shape[1:] == (16, 32, 3)
    assert crops.frame[crops.identity == 3].min() == 1  # 0-based frames
    for tid in (2, 3):  # each crop is its rectangle's colour (MJPG-compressed)
        colour = mean_bgr(crops.crops[crops.identity == tid]).mean(axis=0)
        assert np.abs(colour - np.array(COLOURS[tid])).max() < 30


def test_crops_from_mot_options(tmp_path):
    video, gt = write_mot_clip(tmp_path, n_frames=6)
    everything = crops_from_mot(video, gt, min_visibility=0.0, max_per_id=None, keep_truncated=True)
    assert len(everything) == 18
    spread = crops_from_mot(video, gt, min_visibility=0.0, max_per_id=2, keep_truncated=True)
    assert len(spread) == 6
    assert sorted(spread.frame[spread.identity == 2].tolist()) == [0, 5]  # first and last of the track


def test_crops_from_track_points(tmp_path):
    video, _ = write_mot_clip(tmp_path, n_frames=4)
    points = TrackPoints(
        track_id=np.array([7, 7, 9]), frame=np.array([0, 3, 2]), t_seconds=np.zeros(3),
        xyxy=np.array([[20, 50, 60, 70], [35, 50, 75, 70], [10, 85, 50, 105]], np.float32),
        conf=np.ones(3, np.float32), cls=np.zeros(3, np.int64),
    )  # fmt: skip
    crops = crops_from_track_points(video, points, input_hw=(16, 32))
    assert crops.frame.tolist() == [0, 2, 3] and crops.identity.tolist() == [7, 9, 7]


def test_veri_folder(tmp_path):
    for name, colour in [("0002_c002_00030600_0.jpg", 50), ("0002_c003_00030700_0.jpg", 60), ("0005_c002_1.jpg", 200)]:
        cv2.imwrite(str(tmp_path / name), np.full((30, 70, 3), colour, np.uint8))
    (tmp_path / "list.txt").write_text("ignored")
    crops = crops_from_veri_folder(tmp_path, input_hw=(16, 32))
    assert crops.identity.tolist() == [2, 2, 5] and crops.source.tolist() == [2, 3, 2]
    assert (crops.frame == -1).all() and crops.crops.shape == (3, 16, 32, 3)
    cv2.imwrite(str(tmp_path / "holiday.jpg"), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(InputFormatError, match="holiday.jpg"):
        crops_from_veri_folder(tmp_path)


def test_from_samples_and_concatenate():
    samples = [(np.full((h, 2 * h, 3), i * 40, np.uint8), i % 2) for i, h in enumerate((10, 30, 50))]
    a = CropSet.from_samples(samples, (8, 16))
    assert a.crops.shape == (3, 8, 16, 3) and a.identity.tolist() == [0, 1, 0]
    joined = CropSet.concatenate([a, a])
    assert joined.identity.tolist() == [0, 1, 0, 2, 3, 2] and joined.source.tolist() == [0, 0, 0, 1, 1, 1]
    assert CropSet.concatenate([a, a], separate_identities=False).identity.tolist() == [0, 1, 0, 0, 1, 0]
    with pytest.raises(ValueError):
        CropSet.concatenate([a, CropSet.from_samples(samples, (4, 8))])


def test_splits_are_disjoint():
    n = 40
    crops = CropSet(np.zeros((n, 2, 2, 3), np.uint8), np.arange(n) // 4, np.zeros(n, np.int64), np.arange(n))
    train, held = split_identities(crops, 0.3, seed=1)
    assert len(held.identities) == 3 and not set(train.identities) & set(held.identities)
    query, gallery = query_gallery_split(held, queries_per_id=1)
    assert sorted(query.identity.tolist()) == held.identities.tolist() and len(gallery) == len(held) - 3


def test_pk_batches():
    identity = np.repeat(np.arange(10), [5, 5, 5, 5, 5, 5, 5, 5, 5, 2])
    batches = list(pk_batches(identity, p=4, k=3, rng=np.random.default_rng(0), n_batches=20))
    assert len(batches) == 20
    for batch in batches:
        ids, counts = np.unique(identity[batch], return_counts=True)
        assert len(batch) == 12 and len(ids) == 4 and (counts == 3).all()


def test_crops_from_sources_and_class_filter(tmp_path):
    video, gt = write_mot_clip(tmp_path, n_frames=3)
    trucks = crops_from_mot(video, gt, max_per_id=None, classes=[2], keep_truncated=True)
    assert trucks.identity.tolist() == [3, 3, 3]
    veri = tmp_path / "veri"
    veri.mkdir()
    cv2.imwrite(str(veri / "0009_c001_1.jpg"), np.zeros((20, 40, 3), np.uint8))
    both = crops_from_sources(mot=[(video, gt)], veri=[veri], max_per_id=None)
    assert len(both) == 3 + 2 + 1  # id 2, id 3 but its border-touching frame 1, the VeRi image
    assert len(both.identities) == 3 and both.source.max() == 2
