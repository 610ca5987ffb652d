"""Rough recall check of the imported official YOLOv5n on the CDnet 2012 baseline/highway sequence.

    python tests/benchmarks/cdnet_recall.py                     # every frame of the temporal ROI (470-1700)
    python tests/benchmarks/cdnet_recall.py --step 5 --json     # every 5th frame, JSON line at the end

Data: ../shared/data/cdnet-highway/highway (320x240 JPG frames, per-pixel ground-truth PNGs; see SOURCE.txt).
Mask values: 0 static, 50 shadow, 85 outside the ROI, 170 unknown (motion boundary), 255 moving object.

Choices (deliberately simple; this is a sanity check, not a benchmark with a leaderboard meaning):
  * Ground-truth boxes are the bounding boxes of the 8-connected components of ``mask == 255``, restricted to
    ROI.bmp (all of the frame for highway). Components with fewer than ``--min-area`` pixels are *ignored*:
    neither counted as misses nor as targets. Two touching cars become one component (one GT box); that costs
    recall at high IoU and is one reason the headline threshold is IoU 0.3 (masks are also tighter than boxes).
  * Only frames inside temporalROI.txt are scored (the GT outside it is not annotated).
  * Detections are the detector's vehicle classes (car, bus, truck mapped by app.detect); every class counts.
  * Matching per frame: greedy one-to-one on IoU, best pair first, pairs below the threshold never match.
  * Recall = matched GT boxes / GT boxes. "Precision-ish" = matched detections / scored detections, where an
    unmatched detection is dropped from the count (not scored) if it has IoU >= the threshold with an ignored
    small component, or if most (> 50 %) of its box lies outside the ROI. Vehicles that are present but not
    moving have no 255 pixels and would count as false positives; highway has few of those, hence "-ish".
    Most remaining "false positives" are distant cars at the top edge of the frame whose masks merge into one
    blob with their neighbours, so a second, looser figure is printed too: ``on_motion`` = fraction of all
    detections that are matched (IoU 0.3) or whose box is at least ``--motion-frac`` moving (255) pixels.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.config import DetectorConfig  # noqa: E402
from app.detect.detector import load_detector  # noqa: E402
from app.detect.weights_file import convert_weights  # noqa: E402

DEFAULT_DATA = ROOT.parent / "shared" / "data" / "cdnet-highway" / "highway"
DEFAULT_WEIGHTS = ROOT.parent / "shared" / "data" / "weights" / "yolov5n-coco" / "yolov5n.pt"
IOU_THRESHOLDS = (0.3, 0.5)


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box in ``a`` (N, 4) with every box in ``b`` (M, 4), xyxy."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-9)


def greedy_match(iou: np.ndarray, threshold: float) -> list[tuple[int, int]]:
    """One-to-one pairs (row, col), best IoU first, each at least ``threshold``."""
    pairs = []
    if iou.size == 0:
        return pairs
    rows, cols = np.nonzero(iou >= threshold)
    order = np.argsort(-iou[rows, cols], kind="stable")
    used_r, used_c = set(), set()
    for k in order:
        r, c = int(rows[k]), int(cols[k])
        if r in used_r or c in used_c:
            continue
        used_r.add(r)
        used_c.add(c)
        pairs.append((r, c))
    return pairs


def gt_boxes(mask: np.ndarray, roi: np.ndarray, min_area: int) -> tuple[np.ndarray, np.ndarray]:
    """(kept, ignored) xyxy boxes (pixel-edge coordinates) of the moving-object components."""
    moving = ((mask == 255) & roi).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(moving, connectivity=8)
    kept, ignored = [], []
    for i in range(1, n):
        x, y, w, h, area = stats[i]
        box = [x, y, x + w, y + h]
        (kept if area >= min_area else ignored).append(box)
    as_array = lambda boxes: np.asarray(boxes, dtype=np.float64).reshape(-1, 4)  # noqa: E731
    return as_array(kept), as_array(ignored)


def outside_roi_fraction(box: np.ndarray, roi: np.ndarray) -> float:
    h, w = roi.shape
    x1, y1 = int(max(0, np.floor(box[0]))), int(max(0, np.floor(box[1])))
    x2, y2 = int(min(w, np.ceil(box[2]))), int(min(h, np.ceil(box[3])))
    if x2 <= x1 or y2 <= y1:
        return 1.0
    return 1.0 - float(roi[y1:y2, x1:x2].mean())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the highway folder")
    parser.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS, help="official YOLOv5 .pt (imported)")
    parser.add_argument("--conf", type=float, default=0.25)
    parser.add_argument("--img-size", type=int, default=640)
    parser.add_argument("--min-area", type=int, default=200, help="ignore GT components smaller than this (px)")
    parser.add_argument("--motion-frac", type=float, default=0.3, help="box share of 255 pixels for on_motion")
    parser.add_argument("--step", type=int, default=1, help="score every Nth frame of the temporal ROI")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", action="store_true", help="print one JSON line with the figures at the end")
    args = parser.parse_args(argv)

    torch.set_num_threads(args.threads)
    first, last = (int(v) for v in (args.data / "temporalROI.txt").read_text().split()[:2])
    roi_image = cv2.imread(str(args.data / "ROI.bmp"), cv2.IMREAD_GRAYSCALE)
    if roi_image is None:
        raise SystemExit(f"{args.data / 'ROI.bmp'}: cannot read")
    roi = roi_image > 0

    with tempfile.TemporaryDirectory() as tmp:
        imported = Path(tmp) / "y5n.pt"
        convert_weights(args.weights, imported)
        detector = load_detector(imported, DetectorConfig(conf_threshold=args.conf, img_size=args.img_size))

    frames = list(range(first, last + 1, args.step))
    n_gt = n_ignored_gt = n_det_total = 0
    found = {t: 0 for t in IOU_THRESHOLDS}
    det_matched = {t: 0 for t in IOU_THRESHOLDS}
    det_scored = {t: 0 for t in IOU_THRESHOLDS}
    gt_ious: list[float] = []
    n_on_motion = 0
    started = time.perf_counter()
    for frame in frames:
        image = cv2.imread(str(args.data / "input" / f"in{frame:06d}.jpg"))
        mask = cv2.imread(str(args.data / "groundtruth" / f"gt{frame:06d}.png"), cv2.IMREAD_GRAYSCALE)
        if image is None or mask is None:
            raise SystemExit(f"frame {frame}: missing input or groundtruth")
        kept, ignored = gt_boxes(mask, roi, args.min_area)
        dets = np.asarray(detector.detect([image])[0].xyxy, dtype=np.float64).reshape(-1, 4)
        n_gt += len(kept)
        n_ignored_gt += len(ignored)
        n_det_total += len(dets)
        iou = iou_matrix(kept, dets)
        if iou.size:
            gt_ious.extend(iou.max(axis=1).tolist())
        else:
            gt_ious.extend([0.0] * len(kept))
        iou_ignored = iou_matrix(dets, ignored)
        matched_03 = {c for _, c in greedy_match(iou, 0.3)}
        for j in range(len(dets)):
            x1, y1 = int(max(0, dets[j, 0])), int(max(0, dets[j, 1]))
            x2, y2 = int(min(mask.shape[1], np.ceil(dets[j, 2]))), int(min(mask.shape[0], np.ceil(dets[j, 3])))
            share = float((mask[y1:y2, x1:x2] == 255).mean()) if x2 > x1 and y2 > y1 else 0.0
            n_on_motion += j in matched_03 or share >= args.motion_frac
        for t in IOU_THRESHOLDS:
            pairs = greedy_match(iou, t)
            found[t] += len(pairs)
            det_matched[t] += len(pairs)
            matched_dets = {c for _, c in pairs}
            for j in range(len(dets)):
                if j in matched_dets:
                    det_scored[t] += 1
                    continue
                near_ignored = iou_ignored.shape[1] > 0 and iou_ignored[j].max() >= t
                if near_ignored or outside_roi_fraction(dets[j], roi) > 0.5:
                    continue
                det_scored[t] += 1
    elapsed = time.perf_counter() - started

    result = {
        "frames": len(frames),
        "frame_range": [first, last],
        "step": args.step,
        "conf": args.conf,
        "img_size": args.img_size,
        "min_area": args.min_area,
        "gt_boxes": n_gt,
        "ignored_small_gt": n_ignored_gt,
        "detections": n_det_total,
        "on_motion": n_on_motion / n_det_total if n_det_total else None,
        "median_best_iou_per_gt": float(np.median(gt_ious)) if gt_ious else None,
        "seconds": round(elapsed, 1),
        "by_iou": {
            str(t): {
                "recall": found[t] / n_gt if n_gt else None,
                "gt_found": found[t],
                "precision_ish": det_matched[t] / det_scored[t] if det_scored[t] else None,
                "dets_matched": det_matched[t],
                "dets_scored": det_scored[t],
            }
            for t in IOU_THRESHOLDS
        },
    }

    print(
        f"CDnet highway frames {first}-{last} step {args.step} ({len(frames)} frames), conf {args.conf}, "
        f"img {args.img_size}, min-area {args.min_area}: {n_gt} GT boxes ({n_ignored_gt} small ignored), "
        f"{n_det_total} detections, {elapsed:.1f} s"
    )
    print(f"{'IoU':>5} {'recall':>8} {'found/GT':>12} {'prec-ish':>9} {'matched/scored':>15}")
    for t in IOU_THRESHOLDS:
        r = result["by_iou"][str(t)]
        rec = f"{r['recall']:.3f}" if r["recall"] is not None else "-"
        prec = f"{r['precision_ish']:.3f}" if r["precision_ish"] is not None else "-"
        print(f"{t:>5} {rec:>8} {f'{found[t]}/{n_gt}':>12} {prec:>9} {f'{det_matched[t]}/{det_scored[t]}':>15}")
    on_motion = result["on_motion"]
    print(
        f"detections matched or >= {args.motion_frac:.0%} moving pixels (on_motion): "
        f"{n_on_motion}/{n_det_total} = {on_motion:.3f}"
        if on_motion is not None
        else "on_motion: -"
    )
    print(f"median best IoU per GT box: {result['median_best_iou_per_gt']}")
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
