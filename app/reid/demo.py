"""The demo embedders: width-8 ResNet36 (Table 3) and DeepSORT CNN (Table 2) nets trained on synthetic clips.

Reproduce ``app/reid/weights/demo_resnet36.pt`` and ``demo_cnn.pt`` (a few CPU minutes each, one thread)::

    .venv/bin/python -m app.reid.demo --arch resnet36 --out app/reid/weights/demo_resnet36.pt
    .venv/bin/python -m app.reid.demo --arch cnn --out app/reid/weights/demo_cnn.pt

It renders ``--clips`` 60 s clips (:func:`app.video.synthetic.render_scene`, seeds 101, 102, ...), cuts up to
``--per-id`` crops per vehicle from the ground truth (:func:`~app.reid.dataset.crops_from_mot`, visibility >= 0.6,
no border-truncated boxes), holds out a quarter of the identities, trains on the rest and reports rank-1 / mAP
on the held-out vehicles (two queries each, gallery crops within 10 frames of a query ignored) after every
epoch, and for the untrained net and, if the file is at hand, the OSNet ONNX model for comparison.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import torch

from app.config import ReidTrainConfig
from app.reid.checkpoint import ARCHITECTURES
from app.reid.dataset import CropSet, crops_from_mot, query_gallery_split, split_identities
from app.reid.embedder import OnnxEmbedder, TorchEmbedder
from app.reid.evaluate import evaluate_reid
from app.reid.train import train_reid
from app.video.scene import SceneSpec
from app.video.synthetic import render_scene

OSNET = Path(__file__).resolve().parents[3] / "shared/data/weights/osnet-x0_25-msmt17/osnet_x0_25_msmt17.onnx"
MIN_FRAME_GAP = 10
DEMO_WEIGHTS: dict[str, Path] = {
    "cnn": Path(__file__).parent / "weights" / "demo_cnn.pt",
    "resnet36": Path(__file__).parent / "weights" / "demo_resnet36.pt",
}
"""The bundled demo embedders by architecture (``tracker.reid``)."""


def synthetic_crops(work: Path, clips: int, per_id: int, seed0: int = 101, duration_s: float = 60.0) -> CropSet:
    """Crops of every vehicle of ``clips`` rendered clips, identities made distinct across clips."""
    parts = []
    for i in range(clips):
        files = render_scene(SceneSpec(duration_s=duration_s, seed=seed0 + i), work / f"clip{i}")
        parts.append(crops_from_mot(files.video, files.gt, min_visibility=0.6, max_per_id=per_id, source=i))
    return CropSet.concatenate(parts)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arch", choices=sorted(ARCHITECTURES), default="resnet36")
    parser.add_argument("--out", type=Path, default=None, help="default: the bundled file, DEMO_WEIGHTS[arch]")
    parser.add_argument("--clips", type=int, default=3)
    parser.add_argument("--per-id", type=int, default=24)
    parser.add_argument("--epochs", type=int, default=8)
    parser.add_argument("--batches-per-epoch", type=int, default=50)
    parser.add_argument("--width", type=int, default=8)
    parser.add_argument("--work", type=Path, default=None, help="folder for the rendered clips (default: temporary)")
    args = parser.parse_args(argv)
    out = args.out or DEMO_WEIGHTS[args.arch]
    torch.set_num_threads(1)

    with tempfile.TemporaryDirectory() as tmp:
        crops = synthetic_crops(args.work or Path(tmp), args.clips, args.per_id)
    train, held_out = split_identities(crops, 0.25, seed=0)
    query, gallery = query_gallery_split(held_out, queries_per_id=2, seed=0)
    print(f"{len(train)} train crops of {len(train.identities)} vehicles; held out {len(held_out.identities)} "
          f"vehicles: {len(query)} queries, {len(gallery)} gallery crops")  # fmt: skip

    torch.manual_seed(0)
    untrained = TorchEmbedder(ARCHITECTURES[args.arch](width=args.width))
    report: dict[str, object] = {"untrained": evaluate_reid(untrained, query, gallery, MIN_FRAME_GAP)}
    if OSNET.is_file():
        report["osnet_x0_25_onnx"] = evaluate_reid(OnnxEmbedder(OSNET), query, gallery, MIN_FRAME_GAP)
    config = ReidTrainConfig(
        arch=args.arch, width=args.width, epochs=args.epochs, batches_per_epoch=args.batches_per_epoch,
        p=16, k=4, lr=2e-3, min_frame_gap=MIN_FRAME_GAP,
    )  # fmt: skip
    source = f"synthetic clips seeds 101..{100 + args.clips}, 60 s, per_id {args.per_id}; held-out 25 % seed 0"
    result = train_reid(train, config, out, validation=(query, gallery), data=source)
    report["trained"] = {k: result.history[-1][k] for k in ("rank1", "mAP")}
    report["history"] = result.history
    print(json.dumps(report, indent=1))
    return report


if __name__ == "__main__":
    main()
