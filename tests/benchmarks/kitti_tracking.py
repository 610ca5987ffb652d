"""KITTI tracking benchmark of the motion-only tracker on PointRCNN car detections (no images, so no ReID).

Runs :class:`app.track.Tracker` over the 10 training sequences in ``../shared/data/kitti-tracking``, scores the
tracks against the label_02 cars with :mod:`app.evaluate.mot` (Van and DontCare as distractors; a simplified,
MOT-style protocol, see :mod:`app.evaluate.kitti`), and prints per-sequence and combined MOTA, IDF1, HOTA, IDSW
and the tracker's frames per second, for each Kalman state.

    python tests/benchmarks/kitti_tracking.py                      # both KF states, chosen threshold
    python tests/benchmarks/kitti_tracking.py --kf xyah --json
    python tests/benchmarks/kitti_tracking.py --sweep              # combined scores over score thresholds
    python tests/benchmarks/kitti_tracking.py --n-init 3 --max-age 30

The PointRCNN score is a logit (about -1 to 16). ``--min-score`` is on that logit; the tracker gets the
logistic probability (``read_pointrcnn_detections``) and ``min_conf = sigmoid(min_score)``. The default, 1.0
(probability 0.73), came out of ``--sweep`` over -1, 0, 1, 2, 3, 4, 6: it gave the best combined MOTA, IDF1 and
HOTA for both KF states, with the paper's defaults and with ``--max-age 3`` alike (2.0 is within a point).

KITTI runs at 10 fps with a moving camera, and TrackerConfig keeps the paper's defaults (n_init 6, max IoU
distance 0.5; max_age 30), so tune only through these options. Measured (combined, xywh, min-score 1):
n_init 6 beats 3 at every max_age (it suppresses PointRCNN false positives; MOTA 69.3 vs 67.0 at max_age 30,
72.8 vs 71.3 at 3); what costs on KITTI is max_age 30: three seconds of coasting with a growing covariance
lets lost tracks take other cars' detections (IDSW 489 at 30, 77 at 3).

Combined at the defaults: xywh MOTA 69.3, IDF1 74.9, HOTA 62.4; xyah 69.8, 76.1, 63.7. Before the newborn
fix (wide birth velocity prior plus the tentative tracks' Mahalanobis stage, see :class:`app.track.association.Cascade`)
they were 67.6 / 74.3 / 61.7 and 67.9 / 75.4 / 62.7; sequence 0000 lost (MOTA 70.4 -> 60.1, xywh: a wider
newborn gate lets a few PointRCNN false positives chain into a confirmed track), 0004 gained (42.1 -> 60.8).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from app.config import AssociationConfig, LifecycleConfig, TrackerConfig  # noqa: E402
from app.evaluate.kitti import read_kitti_labels, read_pointrcnn_detections  # noqa: E402
from app.evaluate.mot import MotCounts, score_sequence  # noqa: E402
from app.track.mot_tracking import detections_per_frame, points_to_rows, run_tracker  # noqa: E402

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "kitti-tracking"
SEQUENCES = ("0000", "0002", "0003", "0004", "0005", "0007", "0009", "0011", "0017", "0020")
KITTI_FPS = 10.0
DEFAULT_MIN_SCORE = 1.0
SWEEP_SCORES = (-1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 6.0)
COLUMNS = ("MOTA", "IDF1", "HOTA", "IDSW", "FPS")


def sigmoid(x: float) -> float:
    return float(1.0 / (1.0 + np.exp(-x)))


def run_sequence(name: str, config: TrackerConfig, data: Path) -> tuple[MotCounts, int, float]:
    """(metric counts, frames, tracker seconds) of one sequence."""
    gt, distractors = read_kitti_labels(data / "label_02" / f"{name}.txt")
    dets = read_pointrcnn_detections(data / "det_pointrcnn_car" / f"{name}.txt")  # score: sigmoid of the logit
    n_frames = int(max(gt.frame.max(initial=0), dets.frame.max(initial=0)))
    points, _, seconds = run_tracker(config, detections_per_frame(dets, n_frames), KITTI_FPS)
    return score_sequence(gt, points_to_rows(points), distractors=distractors), n_frames, seconds


def run_benchmark(config: TrackerConfig, data: Path) -> dict[str, dict[str, float]]:
    """Per-sequence and ``COMBINED`` rows of :data:`COLUMNS` (scores in [0, 1], FPS in frames/s)."""
    rows: dict[str, dict[str, float]] = {}
    counts, total_frames, total_seconds = [], 0, 0.0
    for name in SEQUENCES:
        seq_counts, n_frames, seconds = run_sequence(name, config, data)
        counts.append(seq_counts)
        total_frames, total_seconds = total_frames + n_frames, total_seconds + seconds
        rows[name] = _row(seq_counts.summary(), n_frames / seconds)
    rows["COMBINED"] = _row(MotCounts.combine(counts).summary(), total_frames / total_seconds)
    return rows


def _row(summary: dict, fps: float) -> dict[str, float]:
    return {"MOTA": summary["MOTA"], "IDF1": summary["IDF1"], "HOTA": summary["HOTA"], "IDSW": summary["IDSW"],
            "FPS": fps}  # fmt: skip


def format_rows(title: str, rows: dict[str, dict[str, float]]) -> str:
    lines = [title, f"{'sequence':<10}" + "".join(f"{c:>9}" for c in COLUMNS)]
    for name, row in rows.items():
        cells = [f"{100 * row[c]:9.1f}" for c in ("MOTA", "IDF1", "HOTA")]
        cells += [f"{int(row['IDSW']):9d}", f"{row['FPS']:9.0f}"]
        lines.append(f"{name:<10}" + "".join(cells))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kf", choices=("xywh", "xyah", "both"), default="both")
    parser.add_argument("--min-score", type=float, default=DEFAULT_MIN_SCORE, help="PointRCNN logit threshold")
    parser.add_argument("--n-init", type=int, default=LifecycleConfig.n_init)
    parser.add_argument("--max-age", type=int, default=LifecycleConfig.max_age)
    parser.add_argument("--max-iou-distance", type=float, default=AssociationConfig.max_iou_distance)
    parser.add_argument("--sweep", action="store_true", help="combined scores over score thresholds instead")
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.add_argument("--data", type=Path, default=DATA)
    args = parser.parse_args(argv)
    if not (args.data / "label_02").is_dir():
        print(f"no KITTI tracking data at {args.data}", file=sys.stderr)
        return 2

    states = ("xywh", "xyah") if args.kf == "both" else (args.kf,)
    base = TrackerConfig().with_keys(n_init=args.n_init, max_age=args.max_age, max_iou_distance=args.max_iou_distance)
    results: dict[str, dict] = {}
    for kf in states:
        if args.sweep:
            results[kf] = {
                str(s): run_benchmark(base.with_keys(kf=kf, min_conf=sigmoid(s)), args.data)["COMBINED"]
                for s in SWEEP_SCORES
            }
        else:
            results[kf] = run_benchmark(base.with_keys(kf=kf, min_conf=sigmoid(args.min_score)), args.data)

    settings = {"min_score": args.min_score, "min_conf": sigmoid(args.min_score), "n_init": args.n_init,
                "max_age": args.max_age, "max_iou_distance": args.max_iou_distance}  # fmt: skip
    if args.json:
        print(json.dumps({"settings": settings, "sweep": args.sweep, "results": results}, indent=2))
        return 0
    print(f"KITTI tracking, PointRCNN cars, motion only: {settings}")
    for kf, rows in results.items():
        title = f"\nkf={kf}" + (" (COMBINED per min-score logit)" if args.sweep else "")
        print(format_rows(title, rows))
    print("(MOTA IDF1 HOTA in %; FPS = tracker frames per second, detections already in memory)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
