"""Pascal VOC and VisDrone-DET -> YOLO txt: class maps, masking, splits, and bad lines with file:line."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from app import CLASS_NAMES
from app.errors import InputFormatError
from app.train.convert import convert
from app.train.datasets import YoloDataset, read_data_yaml
from app.train.visdrone import read_visdrone_annotations
from app.train.voc import read_voc_xml

VOC_XML = """<annotation>
  <filename>{name}.jpg</filename>
  <size><width>200</width><height>100</height><depth>3</depth></size>
  <object><name>car</name><difficult>0</difficult>
    <bndbox><xmin>11</xmin><ymin>21</ymin><xmax>60</xmax><ymax>70</ymax></bndbox>
  </object>
  <object><name>Van</name>
    <bndbox><xmin>101</xmin><ymin>1</ymin><xmax>200</xmax><ymax>100</ymax></bndbox>
  </object>
  <object><name>person</name>
    <bndbox><xmin>1</xmin><ymin>1</ymin><xmax>5</xmax><ymax>5</ymax></bndbox>
  </object>
</annotation>
"""


def make_voc(root: Path, ids=("0001", "0002", "0003"), image_sets=True) -> Path:
    (root / "Annotations").mkdir(parents=True)
    (root / "JPEGImages").mkdir()
    for i in ids:
        (root / "Annotations" / f"{i}.xml").write_text(VOC_XML.format(name=i))
        cv2.imwrite(str(root / "JPEGImages" / f"{i}.jpg"), np.full((100, 200, 3), 80, np.uint8))
    if image_sets:
        (root / "ImageSets" / "Main").mkdir(parents=True)
        (root / "ImageSets" / "Main" / "train.txt").write_text("0001\n0002\n")
        (root / "ImageSets" / "Main" / "val.txt").write_text("0003\n")
    return root


def test_voc_xml_boxes_are_continuous_pixels(tmp_path):
    make_voc(tmp_path)
    ann = read_voc_xml(tmp_path / "Annotations" / "0001.xml")
    assert ann.names == ("car", "Van", "person") and (ann.width, ann.height) == (200, 100)
    np.testing.assert_allclose(ann.xyxy[0], [10, 20, 60, 70])  # 1-based inclusive 11..60 -> [10, 60]
    assert ann.lines == (4, 7, 10)


def test_convert_voc_writes_yolo_dataset(tmp_path):
    src = make_voc(tmp_path / "VOCdevkit" / "VOC2012")
    report = convert("voc", tmp_path / "VOCdevkit", tmp_path / "out")
    assert report.images == {"train": 2, "val": 1}
    assert report.boxes == {"car": 3, "van": 3} and report.dropped == {"person": 3}
    data = read_data_yaml(report.data_yaml)
    assert data.names == CLASS_NAMES
    train = YoloDataset(data, "train")
    assert [p.name for p in train.images] == ["0001.jpg", "0002.jpg"]
    sample = train.load(0)
    assert sample.cls.tolist() == [0, 3]
    np.testing.assert_allclose(sample.xyxy, [[10, 20, 60, 70], [100, 0, 200, 100]], atol=1e-2)
    assert (src / "JPEGImages" / "0001.jpg").read_bytes() == train.images[0].read_bytes()


def test_convert_voc_without_image_sets_splits_by_fraction(tmp_path):
    make_voc(tmp_path / "voc", ids=[f"{i:04d}" for i in range(10)], image_sets=False)
    report = convert("voc", tmp_path / "voc", tmp_path / "out", val_fraction=0.2, seed=1)
    assert report.images == {"train": 8, "val": 2}


def test_voc_class_map_renames(tmp_path):
    make_voc(tmp_path / "voc")
    report = convert("voc", tmp_path / "voc", tmp_path / "out", class_map={"person": "car"})
    assert report.boxes == {"car": 6, "van": 3} and not report.dropped


@pytest.mark.parametrize(
    ("xml", "line", "message"),
    [
        ("<annotation>\n<object><name>car</name>\n<bndbox><xmin>1</xmin></bndbox>\n</annotation>", 4, "malformed XML"),
        (
            "<annotation>\n<object><name>car</name>\n<bndbox><xmin>1</xmin><ymin>1</ymin><xmax>5</xmax></bndbox>"
            "</object>\n</annotation>",
            3,
            "lacks <ymax>",
        ),
        (
            "<annotation>\n<object>\n<name>car</name>\n<bndbox><xmin>1</xmin><ymin>1</ymin>\n<xmax>five</xmax>"
            "<ymax>5</ymax></bndbox></object>\n</annotation>",
            5,
            "not a number",
        ),
        ("<annotation>\n<object><bndbox/></object>\n</annotation>", 2, "has no <name>"),
        (
            "<annotation>\n<object><name>car</name>\n<bndbox><xmin>9</xmin><ymin>1</ymin><xmax>5</xmax><ymax>5</ymax>"
            "</bndbox></object>\n</annotation>",
            3,
            "xmax < xmin",
        ),
    ],
)
def test_bad_voc_xml_names_file_and_line(tmp_path, xml, line, message):
    path = tmp_path / "bad.xml"
    path.write_text(xml)
    with pytest.raises(InputFormatError, match=message) as info:
        read_voc_xml(path)
    assert str(info.value).startswith(f"{path}:{line}: ")


VISDRONE_LINES = [
    "10,10,20,10,1,4,0,0",  # car
    "40,10,20,10,1,5,0,1",  # van -> 3
    "70,10,20,10,1,6,1,0",  # truck -> 2
    "100,10,30,20,1,9,0,0",  # bus -> 1
    "5,40,10,10,1,1,0,0",  # pedestrian: dropped
    "60,50,30,20,0,0,0,0",  # ignored region: masked
    "150,50,10,10,0,4,0,0",  # a car the benchmark ignores (score 0): masked too
    "130,70,10,5,1,10,0,0,",  # motor, trailing comma: dropped
]


def make_visdrone(split_dir: Path, lines=VISDRONE_LINES) -> None:
    (split_dir / "images").mkdir(parents=True)
    (split_dir / "annotations").mkdir()
    cv2.imwrite(str(split_dir / "images" / "0000001_00000_d_0000001.jpg"), np.full((100, 200, 3), 200, np.uint8))
    (split_dir / "annotations" / "0000001_00000_d_0000001.txt").write_text("\n".join(lines) + "\n")


def test_visdrone_class_map_and_ignored_regions(tmp_path):
    make_visdrone(tmp_path / "v")
    boxes = read_visdrone_annotations(tmp_path / "v" / "annotations" / "0000001_00000_d_0000001.txt")
    assert boxes.cls.tolist() == [0, 3, 2, 1]  # car, van, truck, bus -> our order car 0, bus 1, truck 2, van 3
    np.testing.assert_array_equal(boxes.xyxy[0], [10, 10, 30, 20])
    np.testing.assert_array_equal(boxes.ignored, [[60, 50, 90, 70], [150, 50, 160, 60]])
    assert boxes.dropped[1] == 1 and boxes.dropped[10] == 1 and boxes.dropped.sum() == 2


def test_convert_visdrone_masks_ignored_regions_grey(tmp_path):
    make_visdrone(tmp_path / "VisDrone2019-DET-train")
    make_visdrone(tmp_path / "VisDrone2019-DET-val")
    report = convert("visdrone", tmp_path, tmp_path / "out")
    assert report.images == {"train": 1, "val": 1} and report.masked == 4
    assert report.dropped == {"pedestrian": 2, "motor": 2}
    train = YoloDataset(report.data_yaml, "train")
    sample = train.load(0)
    assert sample.cls.tolist() == [0, 3, 2, 1]
    np.testing.assert_allclose(sample.xyxy[3], [100, 10, 130, 30], atol=1e-2)
    image = sample.image.astype(int)
    assert np.abs(image[52:68, 62:88] - 114).max() <= 3  # ignored region painted grey (JPEG tolerance)
    assert np.abs(image[5:9, 5:195] - 200).max() <= 3  # the rest untouched


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("10,10,20,10,1,4,0", "expected 8 values"),
        ("10,10,20,10,1,4,0,0,7", "expected 8 values"),
        ("10,10,2x,10,1,4,0,0", "must be integers"),
        ("10,10,20,10,1,12,0,0", "category 12"),
        ("10,10,0,10,1,4,0,0", "width 0"),
        ("10,10,20,10,2,4,0,0", "score not 0/1"),
    ],
)
def test_bad_visdrone_line_names_file_and_line(tmp_path, line, message):
    make_visdrone(tmp_path / "v", ["10,10,20,10,1,4,0,0", "", line])
    path = tmp_path / "v" / "annotations" / "0000001_00000_d_0000001.txt"
    with pytest.raises(InputFormatError, match=message) as info:
        read_visdrone_annotations(path)
    assert str(info.value).startswith(f"{path}:3: ")
    with pytest.raises(InputFormatError, match=r"0000001_00000_d_0000001\.txt:3: "):
        convert("visdrone", tmp_path / "v", tmp_path / "out")
