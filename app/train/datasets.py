"""YOLO-txt detection datasets: a DATA.yaml, ``images/<split>/`` and ``labels/<split>/`` with one line per box.

Layout (the YOLOv5 convention, so datasets made here train there too and back)::

    DATA.yaml                  path: .            (root, relative to this file; default: its folder)
                               train: images/train  (a folder of images, a .txt list of image paths, or a list)
                               val: images/val
                               names: [car, bus, truck, van]   (or {0: car, 1: bus, ...})
    images/train/0001.png
    labels/train/0001.txt      cls cx cy w h      class id, box centre and size divided by the image size

The label file of an image is its path with the last ``images`` folder replaced by ``labels`` and the suffix by
``.txt``; an image without one is a background image (no objects). Every label line is checked when the
dataset is opened: a malformed one is an :class:`~app.errors.InputFormatError` ``file:line: ...``.

Example::

    data = read_data_yaml(Path("datasets/visdrone/DATA.yaml"))
    train = YoloDataset(data, "train")
    sample = train.load(0)          # Sample(image (H, W, 3) BGR, xyxy (N, 4) px, cls (N,))
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from app.common.text_lines import text_lines
from app.config import DataConfig
from app.detect.source import IMAGE_SUFFIXES
from app.errors import ConfigError, InputFormatError

DATA_YAML = "DATA.yaml"


@dataclass(frozen=True)
class Labels:
    """The boxes of one label file. cls: (N,) int64; cxcywh: (N, 4) float32 centre x, centre y, width, height
    as fractions of the image width and height."""

    cls: np.ndarray
    cxcywh: np.ndarray

    def __len__(self) -> int:
        return len(self.cls)

    def xyxy(self, width: int, height: int) -> np.ndarray:
        """(N, 4) float32 corner boxes in pixels of a ``width x height`` image, clipped to it."""
        cx, cy, w, h = self.cxcywh.T
        boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1) * [width, height, width, height]
        return np.clip(boxes, 0, [width, height, width, height]).astype(np.float32)


@dataclass(frozen=True)
class Sample:
    """One labelled image. image: (H, W, 3) uint8 BGR; xyxy: (N, 4) float32 boxes in its pixels; cls: (N,) int64."""

    image: np.ndarray
    xyxy: np.ndarray
    cls: np.ndarray


def read_data_yaml(path: Path) -> DataConfig:
    """Parse a DATA.yaml; ConfigError naming the file and the field for anything missing or wrong."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file: expected a DATA.yaml with path, train, val and names") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a mapping with path, train, val and names")
    root = Path(doc.get("path") or ".")
    root = root if root.is_absolute() else (path.parent / root)
    names = doc.get("names")
    if isinstance(names, dict):
        if sorted(names) != list(range(len(names))):
            raise ConfigError(f"{path}: names: ids must be 0..{len(names) - 1}, got {sorted(names)}")
        names = [names[i] for i in range(len(names))]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
        raise ConfigError(f"{path}: names: expected a non-empty list of class names")
    splits: dict[str, tuple[Path, ...]] = {}
    for split in ("train", "val", "test"):
        entry = doc.get(split)
        if entry is None:
            continue
        entries = entry if isinstance(entry, list) else [entry]
        if not all(isinstance(e, str) and e for e in entries):
            raise ConfigError(f"{path}: {split}: expected a path or a list of paths")
        splits[split] = tuple(p if p.is_absolute() else root / p for p in map(Path, entries))
    for required in ("train", "val"):
        if required not in splits:
            raise ConfigError(f"{path}: {required}: missing (a folder of images or a list file, relative to path)")
    return DataConfig(path, root, splits, tuple(names))


def write_data_yaml(path: Path, names: tuple[str, ...], splits: dict[str, str], root: str = ".") -> Path:
    """Write a DATA.yaml with ``root`` relative to its folder and splits relative to the root; returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"path": root, **splits, "names": list(names)}
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return path


def label_path(image: Path) -> Path:
    """``.../images/<split>/a.png`` -> ``.../labels/<split>/a.txt`` (the last ``images`` folder is swapped)."""
    parts = list(Path(image).parts)
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] == "images":
            parts[i] = "labels"
            return Path(*parts).with_suffix(".txt")
    raise ValueError(f"{image}: not inside an 'images' folder, so it has no label file")


def split_images(data: DataConfig, split: str) -> list[Path]:
    """The image files of a split, in name order within each entry."""
    if split not in data.splits:
        raise ConfigError(f"{data.source}: {split}: no such split (has {', '.join(data.splits)})")
    images: list[Path] = []
    for entry in data.splits[split]:
        if entry.is_dir():
            images += sorted(p for p in entry.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
        elif entry.is_file() and entry.suffix == ".txt":
            lines = [ln.strip() for ln in entry.read_text().splitlines()]
            images += [Path(ln) if Path(ln).is_absolute() else data.root / ln for ln in lines if ln]
        else:
            raise ConfigError(f"{data.source}: {split}: {entry} is neither a folder of images nor a .txt list")
    return images


def read_yolo_labels(path: Path, nc: int) -> Labels:
    """Parse one label file of ``cls cx cy w h`` lines (blank lines allowed); InputFormatError ``file:line``."""
    path = Path(path)
    rows: list[list[float]] = []
    for lineno, line in text_lines(path):
        fields = line.split()
        if len(fields) != 5:
            raise InputFormatError(f"{path}:{lineno}: expected 5 values 'cls cx cy w h', got {len(fields)}")
        try:
            values = [float(v) for v in fields]
        except ValueError as exc:
            raise InputFormatError(f"{path}:{lineno}: not a number: {exc}") from None
        cls, cx, cy, w, h = values
        if cls != int(cls) or not 0 <= cls < nc:
            raise InputFormatError(f"{path}:{lineno}: class {fields[0]} is not an id in 0..{nc - 1}")
        if not all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in (cx, cy, w, h)):
            raise InputFormatError(
                f"{path}:{lineno}: box values must be fractions in [0, 1], got {' '.join(fields[1:])}"
            )
        if w <= 0 or h <= 0:
            raise InputFormatError(f"{path}:{lineno}: box has zero width or height")
        rows.append(values)
    data = np.asarray(rows, np.float64).reshape(-1, 5)
    return Labels(data[:, 0].astype(np.int64), data[:, 1:].astype(np.float32))


def write_yolo_labels(path: Path, xyxy: np.ndarray, cls: np.ndarray, width: int, height: int) -> None:
    """Write (N, 4) pixel boxes of a ``width x height`` image with their (N,) class ids as a label file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    xyxy = np.clip(np.asarray(xyxy, np.float64).reshape(-1, 4), 0, [width, height, width, height])
    cx, cy = (xyxy[:, 0] + xyxy[:, 2]) / 2 / width, (xyxy[:, 1] + xyxy[:, 3]) / 2 / height
    w, h = (xyxy[:, 2] - xyxy[:, 0]) / width, (xyxy[:, 3] - xyxy[:, 1]) / height
    lines = [f"{int(c)} {x:.6f} {y:.6f} {bw:.6f} {bh:.6f}\n" for c, x, y, bw, bh in zip(cls, cx, cy, w, h)]
    path.write_text("".join(lines))


def read_image(path: Path) -> np.ndarray:
    """(H, W, 3) uint8 BGR; InputFormatError when the file is not a readable image."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputFormatError(f"{path}: not a readable image")
    return image


class YoloDataset:
    """The images of one split with their labels, all label files parsed (and checked) up front.

    images: the image files; labels: their :class:`Labels`; names: class names. ``load(i)`` reads image ``i``.
    """

    def __init__(self, data: DataConfig | Path, split: str = "train") -> None:
        self.data = data if isinstance(data, DataConfig) else read_data_yaml(data)
        self.split = split
        self.images = split_images(self.data, split)
        if not self.images:
            where = ", ".join(map(str, self.data.splits[split]))
            raise ConfigError(f"{self.data.source}: {split}: no images found in {where}")
        self.labels = [self._labels(image) for image in self.images]
        if not any(label_path(image).is_file() for image in self.images):
            raise ConfigError(
                f"{self.data.source}: {split}: none of its {len(self.images)} images has a label file (the first "
                f"would be {label_path(self.images[0])}): a split of background images only is most likely a "
                "labels folder in the wrong place"
            )

    def _labels(self, image: Path) -> Labels:
        try:
            path = label_path(image)
        except ValueError as exc:
            raise ConfigError(f"{self.data.source}: {self.split}: {exc}") from None
        if not path.is_file():  # a background image
            return Labels(np.zeros(0, np.int64), np.zeros((0, 4), np.float32))
        return read_yolo_labels(path, self.data.nc)

    @property
    def names(self) -> tuple[str, ...]:
        return self.data.names

    def __len__(self) -> int:
        return len(self.images)

    def load(self, index: int) -> Sample:
        image = read_image(self.images[index])
        labels = self.labels[index]
        return Sample(image, labels.xyxy(image.shape[1], image.shape[0]), labels.cls)

    def class_counts(self) -> np.ndarray:
        """(nc,) int64 boxes of each class over the split."""
        counts = np.zeros(self.data.nc, np.int64)
        for labels in self.labels:
            np.add.at(counts, labels.cls, 1)
        return counts
