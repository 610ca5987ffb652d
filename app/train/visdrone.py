"""VisDrone-DET annotations (the paper's training data, sections 2.2 and 5.3) -> vehicle boxes and ignored regions.

A VisDrone-DET split (``VisDrone2019-DET-train`` ...) holds ``images/<id>.jpg`` and ``annotations/<id>.txt``,
one line per box::

    bbox_left,bbox_top,bbox_width,bbox_height,score,category,truncation,occlusion

in pixels. Categories: 0 ignored region, 1 pedestrian, 2 people, 3 bicycle, 4 car, 5 van, 6 truck, 7 tricycle,
8 awning-tricycle, 9 bus, 10 motor, 11 others. ``score`` is 1 for a box that counts and 0 for one the official
evaluation ignores. Here: cars, vans, trucks and buses become our classes (SPEC section 3); ignored regions
(category 0, or any box with score 0) are returned separately so the converter can paint them grey, because
they hold unlabelled objects the detector must not learn as background; every other category is dropped.
A malformed or partial line is an :class:`~app.errors.InputFormatError` ``file:line: ...``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.errors import InputFormatError

VISDRONE_CATEGORIES: tuple[str, ...] = (
    "ignored regions", "pedestrian", "people", "bicycle", "car", "van", "truck", "tricycle", "awning-tricycle",
    "bus", "motor", "others",
)  # fmt: skip
VISDRONE_TO_VEHICLE: dict[int, int] = {4: 0, 9: 1, 6: 2, 5: 3}
"""VisDrone category -> traffic-job class id (car 0, bus 1, truck 2, van 3)."""
IGNORED_REGION = 0


@dataclass(frozen=True)
class VisDroneBoxes:
    """One annotation file, split the way training needs it. xyxy: (N, 4) float32 vehicle boxes in pixels;
    cls: (N,) int64 traffic-job class ids; ignored: (K, 4) float32 regions to mask; dropped: (12,) int64 boxes
    of each VisDrone category that were dropped (not vehicles)."""

    xyxy: np.ndarray
    cls: np.ndarray
    ignored: np.ndarray
    dropped: np.ndarray


def read_visdrone_annotations(path: Path) -> VisDroneBoxes:
    """Parse one VisDrone-DET annotation file (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputFormatError(f"{path}: cannot read: {exc.strerror or exc}") from None
    rows = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        line = line.strip().rstrip(",")  # some files end every line with a comma
        if not line:
            continue
        fields = [f.strip() for f in line.split(",")]
        if len(fields) != 8:
            raise InputFormatError(
                f"{path}:{lineno}: expected 8 values 'left,top,width,height,score,category,truncation,occlusion', "
                f"got {len(fields)}"
            )
        try:
            values = [int(f) for f in fields]
        except ValueError:
            raise InputFormatError(f"{path}:{lineno}: values must be integers, got {line!r}") from None
        left, top, width, height, score, category = values[:6]
        if not 0 <= category < len(VISDRONE_CATEGORIES):
            raise InputFormatError(f"{path}:{lineno}: category {category} is not 0..{len(VISDRONE_CATEGORIES) - 1}")
        if width <= 0 or height <= 0:
            raise InputFormatError(f"{path}:{lineno}: box has width {width}, height {height} (must be > 0)")
        if left < 0 or top < 0 or score not in (0, 1):
            raise InputFormatError(f"{path}:{lineno}: negative box corner or score not 0/1 in {line!r}")
        rows.append((left, top, left + width, top + height, score, category))
    data = np.asarray(rows, np.int64).reshape(-1, 6)
    categories, scores = data[:, 5], data[:, 4]
    ignored = (categories == IGNORED_REGION) | (scores == 0)
    vehicle = ~ignored & np.isin(categories, list(VISDRONE_TO_VEHICLE))
    lookup = np.full(len(VISDRONE_CATEGORIES), -1, np.int64)
    lookup[list(VISDRONE_TO_VEHICLE)] = list(VISDRONE_TO_VEHICLE.values())
    return VisDroneBoxes(
        xyxy=data[vehicle, :4].astype(np.float32),
        cls=lookup[categories[vehicle]],
        ignored=data[ignored, :4].astype(np.float32),
        dropped=np.bincount(categories[~ignored & ~vehicle], minlength=len(VISDRONE_CATEGORIES)).astype(np.int64),
    )
