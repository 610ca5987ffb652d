"""Cost of the ReID embedders per frame and per crop, and of the crop-cutting alternatives.

Times ``embed(frame, boxes)`` (cut + resize + normalise + one forward + L2) on a 1280 x 720 frame for 1, 8 and
32 boxes, for the Table 3 ResNet36 (width 32, 512-d), the Table 2 DeepSORT CNN (128-d), the demo ResNet36
(width 8) when ``app/reid/weights/demo_resnet36.pt`` exists, and the OSNet x0.25 ONNX model from ../shared
(fixed batch 1, so one ONNX Runtime call per crop). Random weights time the same as trained ones.

    python tests/benchmarks/reid_cost.py                  # one thread (the CPU runner's budget)
    python tests/benchmarks/reid_cost.py --threads 4 --repeats 10 --json

Then times cutting 64 x 128 crops from a 1920 x 1080 frame: the per-box ``cv2.resize`` loop that
:func:`app.reid.crops.cut_crops` uses, against the vectorised bilinear samplers it was measured against.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.reid.crops import cut_crops  # noqa: E402
from app.reid.deepsort_cnn import DeepSortCNN  # noqa: E402
from app.reid.embedder import OnnxEmbedder, TorchEmbedder, load_embedder  # noqa: E402
from app.reid.resnet36 import ResNet36  # noqa: E402

OSNET = ROOT.parent / "shared/data/weights/osnet-x0_25-msmt17/osnet_x0_25_msmt17.onnx"
DEMO = ROOT / "app/reid/weights/demo_resnet36.pt"
BATCHES = (1, 8, 32)


def random_boxes(rng: np.random.Generator, n: int, width: int, height: int) -> np.ndarray:
    """(n, 4) vehicle-like boxes: 40-400 px wide, 0.4-0.8 as high, inside the frame."""
    w = rng.uniform(40, 400, n)
    h = w * rng.uniform(0.4, 0.8, n)
    x1 = rng.uniform(0, width - w)
    y1 = rng.uniform(0, height - h)
    return np.stack([x1, y1, x1 + w, y1 + h], axis=1).astype(np.float32)


def best_ms(fn, repeats: int) -> float:
    """Best of ``repeats`` timings, in ms, after one warm-up call (the minimum is the least noisy on a shared CPU)."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * min(times)


def gather_numpy(image: np.ndarray, xyxy: np.ndarray, out_hw: tuple[int, int]) -> np.ndarray:
    """Vectorised bilinear sampler (all boxes at once, four fancy-index gathers): (N, h, w, 3) float32."""
    h, w = out_hw
    height, width = image.shape[:2]
    flat = image.reshape(-1, 3)
    x1, y1, x2, y2 = xyxy.T
    gx = x1[:, None] + (np.arange(w) + 0.5)[None] * ((x2 - x1) / w)[:, None] - 0.5
    gy = y1[:, None] + (np.arange(h) + 0.5)[None] * ((y2 - y1) / h)[:, None] - 0.5
    gx = np.clip(np.clip(gx, x1[:, None], (x2 - 1)[:, None]), 0, width - 1)
    gy = np.clip(np.clip(gy, y1[:, None], (y2 - 1)[:, None]), 0, height - 1)
    x0, y0 = np.floor(gx), np.floor(gy)
    fx = (gx - x0).astype(np.float32)[:, None, :, None]
    fy = (gy - y0).astype(np.float32)[:, :, None, None]
    x0, y0 = x0.astype(np.intp), y0.astype(np.intp)
    r0, r1 = (y0 * width)[:, :, None], (np.minimum(y0 + 1, height - 1) * width)[:, :, None]
    c0, c1 = x0[:, None, :], np.minimum(x0 + 1, width - 1)[:, None, :]
    p00, p01 = flat[r0 + c0].astype(np.float32), flat[r0 + c1].astype(np.float32)
    p10, p11 = flat[r1 + c0].astype(np.float32), flat[r1 + c1].astype(np.float32)
    top, bottom = p00 + (p01 - p00) * fx, p10 + (p11 - p10) * fx
    return top + (bottom - top) * fy


def grid_sample_frame(image: np.ndarray, xyxy: np.ndarray, out_hw: tuple[int, int]) -> torch.Tensor:
    """``F.grid_sample`` of all boxes from the full frame tensor in one call: (1, 3, N * h, w) float32."""
    h, w = out_hw
    height, width = image.shape[:2]
    frame = torch.from_numpy(image).permute(2, 0, 1)[None].float()
    x1, y1, x2, y2 = torch.from_numpy(xyxy).unbind(1)
    gx = x1[:, None] + (torch.arange(w) + 0.5)[None] * ((x2 - x1) / w)[:, None]
    gy = y1[:, None] + (torch.arange(h) + 0.5)[None] * ((y2 - y1) / h)[:, None]
    n = len(xyxy)
    grid = torch.stack(
        [(gx / width * 2 - 1)[:, None, :].expand(n, h, w), (gy / height * 2 - 1)[:, :, None].expand(n, h, w)], -1
    )
    grid = grid.reshape(1, n * h, w, 2)
    return F.grid_sample(frame, grid, mode="bilinear", padding_mode="border", align_corners=False)


def embedders() -> dict[str, object]:
    torch.manual_seed(0)
    found: dict[str, object] = {
        "resnet36 (Table 3, 512-d)": TorchEmbedder(ResNet36()),
        "cnn (Table 2, 128-d)": TorchEmbedder(DeepSortCNN()),
    }
    if DEMO.is_file():
        found["demo resnet36 width 8"] = load_embedder("resnet36", DEMO)
    if OSNET.is_file():
        found["osnet x0.25 onnx (256x128)"] = OnnxEmbedder(OSNET)
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="torch and ONNX Runtime threads")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)

    frame = rng.integers(0, 256, (720, 1280, 3), dtype=np.uint8)
    rows = []
    for name, embedder in embedders().items():
        if isinstance(embedder, OnnxEmbedder) and args.threads:
            embedder = OnnxEmbedder(embedder.path, threads=args.threads)
        row = {"embedder": name, "dim": embedder.dim}
        for n in BATCHES:
            boxes = random_boxes(rng, n, 1280, 720)
            ms = best_ms(lambda: embedder.embed(frame, boxes), args.repeats)
            row[f"frame_ms_{n}"] = round(ms, 2)
            row[f"crop_ms_{n}"] = round(ms / n, 2)
        rows.append(row)

    big = rng.integers(0, 256, (1080, 1920, 3), dtype=np.uint8)
    cutting = []
    for name, fn in [("cv2.resize loop (used)", cut_crops), ("numpy bilinear gather", gather_numpy),
                     ("torch grid_sample", grid_sample_frame)]:  # fmt: skip
        row = {"crop cutter": name}
        for n in BATCHES:
            boxes = random_boxes(rng, n, 1920, 1080)
            row[f"ms_{n}"] = round(best_ms(lambda: fn(big, boxes, (64, 128)), args.repeats), 3)
        cutting.append(row)

    if args.json:
        print(json.dumps({"threads": args.threads, "embedders": rows, "crop_cutting": cutting}, indent=1))
        return
    print(f"embed(frame, boxes) on a 1280x720 frame, {args.threads} thread(s), best of {args.repeats}")
    header = f"{'embedder':30} {'dim':>4} " + " ".join(f"{f'{n} box ms/frame':>16} {'ms/crop':>8}" for n in BATCHES)
    print(header)
    for r in rows:
        cells = " ".join(f"{r[f'frame_ms_{n}']:>16.2f} {r[f'crop_ms_{n}']:>8.2f}" for n in BATCHES)
        print(f"{r['embedder']:30} {r['dim']:>4} {cells}")
    print("\ncutting 64x128 crops from a 1920x1080 frame (ms per frame)")
    print(f"{'crop cutter':30} " + " ".join(f"{f'{n} boxes':>10}" for n in BATCHES))
    for r in cutting:
        print(f"{r['crop cutter']:30} " + " ".join(f"{r[f'ms_{n}']:>10.3f}" for n in BATCHES))


if __name__ == "__main__":
    main()
