"""The shipped demo embedders on a synthetic clip they never saw, cut with crops_from_mot from render_scene."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.reid.dataset import crops_from_mot, query_gallery_split
from app.reid.demo import DEMO_WEIGHTS
from app.reid.embedder import load_embedder
from app.reid.evaluate import evaluate_reid
from app.video.scene import SceneSpec
from app.video.synthetic import render_scene


@pytest.fixture(scope="module")
def unseen_clip(tmp_path_factory) -> tuple[Path, Path]:
    files = render_scene(SceneSpec(duration_s=30, seed=7), tmp_path_factory.mktemp("clip"))  # training used 101-103
    return files.video, files.gt


def test_crops_from_rendered_scene(unseen_clip):
    video, gt = unseen_clip
    crops = crops_from_mot(video, gt, max_per_id=12)
    assert len(crops.identities) >= 10
    assert crops.crops.shape[1:] == (64, 128, 3)
    counts = np.unique(crops.identity, return_counts=True)[1]
    assert counts.max() == 12
    assert crops.crops.std() > 20  # real picture content, not blank crops


@pytest.mark.parametrize("arch, dim", [("resnet36", 512), ("cnn", 128)])
def test_demo_embedder_reidentifies_unseen_vehicles(unseen_clip, arch, dim):
    video, gt = unseen_clip
    query, gallery = query_gallery_split(crops_from_mot(video, gt, max_per_id=12), queries_per_id=2)
    embedder = load_embedder(arch, DEMO_WEIGHTS[arch])
    assert embedder.dim == dim and embedder.input_hw == (64, 128)
    scores = evaluate_reid(embedder, query, gallery, min_frame_gap=10)
    assert scores["queries"] >= 20
    assert scores["rank1"] >= 0.9 and scores["mAP"] >= 0.85
