"""Detection metrics: precision, recall, AP50 and AP50:95 per class and mean (the columns of the paper's Table 6),
and precision-recall curves (its Figure 11).

Matching is COCO's: per image and class, predictions in descending confidence each take the unmatched ground
truth box they overlap most, if that IoU is at least the threshold (0.50, 0.55, ..., 0.95); the rest are false
positives. AP is the area under the precision envelope sampled at 101 recall points (0, 0.01, ..., 1), the
COCO interpolation; AP50:95 averages it over the ten thresholds. Precision and recall are those at IoU 0.5 at
one confidence threshold: the given one, or else the one that maximises the F1 score averaged over classes
(as YOLOv5's val reports them; the highest such confidence). Means are over classes that have ground truth.

Example::

    result = evaluate_detections(predictions, ground_truth, ("car", "bus", "truck", "van"))
    result["mean"]["ap50"], result["classes"]["bus"]["ap50_95"]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from app.common.boxes import EPS, box_iou
from app.values import Detections

if TYPE_CHECKING:  # matplotlib is imported only where the curves are drawn
    from matplotlib.axes import Axes

IOU_THRESHOLDS = np.linspace(0.5, 0.95, 10)
RECALL_POINTS = np.linspace(0.0, 1.0, 101)
CONFIDENCE_GRID = np.linspace(0.0, 1.0, 1001)
"""Confidences at which precision, recall and F1 are tabulated to find the best-F1 operating point."""


@dataclass(frozen=True)
class GroundTruthBoxes:
    """Labelled boxes of one image. xyxy: (N, 4) pixels; cls: (N,) int64 class ids."""

    xyxy: np.ndarray
    cls: np.ndarray

    @classmethod
    def from_arrays(cls, xyxy: ArrayLike, cls_ids: ArrayLike) -> GroundTruthBoxes:
        return cls(np.asarray(xyxy, np.float64).reshape(-1, 4), np.asarray(cls_ids, np.int64).reshape(-1))


def match_image(pred: Detections, gt: GroundTruthBoxes | Detections) -> np.ndarray:
    """(P, T) bool: whether each prediction is a true positive at each IoU threshold (COCO greedy matching)."""
    tp = np.zeros((len(pred), len(IOU_THRESHOLDS)), bool)
    if not len(pred) or not len(gt.cls):
        return tp
    iou = box_iou(pred.xyxy, gt.xyxy)
    iou[pred.cls[:, None] != gt.cls[None, :]] = 0.0
    taken = np.zeros((len(IOU_THRESHOLDS), len(gt.cls)), bool)
    thresholds = IOU_THRESHOLDS[:, None] - EPS
    for p in np.argsort(-pred.conf, kind="stable"):
        candidates = np.where((iou[p][None, :] >= thresholds) & ~taken, iou[p][None, :], -1.0)  # (T, G)
        best = candidates.argmax(1)
        hit = candidates[np.arange(len(IOU_THRESHOLDS)), best] >= 0
        tp[p, hit] = True
        taken[np.flatnonzero(hit), best[hit]] = True
    return tp


def average_precision(recall: np.ndarray, precision: np.ndarray) -> tuple[float, np.ndarray]:
    """COCO 101-point AP of one precision-recall curve (points in descending-confidence order).

    Returns the AP and the interpolated precision (101,) at :data:`RECALL_POINTS`: the best precision at any
    recall at least that high, 0 past the last recall reached.
    """
    sampled = np.zeros(len(RECALL_POINTS))
    if len(precision):
        envelope = np.maximum.accumulate(precision[::-1])[::-1]
        at = np.searchsorted(recall, RECALL_POINTS, side="left")
        reached = at < len(envelope)
        sampled[reached] = envelope[at[reached]]
    return float(sampled.mean()), sampled


def evaluate_detections(
    predictions: Sequence[Detections],
    ground_truth: Sequence[GroundTruthBoxes | Detections],
    class_names: Sequence[str],
    conf_threshold: float | None = None,
) -> dict:
    """Score per-image predictions against per-image ground truth (same order, same class ids).

    Returns ``{"classes": {name: {precision, recall, ap50, ap50_95, n_gt, n_pred}}, "mean": {precision, recall,
    ap50, ap50_95}, "conf_threshold": the operating point, "n_images": int, "curves": {name: {"recall": (101,),
    "precision": (101,)}}}`` (curves at IoU 0.5, as lists). Metrics of a class without ground truth are None.
    """
    if len(predictions) != len(ground_truth):
        raise ValueError(f"{len(predictions)} prediction sets for {len(ground_truth)} ground-truth images")
    nc = len(class_names)
    conf = np.concatenate([p.conf for p in predictions] + [np.zeros(0)]).astype(np.float64)
    pred_cls = np.concatenate([p.cls for p in predictions] + [np.zeros(0, np.int64)]).astype(np.int64)
    tp = np.concatenate(
        [match_image(p, g) for p, g in zip(predictions, ground_truth)] + [np.zeros((0, len(IOU_THRESHOLDS)), bool)]
    )
    n_gt = np.bincount(
        np.concatenate([g.cls for g in ground_truth] + [np.zeros(0, np.int64)]).astype(np.int64), minlength=nc
    )[:nc]
    per_class: dict[str, dict[str, Any]] = {}  # float metrics (None without ground truth) and int counts
    curves, pr_curves = {}, []
    for c, name in enumerate(class_names):
        mine = np.flatnonzero(pred_cls == c)
        mine = mine[np.argsort(-conf[mine], kind="stable")]
        hits = tp[mine].astype(np.float64)
        tp_cum, fp_cum = np.cumsum(hits, 0), np.cumsum(1.0 - hits, 0)
        recall = tp_cum / max(n_gt[c], 1)
        precision = tp_cum / np.maximum(tp_cum + fp_cum, EPS)
        aps, sampled = zip(*(average_precision(recall[:, t], precision[:, t]) for t in range(len(IOU_THRESHOLDS))))
        pr_curves.append((conf[mine], recall[:, 0], precision[:, 0]))
        has_gt = n_gt[c] > 0
        per_class[name] = {
            "ap50": aps[0] if has_gt else None,
            "ap50_95": float(np.mean(aps)) if has_gt else None,
            "n_gt": int(n_gt[c]),
            "n_pred": int(len(mine)),
        }
        curves[name] = {"recall": RECALL_POINTS.tolist(), "precision": sampled[0].tolist()}
    scored = [c for c in range(nc) if n_gt[c] > 0]
    grid = CONFIDENCE_GRID if conf_threshold is None else np.array([float(conf_threshold)])
    at_grid = [_pr_at(grid, *curve) for curve in pr_curves]
    p_grid = np.array([p for p, _ in at_grid]).reshape(nc, len(grid))
    r_grid = np.array([r for _, r in at_grid]).reshape(nc, len(grid))
    best = 0
    if conf_threshold is None and scored:
        f1 = 2 * p_grid * r_grid / np.maximum(p_grid + r_grid, EPS)
        mean_f1 = f1[scored].mean(0)
        best = len(grid) - 1 - int(mean_f1[::-1].argmax())  # the highest confidence that reaches the best F1
    for c, name in enumerate(class_names):
        has_gt = n_gt[c] > 0
        per_class[name]["precision"] = float(p_grid[c, best]) if has_gt else None
        per_class[name]["recall"] = float(r_grid[c, best]) if has_gt else None
    mean = {
        key: float(np.mean([per_class[class_names[c]][key] for c in scored])) if scored else 0.0
        for key in ("precision", "recall", "ap50", "ap50_95")
    }
    operating = float(grid[best])
    return {
        "classes": per_class,
        "mean": mean,
        "conf_threshold": operating,
        "n_images": len(predictions),
        "curves": curves,
    }


def _pr_at(
    thresholds: np.ndarray, conf: np.ndarray, recall: np.ndarray, precision: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Precision and recall (each like ``thresholds``) of the predictions with confidence >= each threshold;
    ``conf`` descending with its cumulative ``recall`` and ``precision``. Nothing kept: precision 0, recall 0."""
    kept = np.searchsorted(-conf, -thresholds, side="right")  # how many have conf >= threshold
    has = kept > 0
    idx = np.maximum(kept - 1, 0)
    if not len(conf):
        return np.zeros(len(thresholds)), np.zeros(len(thresholds))
    return np.where(has, precision[idx], 0.0), np.where(has, recall[idx], 0.0)


def plot_pr_curves(result: dict, out_dir: Path) -> list[Path]:
    """Write ``pr_<class>.png`` for each class with ground truth and ``pr_curves.png`` with all of them and the
    mean (precision-recall at IoU 0.5, as the paper's Figure 11). Returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    scored = [n for n, m in result["classes"].items() if m["ap50"] is not None]

    def draw(ax: Axes, names: list[str], with_mean: bool) -> None:
        for name in names:
            curve = result["curves"][name]
            ax.plot(curve["recall"], curve["precision"], label=f"{name} {result['classes'][name]['ap50']:.3f}")
        if with_mean and names:
            mean = np.mean([result["curves"][n]["precision"] for n in names], axis=0)
            ax.plot(
                RECALL_POINTS,
                mean,
                color="black",
                linewidth=2.5,
                label=f"all classes {result['mean']['ap50']:.3f} AP50",
            )
        ax.set(xlim=(0, 1), ylim=(0, 1.02), xlabel="Recall", ylabel="Precision")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower left")

    figures = [([n], f"pr_{n}.png", False) for n in scored] + [(scored, "pr_curves.png", True)]
    for names, file_name, with_mean in figures:
        fig, ax = plt.subplots(figsize=(6, 5), dpi=100)
        draw(ax, names, with_mean)
        ax.set_title("Precision-recall (IoU 0.5)" if with_mean else f"{names[0]}: precision-recall (IoU 0.5)")
        fig.tight_layout()
        path = out_dir / file_name
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written
