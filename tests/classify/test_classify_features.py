"""The feature classifier: the detector's class scores pooled over a crop, size residuals against the camera's
perspective, the linear head, its checkpoint, and `classify train --features` / `classify apply` end to end."""

from __future__ import annotations

import json
from dataclasses import replace

import duckdb
import numpy as np
import pytest
import torch
from click.testing import CliRunner

from app import CLASS_NAMES
from app.classify.checkpoint import TypeClassifierCheckpoint, read_type_checkpoint, save_type_checkpoint
from app.classify.classifier import TypeClassifier
from app.classify.features import (
    MIN_CALL_TRACKS,
    DetectorFeatures,
    crop_features,
    fit_linear_head,
    size_residuals,
    track_calls,
)
from app.cli import main
from app.common.checkpoint_io import save_plain_checkpoint
from app.detect.checkpoint import checkpoint_from_model, save_checkpoint
from app.detect.decode import HeadGeometry, decode_all
from app.detect.model import build_model
from app.errors import WeightsError
from app.reid.crops import crops_to_tensor
from tests.classify.conftest import label_truth
from tests.classify.scene_db import scene_database


@pytest.fixture(scope="module")
def tiny_detector():
    torch.manual_seed(0)
    model = build_model("yolov5n", 3).eval()
    return checkpoint_from_model(model, ("car", "bus", "truck"), 640)


def test_features_are_the_objectness_weighted_class_scores_of_every_anchor(tiny_detector):
    extractor = DetectorFeatures.from_checkpoint(tiny_detector)
    crops = np.random.default_rng(1).integers(0, 255, (2, 64, 96, 3), dtype=np.uint8)
    features = crop_features(extractor, crops)
    with torch.inference_mode():
        maps = [m.numpy() for m in extractor.model(crops_to_tensor(crops, (0, 0, 0), (1, 1, 1)))]
    head = extractor.model.head
    rows = decode_all(maps, HeadGeometry.of(head))  # (B, N, 5 + nc), probabilities
    expected = np.log(np.clip((rows[:, :, 5:] * rows[:, :, 4:5]).sum(1) / rows[:, :, 4:5].sum(1), 1e-4, 1))
    assert features.shape == (2, 3) and np.allclose(features, expected, atol=1e-5)


def test_size_residuals_find_the_tall_vehicles_whatever_the_perspective():
    rng = np.random.default_rng(2)
    y = rng.uniform(40, 400, 300)  # bottom of each box; the scale grows with y as a camera's perspective does
    x = rng.uniform(50, 550, 300)
    scale = 0.5 + y / 300
    tall = np.arange(300) < 20
    w, h = 40 * scale, 30 * scale * np.where(tall, 1.5, 1.0)
    boxes = np.stack([x - w / 2, y - h, x + w / 2, y], axis=1)
    residual = size_residuals(boxes, boxes, (600, 420))
    assert np.allclose(residual[~tall], 0, atol=0.05)  # log of the scale is near-quadratic in y
    assert np.allclose(residual[tall, 1], np.log(1.5), atol=0.05) and np.allclose(residual[tall, 0], 0, atol=0.05)
    assert size_residuals(boxes[:5], boxes[:5], (600, 420)).tolist() == [[0.0, 0.0]] * 5  # too few to fit


def test_detector_calls_are_each_tracks_share_called_truck_and_bus_against_the_videos_typical_track():
    car, bus, truck, van = (CLASS_NAMES.index(c) for c in ("car", "bus", "truck", "van"))
    track_id = np.array([7] * 8 + [3] * 5 + [9] * 2)
    cls = np.array([car, truck, truck, bus, car, van, car, car] + [car] * 5 + [bus, truck])
    ids, calls = track_calls(track_id, cls)
    assert ids.tolist() == [3, 7, 9]  # under MIN_CALL_TRACKS tracks: the shares as they are
    assert calls.tolist() == [[0.0, 0.0], [0.25, 0.125], [0.5, 0.5]]
    # a video of MIN_CALL_TRACKS tracks, where the detector calls every car "truck" one time in ten
    track_id = np.repeat(np.arange(MIN_CALL_TRACKS), 10)
    cls = np.tile([truck] + [car] * 9, MIN_CALL_TRACKS)
    cls[:10] = [truck] * 6 + [car] * 4  # track 0: a van, called "truck" 6 times in 10
    ids, calls = track_calls(track_id, cls)
    mean = (0.6 + 0.1 * (MIN_CALL_TRACKS - 1)) / MIN_CALL_TRACKS
    assert np.allclose(calls[:, 0], [0.6 - mean] + [0.1 - mean] * (MIN_CALL_TRACKS - 1), atol=1e-6)
    assert np.allclose(calls[:, 1], 0.0)


def test_feature_checkpoint_round_trip_and_refusals(tiny_detector, tmp_path):
    rng = np.random.default_rng(3)
    features = rng.normal(size=(40, 5))
    labels = (features[:, 0] > 0).astype(np.int64)
    head = fit_linear_head(features, labels, 2)
    assert (head.probabilities(features).argmax(1) == labels).mean() >= 0.95
    checkpoint = TypeClassifierCheckpoint(("car", "van"), 128, 0, {}, {"note": "x"}, "detector-features", 0.1,
                                          tiny_detector, head)  # fmt: skip
    path = save_type_checkpoint(checkpoint, tmp_path / "f.pt")
    loaded = TypeClassifier.load(path)
    assert loaded.classes == ("car", "van") and loaded.input_size == 128 and loaded.margin == 0.1
    crops = rng.integers(0, 255, (3, 128, 128, 3), dtype=np.uint8)
    size = rng.normal(size=(3, 2)).astype(np.float32)
    extractor = DetectorFeatures.from_checkpoint(tiny_detector)
    expected = head.probabilities(np.concatenate([crop_features(extractor, crops), size], axis=1))
    assert np.allclose(loaded.crop_probabilities(crops, size), expected, atol=1e-5)  # a head from before the calls
    calls = rng.uniform(size=(3, 2)).astype(np.float32)
    assert np.allclose(loaded.crop_probabilities(crops, size, calls), expected, atol=1e-5)  # which it never learnt
    wide = fit_linear_head(rng.normal(size=(40, 7)), labels, 2)  # 3 class scores, 2 size residuals, 2 calls
    save_type_checkpoint(replace(checkpoint, head=wide), tmp_path / "calls.pt")
    with_calls = TypeClassifier.load(tmp_path / "calls.pt")
    features = np.concatenate([crop_features(extractor, crops), size, calls], axis=1)
    assert np.allclose(with_calls.crop_probabilities(crops, size, calls), wide.probabilities(features), atol=1e-5)
    never_called = np.concatenate([features[:, :5], np.zeros((3, 2))], axis=1)  # calls unknown: zeros
    assert np.allclose(with_calls.crop_probabilities(crops, size), wide.probabilities(never_called), atol=1e-5)

    payload = torch.load(path, weights_only=True)
    payload["head"]["weight"] = payload["head"]["weight"][:3]
    save_plain_checkpoint(payload, tmp_path / "bad.pt")
    with pytest.raises(WeightsError, match="head shapes"):
        read_type_checkpoint(tmp_path / "bad.pt")
    payload = torch.load(path, weights_only=True)
    payload["kind"] = "magic"
    save_plain_checkpoint(payload, tmp_path / "kind.pt")
    with pytest.raises(WeightsError, match="kind 'magic'"):
        read_type_checkpoint(tmp_path / "kind.pt")
    payload = torch.load(path, weights_only=True)
    payload["format_version"] = 3
    save_plain_checkpoint(payload, tmp_path / "new.pt")
    with pytest.raises(WeightsError, match="version 3"):
        read_type_checkpoint(tmp_path / "new.pt")


def test_a_version_1_cnn_checkpoint_is_still_read(tmp_path):
    from app.classify.network import TypeNet

    state = TypeNet(2, 4).state_dict()
    payload = {"format": "traffic-job-type-classifier", "format_version": 1, "classes": ["car", "van"],
               "input_size": 32, "width": 4, "state_dict": state, "metadata": {}}  # fmt: skip
    save_plain_checkpoint(payload, tmp_path / "v1.pt")
    loaded = read_type_checkpoint(tmp_path / "v1.pt")
    assert loaded.kind == "cnn" and loaded.head is None and TypeClassifier.load(tmp_path / "v1.pt").head is None


def test_train_from_a_handful_of_labels_with_features_then_apply(tiny_detector, tmp_path):
    """Five labelled tracks per class, `classify train --features`, then `classify apply`: the synthetic vans
    (taller than the cars at the same place) come out as vans; the detector's weights are random, so what is
    learnt is the size cue and the pooling path."""
    scene = scene_database(tmp_path / "scene", duration_s=24.0, seed=5)
    label_truth(scene)
    database = scene.database
    keep = [(v, t) for v, tracks in scene.truth.items() for name in ("car", "van")
            for t in [t for t, n in tracks.items() if n == name][:6]]  # fmt: skip
    connection = duckdb.connect(str(database))
    connection.execute(f"DELETE FROM track_labels WHERE (video_id, track_id) NOT IN ({', '.join(map(str, keep))})")
    connection.execute("UPDATE track_labels SET label = 'truck' WHERE video_id = ? AND track_id = ?", list(keep[5]))
    connection.execute("DELETE FROM track_labels WHERE video_id = ? AND track_id = ?", list(keep[-1]))  # and 1 truck
    connection.close()
    weights = tmp_path / "detector.pt"
    save_checkpoint(tiny_detector, weights)
    model = tmp_path / "types.pt"
    result = CliRunner().invoke(main, ["classify", "train", "--db", str(database), "--out", str(model), "--features",
                                       str(weights), "--held-out", "0", "--min-tracks", "3", "--json"])  # fmt: skip
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["kind"] == "detector-features" and report["tracks"] == {"car": 5, "van": 5}
    assert "note: left out, fewer than --min-tracks 3 labelled tracks: truck (1); the classifier keeps" in result.stderr
    assert "few labelled tracks" not in result.stderr  # five of a class is where the learning curve starts
    args = ["classify", "train", "--db", str(database), "--out", str(tmp_path / "t.pt"), "--features", str(weights)]
    with_truck = CliRunner().invoke(main, [*args, "--held-out", "0", "--min-tracks", "1"])
    assert with_truck.exit_code == 0, with_truck.output
    assert "note: few labelled tracks: truck 1. On the shared real clips 5 per class still put" in with_truck.stderr
    own = CliRunner().invoke(main, ["classify", "eval", "--db", str(database), "--model", str(model)])
    assert own.exit_code == 2 and "held out none of this database's labelled tracks and learnt from 10" in own.output
    label_truth(scene)  # every track labelled again: the truth to score the handful against
    result = CliRunner().invoke(main, ["classify", "eval", "--db", str(database), "--model", str(model),
                                       "--all-labelled", "--json"])  # fmt: skip
    assert result.exit_code == 0, result.output
    evaluation = json.loads(result.output)
    assert evaluation["recall"]["van"] >= 0.8 and evaluation["recall"]["car"] >= 0.8
    result = CliRunner().invoke(main, ["classify", "apply", "--db", str(database), "--model", str(model), "--zones",
                                       str(scene.zones_dir)])  # fmt: skip
    assert result.exit_code == 0, result.output
    connection = duckdb.connect(str(database), read_only=True)
    vans = {t for (t,) in connection.execute("SELECT track_id FROM tracks WHERE class = 'van'").fetchall()}
    connection.close()
    true_vans = {t for tracks in scene.truth.values() for t, name in tracks.items() if name == "van"}
    assert len(vans & true_vans) >= 0.8 * len(true_vans) and len(vans - true_vans) <= 2
    assert "learnt from no label" not in result.stderr  # its labels are of this camera
    elsewhere = read_type_checkpoint(model)
    elsewhere.metadata["trained_tracks"] = ["1:1", "1:2"]  # as if learnt in another database
    save_type_checkpoint(elsewhere, tmp_path / "elsewhere.pt")
    result = CliRunner().invoke(main, ["classify", "apply", "--db", str(database), "--model",
                                       str(tmp_path / "elsewhere.pt"), "--zones", str(scene.zones_dir)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "note: the classifier learnt from no label of camera(s) synth: its classes there are untested" in (
        result.stderr
    )


def test_van_sized_bus_calls_become_vans_and_the_buses_stay_buses(tiny_detector, tmp_path):
    """A detector that calls every van "bus" (COCO does that with white vans) and a classifier taught five cars and
    five vans, no bus: `classify apply` turns the van-sized "buses" into vans by the vote (the bus-size rule), and
    leaves the real buses, whose boxes are bus-sized against the scene's cars, buses."""
    bus = CLASS_NAMES.index("bus")  # cars most of the traffic, so the perspective fit is a car's size
    scene = scene_database(tmp_path / "scene", 40.0, 5, class_mix=(0.7, 0.1, 0.0, 0.2), van_as=bus)
    true = {t: name for tracks in scene.truth.values() for t, name in tracks.items()}
    assert sum(n == "bus" for n in true.values()) >= 3 and sum(n == "van" for n in true.values()) >= 8
    keep = [(v, t) for v, tracks in scene.truth.items() for name in ("car", "van")
            for t in [t for t, n in tracks.items() if n == name][:5]]  # fmt: skip
    label_truth(scene)
    connection = duckdb.connect(str(scene.database))
    connection.execute(f"DELETE FROM track_labels WHERE (video_id, track_id) NOT IN ({', '.join(map(str, keep))})")
    before = dict(connection.execute("SELECT track_id, class FROM tracks").fetchall())
    connection.close()
    assert {before[t] for t, n in true.items() if n in ("van", "bus")} == {"bus"}  # the detector's calls
    weights, model = tmp_path / "detector.pt", tmp_path / "types.pt"
    save_checkpoint(tiny_detector, weights)
    result = CliRunner().invoke(main, ["classify", "train", "--db", str(scene.database), "--out", str(model),
                                       "--features", str(weights), "--held-out", "0", "--min-tracks", "3"])  # fmt: skip
    assert result.exit_code == 0, result.output
    result = CliRunner().invoke(main, ["classify", "apply", "--db", str(scene.database), "--model", str(model),
                                       "--zones", str(scene.zones_dir)])  # fmt: skip
    assert result.exit_code == 0, result.output
    connection = duckdb.connect(str(scene.database), read_only=True)
    after = dict(connection.execute("SELECT track_id, class FROM tracks").fetchall())
    connection.close()
    vans = [t for t, n in true.items() if n == "van" and (next(iter(scene.truth)), t) not in keep]  # not taught
    assert all(after[t] == "bus" for t, n in true.items() if n == "bus")
    assert sum(after[t] == "van" for t in vans) >= 0.75 * len(vans)
