"""Starting weights of a training run: from scratch (YOLOv5's head-bias prior) or from a checkpoint.

:func:`load_matching_weights` copies every tensor of a checkpoint (ours, or an official YOLOv5 ``.pt``
through :func:`app.detect.checkpoint.read_weights`) whose name and shape the new model shares. What does not
fit is reported, not silently lost: the AIFI layer of a ``-aifi`` model has no counterpart in a YOLOv5
checkpoint (which holds SPPF there) and starts fresh; the Detect convolutions differ in shape when the class
count differs and are skipped, then get the from-scratch bias prior.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import torch

from app.detect.head import Detect
from app.detect.model import YoloV5
from app.detect.weights_file import read_weights

PRIOR_OBJECTS_PER_640 = 8
"""YOLOv5's objectness prior: about 8 objects in a 640 x 640 image."""


@dataclass(frozen=True)
class InitReport:
    """source: the checkpoint; loaded: tensors copied; fresh: model tensors the checkpoint lacks (e.g. AIFI);
    shape_mismatch: tensors of both whose shapes differ (e.g. the head when the class count differs);
    unused: checkpoint tensors the model has no place for (e.g. SPPF when the model has AIFI)."""

    source: Path
    loaded: int
    fresh: tuple[str, ...]
    shape_mismatch: tuple[str, ...]
    unused: tuple[str, ...]

    def summary(self) -> str:
        def layers(names: tuple[str, ...]) -> str:
            return ", ".join(sorted({".".join(n.split(".")[:2]) for n in names})) or "none"

        return (
            f"{self.source.name}: loaded {self.loaded} tensors; fresh: {layers(self.fresh)}; "
            f"shape mismatch skipped: {layers(self.shape_mismatch)}; unused: {layers(self.unused)}"
        )


@torch.no_grad()
def initialise_head_biases(head: Detect, levels: tuple[int, ...] | None = None) -> None:
    """Set the Detect biases to YOLOv5's priors: objectness ``log(8 / (640 / stride)^2)``, class
    ``log(0.6 / (nc - 0.99))``, so the first steps do not drown in confident false positives."""
    convs = head.level_convs()
    for i in levels if levels is not None else range(head.nl):
        conv_bias = convs[i].bias
        assert conv_bias is not None, "the Detect convolutions are built with a bias"
        bias = conv_bias.view(head.na, -1)
        bias[:, 4] += math.log(PRIOR_OBJECTS_PER_640 / (640 / head.strides[i]) ** 2)
        bias[:, 5:] += math.log(0.6 / (head.nc - 0.99)) if head.nc > 1 else 0.0


def load_matching_weights(model: YoloV5, weights: Path) -> InitReport:
    """Copy the tensors of ``weights`` that fit ``model`` (see the module docstring); returns what happened."""
    weights = Path(weights)
    source = read_weights(weights).state_dict
    target = model.state_dict()
    fits = {k: v for k, v in source.items() if k in target and v.shape == target[k].shape}
    mismatch = tuple(sorted(k for k in source if k in target and source[k].shape != target[k].shape))
    model.load_state_dict({**target, **{k: v.to(target[k].dtype) for k, v in fits.items()}})
    head_prefix = f"layers.{len(model.layers) - 1}.m."
    refit = tuple(sorted({int(k[len(head_prefix) :].split(".")[0]) for k in mismatch if k.startswith(head_prefix)}))
    if refit:
        initialise_head_biases(model.head, refit)
    return InitReport(
        weights,
        len(fits),
        tuple(sorted(set(target) - set(source))),
        mismatch,
        tuple(sorted(set(source) - set(target))),
    )
