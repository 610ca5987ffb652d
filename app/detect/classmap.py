"""Class maps: a model's own label set -> traffic-job's vehicle classes (car, bus, truck, van; SPEC section 3).

Classes map by name (case-insensitive), so a COCO model gives car(2) -> car(0), bus(5) -> bus(1),
truck(7) -> truck(2) and drops the other 77 classes; a VisDrone model also gives van; a model trained here has
exactly :data:`app.CLASS_NAMES`. COCO has no van class: ``van_from`` names a model class that should count as
van (none by default). ``extra`` keeps motorcycle and/or bicycle as their own classes (ids 4 and 5 of
:data:`app.STORED_CLASS_NAMES`) instead of dropping them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app import CLASS_NAMES, EXTRA_CLASS_NAMES, STORED_CLASS_NAMES

COCO_NAMES: tuple[str, ...] = (
    "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat", "traffic light",
    "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog", "horse", "sheep", "cow",
    "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella", "handbag", "tie", "suitcase", "frisbee",
    "skis", "snowboard", "sports ball", "kite", "baseball bat", "baseball glove", "skateboard", "surfboard",
    "tennis racket", "bottle", "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple",
    "sandwich", "orange", "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "couch",
    "potted plant", "bed", "dining table", "toilet", "tv", "laptop", "mouse", "remote", "keyboard", "cell phone",
    "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock", "vase", "scissors", "teddy bear",
    "hair drier", "toothbrush",
)  # fmt: skip


@dataclass(frozen=True)
class ClassMap:
    """model_names: the model's classes in index order; names: the output classes;
    to_output: ``(len(model_names),)`` int64, the output id of each model class, ``-1`` = dropped."""

    model_names: tuple[str, ...]
    names: tuple[str, ...]
    to_output: np.ndarray

    @classmethod
    def vehicles(
        cls, model_names: tuple[str, ...], van_from: str | None = None, extra: tuple[str, ...] = ()
    ) -> ClassMap:
        """Map model classes onto :data:`app.CLASS_NAMES` (and the ``extra`` two-wheelers) by name; ValueError
        when none of them is a vehicle."""
        unknown = sorted(set(extra) - set(EXTRA_CLASS_NAMES))
        if unknown:
            raise ValueError(f"extra classes {unknown} are not among {', '.join(EXTRA_CLASS_NAMES)}")
        wanted = {name: i for i, name in enumerate(STORED_CLASS_NAMES) if i < len(CLASS_NAMES) or name in extra}
        lowered = [name.strip().lower() for name in model_names]
        to_output = np.array([wanted.get(name, -1) for name in lowered], np.int64)
        if van_from is not None:
            if van_from.strip().lower() not in lowered:
                raise ValueError(f"van class {van_from!r} is not one of the model's classes")
            to_output[lowered.index(van_from.strip().lower())] = wanted["van"]
        if (to_output < 0).all():
            shown = ", ".join(model_names[:8]) + (", ..." if len(model_names) > 8 else "")
            raise ValueError(f"none of the model's classes ({shown}) maps to {', '.join(CLASS_NAMES)}")
        return cls(tuple(model_names), STORED_CLASS_NAMES if extra else CLASS_NAMES, to_output)

    @property
    def maps_van(self) -> bool:
        """Whether some model class becomes van (False for COCO without ``van_from``: van counts stay 0)."""
        return bool((self.to_output == CLASS_NAMES.index("van")).any())

    @classmethod
    def identity(cls, model_names: tuple[str, ...]) -> ClassMap:
        """Keep every model class with its own id (the raw mode the conformance tests use)."""
        return cls(tuple(model_names), tuple(model_names), np.arange(len(model_names), dtype=np.int64))

    @property
    def kept(self) -> np.ndarray:
        """``(len(model_names),)`` bool, True for model classes that are not dropped."""
        return self.to_output >= 0
