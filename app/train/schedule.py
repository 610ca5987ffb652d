"""Learning-rate and momentum schedule of YOLOv5: linear warm-up, then cosine decay from ``lr0`` to ``lr0 * lrf``.

The cosine factor is set per epoch; during the first ``warmup_iters`` iterations every group's rate is blended
from its warm-up start (``warmup_bias_lr`` for biases, 0 for the rest) to the epoch's rate, and SGD momentum
from ``warmup_momentum`` to ``momentum``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class Schedule:
    """lr0: base rate; lrf: final rate as a fraction of lr0; epochs: length of the cosine; warmup_iters:
    iterations of warm-up; momentum / warmup_momentum: SGD momentum (Adam beta1) after and at the start of
    warm-up; warmup_bias_lr: the biases' rate at the start of warm-up."""

    lr0: float
    lrf: float
    epochs: int
    warmup_iters: int
    momentum: float = 0.937
    warmup_momentum: float = 0.8
    warmup_bias_lr: float = 0.1

    def cosine(self, epoch: int) -> float:
        """Factor of lr0 for an epoch: 1 at epoch 0, lrf at the last epoch."""
        return ((1 - math.cos(epoch * math.pi / max(self.epochs, 1))) / 2) * (self.lrf - 1) + 1

    def apply(self, optimizer: torch.optim.Optimizer, epoch: int, iteration: int) -> float:
        """Set every group's rate (and momentum) for this iteration (counted over the whole run); returns the
        rate of the weights group."""
        target = self.lr0 * self.cosine(epoch)
        warm = iteration < self.warmup_iters
        for group in optimizer.param_groups:
            if warm:
                start = self.warmup_bias_lr if group.get("kind") == "bias" else 0.0
                group["lr"] = float(np.interp(iteration, [0, self.warmup_iters], [start, target]))
                momentum = float(np.interp(iteration, [0, self.warmup_iters], [self.warmup_momentum, self.momentum]))
            else:
                group["lr"], momentum = target, self.momentum
            if "momentum" in group:
                group["momentum"] = momentum
            elif "betas" in group:
                group["betas"] = (momentum, group["betas"][1])
        return next((g["lr"] for g in optimizer.param_groups if g.get("kind") == "weight"), target)
