"""Exponential moving average of model weights (YOLOv5's ModelEMA): the averaged model is the one validated and saved.

``ema = decay * (1 - exp(-updates / tau))`` ramps from 0 to ``decay``, so early updates follow the model
closely and later ones average over about ``1 / (1 - decay)`` steps. BatchNorm running statistics are averaged
with the weights; integer buffers (``num_batches_tracked``) are copied.
"""

from __future__ import annotations

import copy
import math
from typing import Generic, TypeVar

import torch
from torch import nn

Model = TypeVar("Model", bound=nn.Module)


class ModelEMA(Generic[Model]):
    """A frozen copy of ``model`` in eval mode, moved towards it by :meth:`update` after every optimizer step."""

    def __init__(self, model: Model, decay: float = 0.9999, tau: float = 2000.0, updates: int = 0) -> None:
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.decay = decay
        self.tau = tau
        self.updates = updates

    def current_decay(self) -> float:
        return self.decay * (1 - math.exp(-self.updates / self.tau))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.current_decay()
        source = model.state_dict()
        for name, value in self.model.state_dict().items():
            if value.dtype.is_floating_point:
                value.mul_(d).add_(source[name].detach(), alpha=1 - d)
            else:
                value.copy_(source[name])
