"""``convert('voc' | 'visdrone', src, dst)``: an annotated image folder -> a YOLO-txt dataset with its DATA.yaml.

Source layouts:

- ``voc``: ``src/Annotations/*.xml`` + ``src/JPEGImages/`` (or one ``VOCdevkit/VOC20xx`` below ``src``); the
  splits of ``ImageSets/Main/{train,val}.txt`` when both exist, else a seeded random ``val_fraction``.
  Objects map to our classes by name, case-insensitive (``class_map`` to rename, e.g. ``{"minivan": "van"}``).
- ``visdrone``: ``src/images/`` + ``src/annotations/`` (split by ``val_fraction``), or ``src`` holding the
  official split folders (``VisDrone2019-DET-train``, ``-val``, ``-test-dev``), each with both. Ignored regions
  are painted grey (114, the letterbox grey) in the written image.

Output: ``dst/images/<split>/``, ``dst/labels/<split>/`` and ``dst/DATA.yaml`` with our class names. Nothing is
dropped silently: objects of other classes and boxes wholly outside their image are counted in the returned
:class:`ConversionReport`; a malformed annotation stops the conversion with ``file:line: ...``.
"""

from __future__ import annotations

import shutil
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from app import CLASS_NAMES
from app.detect.letterbox import PAD_VALUE
from app.detect.source import IMAGE_SUFFIXES
from app.errors import ConfigError, InputFormatError
from app.train.datasets import DATA_YAML, read_image, write_data_yaml, write_yolo_labels
from app.train.visdrone import VISDRONE_CATEGORIES, read_visdrone_annotations
from app.train.voc import read_voc_xml, voc_split_ids

KINDS = ("voc", "visdrone")


@dataclass(frozen=True)
class AnnotatedImage:
    """A source image with what goes into its label file. xyxy: (N, 4) float32 pixels; cls: (N,) int64 ids of
    :data:`app.CLASS_NAMES`; masked: (K, 4) float32 pixel regions to paint grey; size: (width, height), (0, 0)
    when the annotation does not say."""

    image: Path
    xyxy: np.ndarray
    cls: np.ndarray
    masked: np.ndarray
    size: tuple[int, int] = (0, 0)


@dataclass
class ConversionReport:
    """data_yaml: the written DATA.yaml; images: per split; boxes: per class name; dropped: objects of source
    classes that are not vehicles, per source class; outside: boxes wholly outside their image; masked: ignored
    regions painted grey."""

    data_yaml: Path
    images: dict[str, int] = field(default_factory=dict)
    boxes: Counter = field(default_factory=Counter)
    dropped: Counter = field(default_factory=Counter)
    outside: int = 0
    masked: int = 0


def convert(
    kind: str, src: Path, dst: Path, val_fraction: float = 0.1, seed: int = 0, class_map: dict[str, str] | None = None
) -> ConversionReport:
    """Convert the dataset at ``src`` into a YOLO-txt dataset at ``dst`` (see the module docstring)."""
    src, dst = Path(src), Path(dst)
    if kind not in KINDS:
        raise ConfigError(f"convert: kind {kind!r} is not one of {', '.join(KINDS)}")
    if not src.is_dir():
        raise ConfigError(f"convert: {src} is not a folder")
    if not 0.0 <= val_fraction < 1.0:
        raise ConfigError(f"convert: val_fraction {val_fraction} must be in [0, 1)")
    report = ConversionReport(dst / DATA_YAML)
    if kind == "voc":
        splits = _voc_splits(src, class_map or {}, val_fraction, seed, report)
    else:
        splits = _visdrone_splits(src, val_fraction, seed, report)
    for split, items in splits.items():
        for item in items:
            _write_item(item, dst, split, report)
        report.images[split] = len(items)
    names = {s: f"images/{s}" for s in splits}
    if "val" not in names:  # a DATA.yaml needs a val split; without one validation reuses train
        names["val"] = names["train"]
    write_data_yaml(report.data_yaml, CLASS_NAMES, names)
    return report


def _random_split(items: list, val_fraction: float, seed: int) -> dict[str, list]:
    if val_fraction == 0 or len(items) < 2:
        return {"train": items}
    order = np.random.default_rng(seed).permutation(len(items))
    n_val = max(1, int(round(val_fraction * len(items))))
    val = set(order[:n_val].tolist())
    return {
        "train": [x for i, x in enumerate(items) if i not in val],
        "val": [x for i, x in enumerate(items) if i in val],
    }


def _find_image(folder: Path, stem: str, filename: str = "") -> Path:
    if filename and (folder / filename).is_file():
        return folder / filename
    for suffix in IMAGE_SUFFIXES:
        for candidate in (folder / f"{stem}{suffix}", folder / f"{stem}{suffix.upper()}"):
            if candidate.is_file():
                return candidate
    raise InputFormatError(f"{folder}: no image for annotation {stem!r} ({filename or stem + '.*'})")


def _voc_root(src: Path) -> Path:
    if (src / "Annotations").is_dir():
        return src
    found = sorted({p.parent for p in src.glob("*/Annotations")} | {p.parent for p in src.glob("*/*/Annotations")})
    if len(found) != 1:
        raise ConfigError(
            f"convert: {src}: expected one VOC folder with Annotations/ and JPEGImages/, "
            f"found {len(found)}{': ' + ', '.join(map(str, found)) if found else ''}"
        )
    return found[0]


def _voc_splits(
    src: Path, class_map: dict[str, str], val_fraction: float, seed: int, report: ConversionReport
) -> dict[str, list[AnnotatedImage]]:
    root = _voc_root(src)
    ids = {name.lower(): i for i, name in enumerate(CLASS_NAMES)}
    rename = {k.strip().lower(): v.strip().lower() for k, v in class_map.items()}
    unknown = sorted(set(rename.values()) - set(ids))
    if unknown:
        raise ConfigError(f"convert: class_map targets {unknown} are not among {', '.join(CLASS_NAMES)}")
    items: dict[str, AnnotatedImage] = {}
    for xml in sorted((root / "Annotations").glob("*.xml")):
        ann = read_voc_xml(xml)
        mapped = [ids.get(rename.get(n.lower(), n.lower()), -1) for n in ann.names]
        cls = np.asarray(mapped, np.int64)
        report.dropped.update(n for n, c in zip(ann.names, mapped) if c < 0)
        image = _find_image(root / "JPEGImages", xml.stem, ann.filename)
        items[xml.stem] = AnnotatedImage(
            image, ann.xyxy[cls >= 0], cls[cls >= 0], np.zeros((0, 4), np.float32), (ann.width, ann.height)
        )
    if not items:
        raise ConfigError(f"convert: {root / 'Annotations'} holds no .xml files")
    listed = voc_split_ids(root)
    if listed is None:
        return _random_split(list(items.values()), val_fraction, seed)
    missing = [i for ids_ in listed.values() for i in ids_ if i not in items]
    if missing:
        raise InputFormatError(f"{root / 'ImageSets' / 'Main'}: ids without an annotation: {', '.join(missing[:5])}")
    return {split: [items[i] for i in ids_] for split, ids_ in listed.items()}


def _visdrone_split_name(folder: Path) -> str | None:
    name = folder.name.lower()
    for split, marker in (("train", "train"), ("val", "val"), ("test", "test")):
        if marker in name:
            return split
    return None


def _visdrone_items(folder: Path, report: ConversionReport) -> list[AnnotatedImage]:
    items = []
    for txt in sorted((folder / "annotations").glob("*.txt")):
        boxes = read_visdrone_annotations(txt)
        report.dropped.update({VISDRONE_CATEGORIES[c]: int(n) for c, n in enumerate(boxes.dropped) if n})
        items.append(AnnotatedImage(_find_image(folder / "images", txt.stem), boxes.xyxy, boxes.cls, boxes.ignored))
    return items


def _visdrone_splits(
    src: Path, val_fraction: float, seed: int, report: ConversionReport
) -> dict[str, list[AnnotatedImage]]:
    if (src / "annotations").is_dir():
        return _random_split(_visdrone_items(src, report), val_fraction, seed)
    splits: dict[str, list[AnnotatedImage]] = {}
    for folder in sorted(p for p in src.iterdir() if (p / "annotations").is_dir() and (p / "images").is_dir()):
        split = _visdrone_split_name(folder)
        if split is None:
            raise ConfigError(f"convert: {folder.name}: cannot tell its split (name should contain train, val or test)")
        splits.setdefault(split, []).extend(_visdrone_items(folder, report))
    if "train" not in splits:
        raise ConfigError(f"convert: {src}: no images/ + annotations/ here, nor a VisDrone '*-train' folder with them")
    return splits


def _write_item(item: AnnotatedImage, dst: Path, split: str, report: ConversionReport) -> None:
    out_image = dst / "images" / split / item.image.name
    out_image.parent.mkdir(parents=True, exist_ok=True)
    width, height = item.size
    if len(item.masked) or not (width and height):
        image = read_image(item.image)
        height, width = image.shape[:2]
        for x1, y1, x2, y2 in np.round(item.masked).astype(int):
            image[max(y1, 0) : max(y2, 0), max(x1, 0) : max(x2, 0)] = PAD_VALUE
        report.masked += len(item.masked)
    if len(item.masked):
        cv2.imwrite(str(out_image), image, [cv2.IMWRITE_JPEG_QUALITY, 95])
    else:
        shutil.copyfile(item.image, out_image)
    xyxy = np.clip(item.xyxy, 0, [width, height, width, height])
    inside = (xyxy[:, 2] > xyxy[:, 0]) & (xyxy[:, 3] > xyxy[:, 1])
    report.outside += int((~inside).sum())
    report.boxes.update(CLASS_NAMES[c] for c in item.cls[inside])
    write_yolo_labels(dst / "labels" / split / f"{item.image.stem}.txt", xyxy[inside], item.cls[inside], width, height)
