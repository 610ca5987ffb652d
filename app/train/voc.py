"""Pascal VOC XML annotations (the paper's labelling route, section 2.2.2) -> boxes for a YOLO-txt dataset.

A VOC folder holds ``Annotations/<id>.xml``, ``JPEGImages/<id>.jpg`` and optionally ``ImageSets/Main/
{train,val}.txt``. One XML per image::

    <annotation>
      <filename>0001.jpg</filename>
      <size><width>640</width><height>360</height><depth>3</depth></size>
      <object><name>car</name><difficult>0</difficult>
        <bndbox><xmin>10</xmin><ymin>20</ymin><xmax>80</xmax><ymax>60</ymax></bndbox></object>
    </annotation>

VOC pixel coordinates are 1-based and inclusive, so ``xmin..xmax`` covers the continuous span
``[xmin - 1, xmax]``. Every problem (malformed XML, a missing or non-numeric field, an empty box) is an
:class:`~app.errors.InputFormatError` naming the file and the line of the offending element.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

import numpy as np

from app.errors import InputFormatError


@dataclass
class _Element:
    tag: str
    line: int
    text: str = ""
    children: list[_Element] = field(default_factory=list)

    def find(self, tag: str) -> _Element | None:
        return next((c for c in self.children if c.tag == tag), None)


def _parse_xml(path: Path) -> _Element:
    """The element tree with the line of every start tag (ElementTree keeps no line numbers)."""
    parser = expat.ParserCreate()
    stack: list[_Element] = []
    roots: list[_Element] = []

    def start(tag: str, _attrs: dict) -> None:
        element = _Element(tag, parser.CurrentLineNumber)
        (stack[-1].children if stack else roots).append(element)
        stack.append(element)

    def end(_tag: str) -> None:
        stack.pop()

    def text(data: str) -> None:
        if stack:
            stack[-1].text += data

    parser.StartElementHandler, parser.EndElementHandler, parser.CharacterDataHandler = start, end, text
    try:
        parser.Parse(path.read_bytes(), True)
    except expat.ExpatError as exc:
        raise InputFormatError(f"{path}:{exc.lineno}: malformed XML: {expat.ErrorString(exc.code)}") from None
    except OSError as exc:
        raise InputFormatError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return roots[0]


@dataclass(frozen=True)
class VocAnnotation:
    """One VOC XML file. filename: the image's file name ('' when absent); width, height: from ``<size>``
    (0 when absent); names: (N,) object names as written; xyxy: (N, 4) float32 continuous pixel boxes;
    difficult: (N,) bool; lines: (N,) line of each ``<object>`` in the file."""

    source: Path
    filename: str
    width: int
    height: int
    names: tuple[str, ...]
    xyxy: np.ndarray
    difficult: np.ndarray
    lines: tuple[int, ...]


def _number(path: Path, parent: _Element, tag: str, what: str) -> float:
    element = parent.find(tag)
    if element is None:
        raise InputFormatError(f"{path}:{parent.line}: {what} lacks <{tag}>")
    try:
        return float(element.text.strip())
    except ValueError:
        raise InputFormatError(
            f"{path}:{element.line}: {what} <{tag}> is not a number: {element.text.strip()!r}"
        ) from None


def read_voc_xml(path: Path) -> VocAnnotation:
    """Parse one VOC annotation file (see the module docstring for the conventions and errors)."""
    path = Path(path)
    root = _parse_xml(path)
    if root.tag != "annotation":
        raise InputFormatError(f"{path}:{root.line}: root element is <{root.tag}>, VOC has <annotation>")
    filename_el = root.find("filename")
    filename = filename_el.text.strip() if filename_el is not None else ""
    size = root.find("size")
    width = height = 0
    if size is not None:
        width, height = int(_number(path, size, "width", "<size>")), int(_number(path, size, "height", "<size>"))
    names, boxes, difficult, lines = [], [], [], []
    for obj in (c for c in root.children if c.tag == "object"):
        name_el = obj.find("name")
        if name_el is None or not name_el.text.strip():
            raise InputFormatError(f"{path}:{obj.line}: <object> has no <name>")
        name = name_el.text.strip()
        what = f"object {name!r}"
        bndbox = obj.find("bndbox")
        if bndbox is None:
            raise InputFormatError(f"{path}:{obj.line}: {what} has no <bndbox>")
        x1, y1, x2, y2 = (_number(path, bndbox, t, f"{what} <bndbox>") for t in ("xmin", "ymin", "xmax", "ymax"))
        if x2 < x1 or y2 < y1:
            raise InputFormatError(f"{path}:{bndbox.line}: {what} box has xmax < xmin or ymax < ymin")
        hard = obj.find("difficult")
        names.append(name)
        boxes.append((x1 - 1.0, y1 - 1.0, x2, y2))  # 1-based inclusive -> continuous span
        difficult.append(hard is not None and hard.text.strip() not in ("", "0"))
        lines.append(obj.line)
    return VocAnnotation(
        path,
        filename,
        width,
        height,
        tuple(names),
        np.asarray(boxes, np.float32).reshape(-1, 4),
        np.asarray(difficult, bool),
        tuple(lines),
    )


def voc_split_ids(src: Path) -> dict[str, list[str]] | None:
    """Image ids of the ``ImageSets/Main`` train and val lists, or None when the folder has none."""
    main = Path(src) / "ImageSets" / "Main"
    lists = {split: main / f"{split}.txt" for split in ("train", "val")}
    if not all(p.is_file() for p in lists.values()):
        return None
    return {split: [ln.split()[0] for ln in p.read_text().splitlines() if ln.strip()] for split, p in lists.items()}
