"""YOLO-txt datasets: DATA.yaml, label files, bad lines reported with file and line; the synthetic builder."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from app import CLASS_NAMES
from app.common.motfile import read_mot
from app.errors import ConfigError, InputFormatError
from app.train.datasets import (
    YoloDataset,
    label_path,
    read_data_yaml,
    read_yolo_labels,
    write_data_yaml,
    write_yolo_labels,
)
from app.train.synthetic import synthetic_dataset


def make_yolo_dataset(root: Path) -> Path:
    """Two train images (one labelled, one background) and one val image, 100 x 50 px."""
    for split, name in (("train", "a"), ("train", "b"), ("val", "c")):
        folder = root / "images" / split
        folder.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(folder / f"{name}.png"), np.zeros((50, 100, 3), np.uint8))
    (root / "labels" / "train").mkdir(parents=True)
    (root / "labels" / "val").mkdir(parents=True)
    (root / "labels" / "train" / "a.txt").write_text("0 0.5 0.5 0.2 0.4\n\n3 0.1 0.1 0.2 0.2\n")
    (root / "labels" / "val" / "c.txt").write_text("1 0.25 0.5 0.5 1.0\n")
    (root / "DATA.yaml").write_text(
        "path: .\ntrain: images/train\nval: images/val\nnames: {0: car, 1: bus, 2: truck, 3: van}\n"
    )
    return root / "DATA.yaml"


def test_reads_data_yaml_images_and_labels(tmp_path):
    data = read_data_yaml(make_yolo_dataset(tmp_path))
    assert data.names == CLASS_NAMES and data.root == tmp_path
    train = YoloDataset(data, "train")
    assert [p.name for p in train.images] == ["a.png", "b.png"]
    sample = train.load(0)
    assert sample.image.shape == (50, 100, 3)
    # 0 0.5 0.5 0.2 0.4 -> centre (50, 25), size 20 x 20 px
    np.testing.assert_allclose(sample.xyxy, [[40, 15, 60, 35], [0, 0, 20, 10]], atol=1e-4)
    assert sample.cls.tolist() == [0, 3]
    assert len(train.load(1).cls) == 0  # no label file: a background image
    assert train.class_counts().tolist() == [1, 0, 0, 1]
    assert YoloDataset(data, "val").labels[0].cls.tolist() == [1]


def test_a_split_without_any_label_file_is_refused(tmp_path):
    data = make_yolo_dataset(tmp_path)
    (tmp_path / "labels" / "val" / "c.txt").unlink()
    with pytest.raises(ConfigError, match=r"val: none of its 1 images has a label file .*labels.val.c\.txt"):
        YoloDataset(data, "val")
    assert len(YoloDataset(data, "train")) == 2  # one background image beside a labelled one is fine


def test_list_file_split_and_missing_fields(tmp_path):
    yaml_path = make_yolo_dataset(tmp_path)
    (tmp_path / "train.txt").write_text("images/train/a.png\n")
    yaml_path.write_text("train: train.txt\nval: images/val\nnames: [car, bus, truck, van]\n")
    assert [p.name for p in YoloDataset(yaml_path, "train").images] == ["a.png"]
    yaml_path.write_text("train: images/train\nnames: [car]\n")
    with pytest.raises(ConfigError, match="val: missing"):
        read_data_yaml(yaml_path)
    yaml_path.write_text("train: images/train\nval: images/val\n")
    with pytest.raises(ConfigError, match="names"):
        read_data_yaml(yaml_path)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("0 0.5 0.5 0.2", "expected 5 values"),
        ("0 0.5 0.5 0.2 0.2 0.1", "expected 5 values"),
        ("0 0.5 x 0.2 0.2", "not a number"),
        ("4 0.5 0.5 0.2 0.2", "class 4 is not an id"),
        ("1.5 0.5 0.5 0.2 0.2", "class 1.5"),
        ("0 1.5 0.5 0.2 0.2", "fractions in"),
        ("0 0.5 0.5 0 0.2", "zero width"),
        ("0 0.5 0.5 nan 0.2", "fractions in"),
    ],
)
def test_bad_label_line_names_file_and_line(tmp_path, line, message):
    path = tmp_path / "labels" / "x.txt"
    path.parent.mkdir()
    path.write_text(f"0 0.5 0.5 0.2 0.2\n{line}\n")
    with pytest.raises(InputFormatError, match=message) as info:
        read_yolo_labels(path, nc=4)
    assert str(info.value).startswith(f"{path}:2: ")


def test_bad_line_stops_opening_the_dataset(tmp_path):
    yaml_path = make_yolo_dataset(tmp_path)
    (tmp_path / "labels" / "train" / "b.txt").write_text("0 0.5 0.5 0.2 0.2\n0 0.5 0.5\n")
    with pytest.raises(InputFormatError, match=r"b\.txt:2: "):
        YoloDataset(yaml_path, "train")


def test_write_then_read_labels_round_trips(tmp_path):
    xyxy = np.array([[10, 5, 30, 25], [0, 0, 100, 50]], np.float32)
    write_yolo_labels(tmp_path / "labels" / "a.txt", xyxy, np.array([2, 1]), 100, 50)
    labels = read_yolo_labels(tmp_path / "labels" / "a.txt", 4)
    np.testing.assert_allclose(labels.xyxy(100, 50), xyxy, atol=1e-3)
    assert labels.cls.tolist() == [2, 1]
    assert label_path(Path("/d/images/train/x.jpg")) == Path("/d/labels/train/x.txt")
    written = write_data_yaml(tmp_path / "DATA.yaml", CLASS_NAMES, {"train": "images/train", "val": "images/val"})
    assert read_data_yaml(written).splits["val"] == (tmp_path / "images" / "val",)


def test_synthetic_dataset_labels_follow_gt_without_occluded_boxes(tmp_path, monkeypatch):
    import app.train.synthetic as synthetic

    kept_gt = {}
    real = synthetic._write_frames

    def spy(video, gt, *args):
        kept_gt[args[2]] = read_mot(gt)
        return real(video, gt, *args)

    monkeypatch.setattr(synthetic, "_write_frames", spy)
    data_yaml = synthetic_dataset(
        tmp_path,
        n_clips=1,
        seed=3,
        val_clips=1,
        duration_s=3.0,
        frame_step=10,
        size=(320, 180),
        min_visibility=0.3,
        min_box_px=4.0,
    )
    data = read_data_yaml(data_yaml)
    train = YoloDataset(data, "train")
    assert len(train) == 3 and [p.name for p in train.images][0] == "s0003_f00000.png"
    assert len(YoloDataset(data, "val")) == 3  # the val clip has the next seed, 4
    gt = kept_gt["s0003"]
    for i, image in enumerate(train.images):
        frame = int(image.stem.split("_f")[1]) + 1
        rows = gt.select(gt.frame == frame)
        keep = (rows.visibility >= 0.3) & (rows.xywh[:, 2] >= 4.0) & (rows.xywh[:, 3] >= 4.0)
        got = train.labels[i]
        assert sorted(got.cls.tolist()) == sorted(rows.cls[keep].tolist())
        np.testing.assert_allclose(np.sort(got.xyxy(320, 180), 0), np.sort(rows.xyxy[keep], 0), atol=0.02)
    assert sum(len(lab) for lab in train.labels) > 0
