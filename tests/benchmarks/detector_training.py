"""Detector training on synthetic clips: time to train the demo model's recipe and the AP50 it reaches.

    python tests/benchmarks/detector_training.py                 # the demo recipe (app.train.make_demo_model)
    python tests/benchmarks/detector_training.py --epochs 5      # a shorter schedule, same data
    python tests/benchmarks/detector_training.py --json out.json

Runs :func:`app.train.make_demo_model.make_demo_model` into a temporary folder (the committed demo weights are
not touched) and prints wall time, process CPU time and the held-out AP50 / AP50:95 per class. On a shared
machine, CPU time includes the spinning of OpenMP threads that wait for a descheduled sibling, so it overstates
the work; wall time overstates it too. Compare runs on the same, otherwise idle, machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

from app.train.make_demo_model import DemoRecipe, make_demo_model  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=DemoRecipe.epochs)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    recipe = DemoRecipe(epochs=args.epochs)  # the defaults are the recipe of app/detect/weights/README.md
    with tempfile.TemporaryDirectory() as tmp:
        report = make_demo_model(Path(tmp) / "model.pt", Path(tmp), recipe, progress=False)
    test = report["test"]
    print(
        f"trained {report['architecture']} at {report['img_size']} px: dataset {report['dataset_s']} s, "
        f"training {report['train_s']} s wall, {report['cpu_s']} s CPU ({report['threads']} threads)"
    )
    print(
        f"held-out AP50 {test['mean']['ap50']:.3f}  AP50:95 {test['mean']['ap50_95']:.3f}  "
        f"P {test['mean']['precision']:.3f}  R {test['mean']['recall']:.3f}  ({test['n_images']} images)"
    )
    for name, c in test["classes"].items():
        print(f"  {name:6s} AP50 {c['ap50']:.3f}  AP50:95 {c['ap50_95']:.3f}  n_gt {c['n_gt']}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1) + "\n")


if __name__ == "__main__":
    main()
