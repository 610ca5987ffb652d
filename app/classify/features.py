"""Features for the type classifier that already know real vehicles: the detector's own COCO-trained class scores
over each crop, the box's size against the camera's perspective, and the detector's own calls along the track.

Measured on the labelled real clips, leave-one-clip-out (``tests/benchmarks/real_class_benchmark.py``,
``docs/classifier.md``): a logistic regression on these 84 numbers per crop found more of the vans than the
detector's backbone/neck maps pooled over the box (64 to 896 channels) did; with a handful of vans the pooled
maps learn the labelled clips' cameras rather than the vehicles.

- **Class scores** (80 for a COCO model): the detector run on the letterboxed crop (128 px, 10 % context), each
  class's sigmoid probability averaged over every anchor of the three levels weighted by its objectness, as a
  log. A van scores as "car", "truck" and "bus" in a proportion of its own, which no car has.
- **Size residuals** (2): log width and log height of the box minus what the camera's perspective predicts at
  that place in the picture, from a robust quadratic fit over all the video's boxes (most of which are cars). On
  the labelled clips the vans came out 16-77 % taller than the fit, the cars at most 15-32 %, with no calibration.
- **Detector calls** (2): the share of the crop's track's detections that the detector itself called "truck",
  and "bus", over the whole track in the full frame, less the same shares' mean over the video's tracks
  (:func:`track_calls`). COCO has no van: from frame to frame it calls a van "car", "truck" or "bus", where it
  calls a car "car" nearly always (on the labelled clips the vans' share of truck and bus calls was 0.05-1.0, 95 %
  of the cars' 0.07 or less).

Example::

    extractor = DetectorFeatures.from_checkpoint(read_weights(Path("yolov5n.pt")))
    x = crop_features(extractor, crops)                         # (N, 80) float32, then size and calls
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from app import CLASS_NAMES
from app.detect.checkpoint import DetectorCheckpoint, build_model_from_checkpoint
from app.detect.model import YoloV5
from app.reid.crops import crops_to_tensor

FEATURE_INPUT_SIZE = 128
"""Side of the letterboxed crops the detector sees, pixels."""
FEATURE_MARGIN = 0.1
"""Context around the box in those crops, as a share of its size on each side."""
SIZE_FEATURES = 2
"""Size residuals per crop: log width, log height."""
CALL_FEATURES = 2
"""Detector calls per crop: the share of its track's detections called truck, and bus (:func:`track_calls`)."""
MIN_CALL_TRACKS = 10
"""A video with fewer tracks keeps its calls as they are, not against its typical track: too few to tell it."""


class DetectorFeatures(nn.Module):
    """(N, 3, S, S) RGB crops in [0, 1] -> (N, nc) log objectness-weighted class probabilities of a detector."""

    def __init__(self, model: YoloV5) -> None:
        super().__init__()
        self.model = model.eval()

    @classmethod
    def from_checkpoint(cls, checkpoint: DetectorCheckpoint, path: Path | str = "<detector>") -> DetectorFeatures:
        return cls(build_model_from_checkpoint(checkpoint, path))

    @property
    def num_features(self) -> int:
        return int(self.model.nc)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        head = self.model.head
        weighted = torch.zeros(images.shape[0], head.nc)
        total = torch.zeros(images.shape[0], 1)
        for level in self.model(images):
            rows = level.float().view(level.shape[0], head.na, head.no, *level.shape[2:])
            objectness = torch.sigmoid(rows[:, :, 4])  # (N, na, H, W)
            weighted += (torch.sigmoid(rows[:, :, 5:]) * objectness[:, :, None]).sum((1, 3, 4))
            total += objectness.sum((1, 2, 3))[:, None]
        return torch.log((weighted / total.clamp_min(1e-12)).clamp(1e-4, 1.0))


def crop_features(extractor: DetectorFeatures, crops: np.ndarray, batch: int = 64) -> np.ndarray:
    """(N, S, S, 3) uint8 BGR letterboxes -> (N, nc) float32 detector features."""
    out = [np.zeros((0, extractor.num_features), np.float32)]
    with torch.inference_mode():
        for start in range(0, len(crops), batch):
            images = crops_to_tensor(crops[start : start + batch], (0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
            out.append(extractor(images).numpy())
    return np.concatenate(out)


MIN_FIT_BOXES = 12
"""Boxes a video needs for its perspective fit (:func:`size_residuals`); with fewer, sizes are unknown."""


def size_residuals(video_xyxy: np.ndarray, xyxy: np.ndarray, frame_size: tuple[int, int]) -> np.ndarray:
    """(M, 2) log width and log height of boxes ``xyxy`` (M, 4) minus the video's perspective fit at their place.

    video_xyxy: (K, 4) source-pixel boxes of the whole video (every detected point of every track), to which
    log w and log h are fitted as quadratics in the box's bottom-centre (x, y) as shares of ``frame_size``
    (width, height); twice refitted without the boxes more than 2.5 robust deviations off, so the fit is the
    typical vehicle (a car) there. Zeros for a video with fewer than :data:`MIN_FIT_BOXES` boxes.
    """
    xyxy = np.asarray(xyxy, np.float64).reshape(-1, 4)
    fit_boxes = np.asarray(video_xyxy, np.float64).reshape(-1, 4)
    if len(fit_boxes) < MIN_FIT_BOXES:
        return np.zeros((len(xyxy), SIZE_FEATURES), np.float32)

    def design(b: np.ndarray) -> np.ndarray:
        x = (b[:, 0] + b[:, 2]) / 2 / frame_size[0]
        y = b[:, 3] / frame_size[1]
        return np.stack([np.ones_like(x), x, y, x * y, x * x, y * y], axis=1)

    def log_size(b: np.ndarray) -> np.ndarray:
        return np.log(np.maximum(np.stack([b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]], axis=1), 1.0))

    a, target = design(fit_boxes), log_size(fit_boxes)
    keep = np.ones(len(a), bool)
    for _ in range(3):
        coef = np.linalg.lstsq(a[keep], target[keep], rcond=None)[0]
        residual = np.abs(target - a @ coef)
        spread = 1.4826 * np.median(residual[keep], axis=0)
        keep = (residual <= 2.5 * np.maximum(spread, 1e-3)).all(axis=1)
        if keep.sum() < MIN_FIT_BOXES:
            break
    return (log_size(xyxy) - design(xyxy) @ coef).astype(np.float32)


def track_calls(track_id: np.ndarray, cls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(M,) track ids and our class ids of a video's detected points -> (T,) its tracks (ascending) and (T,
    CALL_FEATURES) float32 their detector calls against the video's typical track: the share of each track's
    detections the detector called truck, and bus, less those shares' mean over the video's tracks (where it has
    :data:`MIN_CALL_TRACKS` or more), as the size residuals are against the video's typical box. A view in which
    the detector calls cars "truck" now and then (haarcascades video1, from behind at 320 x 240: a mean truck
    share of 0.11 over its tracks, against saoyan's 0.004) then does not make its cars look like vans."""
    ids, track = np.unique(np.asarray(track_id, np.int64), return_inverse=True)
    cls = np.asarray(cls, np.int64)
    total = np.bincount(track, minlength=len(ids)).clip(1)
    calls = np.stack(
        [np.bincount(track, cls == CLASS_NAMES.index(name), len(ids)) / total for name in ("truck", "bus")], axis=1
    ).reshape(len(ids), CALL_FEATURES)
    if len(ids) >= MIN_CALL_TRACKS:
        calls = calls - calls.mean(axis=0)
    return ids, calls.astype(np.float32)


def head_inputs(
    scores: np.ndarray, size: np.ndarray | None, calls: np.ndarray | None, with_calls: bool = True
) -> np.ndarray:
    """(N, nc) class scores of N crops (:func:`crop_features`), their (N, 2) size residuals and (N, 2) detector
    calls -> the (N, nc + 4) float32 rows a :class:`LinearHead` takes; zeros where ``size`` or ``calls`` is None
    (the typical vehicle's size, never called truck or bus). ``with_calls`` False leaves the calls out, for a head
    saved before they were features (nc + 2 inputs)."""
    n = len(scores)
    parts = [np.asarray(scores, np.float32), _or_zeros(size, n, SIZE_FEATURES)]
    if with_calls:
        parts.append(_or_zeros(calls, n, CALL_FEATURES))
    return np.concatenate(parts, axis=1)


def _or_zeros(values: np.ndarray | None, n: int, width: int) -> np.ndarray:
    return np.zeros((n, width), np.float32) if values is None else np.asarray(values, np.float32)


@dataclass(frozen=True)
class LinearHead:
    """A class-balanced multinomial logistic regression on standardised features: mean, scale (D,); weight
    (D, C); bias (C,)."""

    mean: np.ndarray
    scale: np.ndarray
    weight: np.ndarray
    bias: np.ndarray

    def probabilities(self, features: np.ndarray) -> np.ndarray:
        """(N, D) features -> (N, C) softmax probabilities."""
        logits = ((features - self.mean) / self.scale) @ self.weight + self.bias
        logits -= logits.max(axis=1, keepdims=True)
        e = np.exp(logits)
        return e / e.sum(axis=1, keepdims=True)


def fit_linear_head(features: np.ndarray, labels: np.ndarray, n_classes: int, l2: float = 1.0) -> LinearHead:
    """Fit :class:`LinearHead` to (N, D) features and (N,) class indices in ``range(n_classes)``.

    Each class weighs as much as any other in the loss, whatever its count (5 vans count as much as 150 cars);
    ``l2`` is the penalty on the weights per sample. Full-batch L-BFGS, deterministic.
    """
    features = np.asarray(features, np.float64)
    mean = features.mean(axis=0)
    scale = features.std(axis=0) + 1e-3
    z = torch.as_tensor((features - mean) / scale, dtype=torch.float64)
    y = torch.as_tensor(np.asarray(labels, np.int64))
    counts = np.bincount(labels, minlength=n_classes).clip(1)
    class_weight = torch.as_tensor(len(labels) / (n_classes * counts), dtype=torch.float64)
    weight = torch.zeros(z.shape[1], n_classes, dtype=torch.float64, requires_grad=True)
    bias = torch.zeros(n_classes, dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.LBFGS([weight, bias], max_iter=300, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = nn.functional.cross_entropy(z @ weight + bias, y, weight=class_weight)
        loss = loss + l2 * (weight**2).sum() / len(y)
        loss.backward()
        return loss

    optimizer.step(closure)
    return LinearHead(
        mean.astype(np.float32), scale.astype(np.float32), weight.detach().numpy().astype(np.float32),
        bias.detach().numpy().astype(np.float32),
    )  # fmt: skip
