"""The tracker ablation (paper Table 8 shape) and the sweeps behind the appearance defaults.

    python tests/benchmarks/ablation.py                        # 60 s synthetic clip, seed 2026 (held out)
    python tests/benchmarks/ablation.py --seeds 11 12 13       # the clips the appearance defaults were tuned on
    python tests/benchmarks/ablation.py --seeds 11 12 13 --sweep   # gate, cosine gate, z, budget, skipping
    python tests/benchmarks/ablation.py --mot VIDEO GT --json

The table is :func:`app.evaluate.ablation.run_ablation`: {xyah, xywh} x {none, cnn, resnet36} with the demo
embedders, detections = ground truth with 10 % dropped and 2 px jitter. ``--sweep`` runs the demo ResNet36 on
xywh with one parameter changed at a time from the defaults, and motion only with wider gates, all in lockstep
over one decoding of each clip (each detection embedded once), and prints the IDSW per clip and the mean
MOTA / IDF1 / HOTA, plus the crops each run asks for (crop skipping).

Findings (``--seeds 11 12 13 --sweep``, xywh, demo ResNet36; three 60 s clips, 12,086 detections):

- With the appearance path gated like motion only (chi-square 0.95), appearance cut the id switches only from
  43 to 33 (IDF1 85.1 -> 85.2). Nearly every remaining switch was a vehicle re-found after a gap of 2-13 frames
  (occlusion, or a stop at the bus stop while hidden) whose crop was close to its track's gallery (cosine
  0.01-0.1, gate 0.2) while the constant-velocity prediction had run on: squared Mahalanobis distance 1.3-4.5x
  the gate. Eq. 15 needs both gates, so appearance was never asked; the track was lost and a new one born.
- Gating the motion term of the fused cost wider when an embedder is used (``reid_gating_chi2_quantile``):
  0.99 -> 25 switches, 0.999 -> 14, 0.9999 -> 7 (IDF1 89.3, MOTA 81.8 vs 81.3 motion only), 0.999999 -> 5.
  0.9999 is the default. Motion only would gain as much here from a wider gate (0.9999: 5 switches), but on
  KITTI it loses (IDF1 74.9 -> 71.9 xywh, 76.1 -> 71.6 xyah: coasting tracks take other cars' detections),
  so the motion-only gate stays 0.95 and only the appearance path, where the cosine gate guards, is wider.
- z (0.2, 0.5, 0.8) changes nothing: no track ever has two feasible detections that the weights would order
  differently in these scenes. nn_budget 10-300 changes at most one switch. max_cosine_distance 0.3 / 0.4 gives
  7 / 4 switches against 7 at 0.2; DeepSORT's 0.2 is kept.
- Crop skipping (:mod:`app.track.crop_skipping`) at IoU 0.6, refresh 5 frames embeds 44 % of the detections
  for IDF1 -0.6 points (12 switches instead of 7); at IoU 0.8, 63 % for -0.3 points. It is off by default.
- Held out (``python tests/benchmarks/ablation.py``, seed 2026): IDSW none -> cnn / resnet36: xywh 9 -> 2 / 2,
  xyah 35 -> 13 / 13.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.config import TrackerConfig  # noqa: E402
from app.evaluate.ablation import (  # noqa: E402
    ABLATION_SEED,
    AblationResult,
    ablate_sequence,
    format_ablation,
    load_demo_embedders,
    mot_sequence,
    synthetic_sequence,
    track_in_lockstep,
)


def sweep_runs() -> dict[str, tuple[TrackerConfig, str]]:
    """label -> (config, appearance): one change at a time from the defaults, on xywh."""
    base = TrackerConfig()
    runs: dict[str, tuple[TrackerConfig, str]] = {"none (motion gate 0.95)": (base, "none")}
    for q in (0.999, 0.9999):
        runs[f"none, motion gate {q}"] = (base.with_keys(gating_chi2_quantile=q), "none")
    for q in (0.95, 0.99, 0.999, 0.9999, 0.999999):
        runs[f"resnet36, appearance gate {q}"] = (base.with_keys(reid_gating_chi2_quantile=q), "resnet36")
    for name, values in (("max_cosine_distance", (0.1, 0.3, 0.4)), ("appearance_weight_z", (0.2, 0.8)),
                         ("nn_budget", (10, 30, 300))):  # fmt: skip
        for v in values:
            runs[f"resnet36, {name} {v}"] = (base.with_keys(**{name: v}), "resnet36")
    for iou, refresh in ((0.5, 5), (0.6, 5), (0.6, 10), (0.7, 5), (0.8, 5)):
        config = base.with_keys(reid_skip_iou=iou, reid_refresh_frames=refresh)
        runs[f"resnet36, skip iou {iou} refresh {refresh}"] = (config, "resnet36")
    runs["cnn"] = (base, "cnn")
    return runs


def sweep(sequences, embedders, progress: bool) -> list[dict]:
    runs = sweep_runs()
    per_sequence, crops = [], {}
    for sequence in sequences:
        scores, asked, _ = track_in_lockstep(sequence, runs, embedders, progress)
        per_sequence.append(scores)
        for label, n in asked.items():
            crops[label] = crops.get(label, 0) + n
    rows = []
    for label in runs:
        row = {"run": label, "IDSW": [s[label]["IDSW"] for s in per_sequence]}
        row |= {k: round(float(np.mean([s[label][k] for s in per_sequence])), 4) for k in ("MOTA", "IDF1", "HOTA")}
        row["crops"] = crops.get(label, 0)
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--seeds", type=int, nargs="+", default=[ABLATION_SEED])
    parser.add_argument("--mot", nargs=2, action="append", default=[], metavar=("VIDEO", "GT"), type=Path)
    parser.add_argument("--sweep", action="store_true")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    embedders = load_demo_embedders()
    with tempfile.TemporaryDirectory() as tmp:
        sequences = [synthetic_sequence(Path(tmp), args.duration, seed) for seed in args.seeds]
        sequences += [mot_sequence(video, gt, Path(tmp)) for video, gt in args.mot]
        if args.sweep:
            rows = sweep(sequences, embedders, not args.quiet)
            if args.json:
                print(json.dumps(rows, indent=1))
            else:
                for r in rows:
                    print(f"{r['run']:<44} IDSW {r['IDSW']} sum {sum(r['IDSW']):>3}  MOTA {r['MOTA']:.4f}  "
                          f"IDF1 {r['IDF1']:.4f}  HOTA {r['HOTA']:.4f}  crops {r['crops']}")  # fmt: skip
            return
        result = AblationResult()
        for sequence in sequences:
            rows, costs = ablate_sequence(sequence, embedders, TrackerConfig(), progress=not args.quiet)
            result.rows.extend(rows)
            result.costs.extend(costs)
    print(json.dumps(result.to_dict(), indent=1) if args.json else format_ablation(result))


if __name__ == "__main__":
    main()
