"""Train a ReID net on crops grouped by identity: cosine-softmax cross-entropy + batch-hard triplet loss.

Batches are PK-sampled (P identities x K crops, :func:`~app.reid.dataset.pk_batches`), lightly augmented
(horizontal flip, a few pixels of shift, brightness/contrast jitter), and the net is optimised with Adam under a
cosine learning-rate decay. After every epoch the embedder checkpoint is written to ``out`` (atomically, so an
interrupted run leaves the last finished epoch), with the epoch's losses and, given a validation split, its
rank-1 / mAP in the metadata.

Example::

    result = train_reid(train_set, ReidTrainConfig(arch="resnet36", epochs=10), Path("reid.pt"),
                        validation=query_gallery_split(held_out))
    result.history[-1]    # {"epoch": 10, "ce": ..., "triplet": ..., "rank1": ..., "mAP": ...}
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from app.config import ReidTrainConfig
from app.reid.checkpoint import ARCHITECTURES, checkpoint_from_model, save_checkpoint
from app.reid.crops import IMAGENET_MEAN, IMAGENET_STD, crops_to_tensor
from app.reid.dataset import CropSet, pk_batches
from app.reid.embedder import TorchEmbedder
from app.reid.evaluate import evaluate_reid
from app.reid.losses import batch_hard_triplet_loss
from app.reid.network import CosineClassifier, ReidNet


@dataclass
class TrainResult:
    """checkpoint: the file written after the last epoch. history: one dict per epoch (epoch, ce, triplet,
    seconds, and rank1 / mAP with a validation split)."""

    checkpoint: Path
    history: list[dict[str, float]] = field(default_factory=list)


def augment(batch: torch.Tensor, generator: torch.Generator, max_shift: int = 4) -> torch.Tensor:
    """(B, 3, h, w) normalised crops -> same shape: random horizontal flip, shift by up to ``max_shift`` px
    (edge-replicated), brightness and contrast scaled by up to 15 %."""
    b, _, h, w = batch.shape
    flip = torch.rand(b, generator=generator) < 0.5
    batch = torch.where(flip[:, None, None, None], batch.flip(-1), batch)
    padded = F.pad(batch, (max_shift,) * 4, mode="replicate")
    dx, dy = (torch.randint(0, 2 * max_shift + 1, (2, b), generator=generator)).unbind(0)
    rows = (dy[:, None] + torch.arange(h)[None])[:, None, :, None].expand(b, 3, h, w + 2 * max_shift)
    shifted = padded.gather(2, rows)
    cols = (dx[:, None] + torch.arange(w)[None])[:, None, None, :].expand(b, 3, h, w)
    shifted = shifted.gather(3, cols)
    contrast = 1.0 + (torch.rand(b, 1, 1, 1, generator=generator) - 0.5) * 0.3
    brightness = (torch.rand(b, 1, 1, 1, generator=generator) - 0.5) * 0.3
    mean = shifted.mean(dim=(1, 2, 3), keepdim=True)
    return (shifted - mean) * contrast + mean + brightness


def train_reid(
    train: CropSet,
    config: ReidTrainConfig,
    out: Path,
    validation: tuple[CropSet, CropSet] | None = None,
    **metadata: str | int | float,
) -> TrainResult:
    """Train a fresh ``config.arch`` net on ``train`` and write its checkpoint to ``out`` after every epoch.

    train: crops at the net's input size (e.g. 64 x 128), at least two identities. validation: (query,
    gallery) of held-out identities, evaluated after each epoch. metadata: extra checkpoint metadata (where the
    data came from). Returns the checkpoint path and the per-epoch history.
    """
    if config.arch not in ARCHITECTURES:
        raise ValueError(f"unknown arch {config.arch!r} (known: {', '.join(ARCHITECTURES)})")
    identities, labels = np.unique(train.identity, return_inverse=True)
    if len(identities) < 2:
        raise ValueError(f"training needs at least 2 identities, got {len(identities)}")
    if config.threads:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    device = torch.device(config.device)

    kwargs = {"width": config.width} | ({"dim": config.dim} if config.dim else {})
    model: ReidNet = ARCHITECTURES[config.arch](**kwargs).to(device)
    classifier = CosineClassifier(model.dim, len(identities)).to(device)
    params = list(model.parameters()) + list(classifier.parameters())
    optimizer = torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)
    per_epoch = config.batches_per_epoch or max(1, len(train) // (min(config.p, len(identities)) * config.k))
    total_steps = per_epoch * config.epochs
    scheduler = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda step: 0.5 * (1.0 + math.cos(math.pi * min(step, total_steps) / total_steps))
    )
    crops_t = torch.from_numpy(train.crops)
    labels_t = torch.from_numpy(labels.astype(np.int64))
    out = Path(out)
    result = TrainResult(out)
    for epoch in range(1, config.epochs + 1):
        model.train()
        classifier.train()
        started = time.perf_counter()
        sums = np.zeros(2)
        batches = pk_batches(labels, config.p, config.k, rng, per_epoch)
        bar = tqdm(batches, total=per_epoch, desc=f"epoch {epoch}/{config.epochs}", disable=not config.progress,
                   leave=False)  # fmt: skip
        for step, index in enumerate(bar, start=1):
            index_t = torch.from_numpy(index)
            x = augment(crops_to_tensor(crops_t[index_t], IMAGENET_MEAN, IMAGENET_STD), generator).to(device)
            y = labels_t[index_t].to(device)
            features = model(x)
            ce = F.cross_entropy(classifier(features), y)
            triplet = batch_hard_triplet_loss(features, y, config.margin)
            loss = config.ce_weight * ce + config.triplet_weight * triplet
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            scheduler.step()
            sums += (ce.item(), triplet.item())
            bar.set_postfix(ce=f"{sums[0] / step:.3f}", triplet=f"{sums[1] / step:.3f}")
        record: dict[str, float] = {
            "epoch": epoch,
            "ce": float(sums[0] / per_epoch),
            "triplet": float(sums[1] / per_epoch),
            "seconds": round(time.perf_counter() - started, 2),
        }
        if validation is not None:
            embedder = TorchEmbedder(model, train.input_hw, config.device, threads=None)
            scores = evaluate_reid(embedder, *validation, min_frame_gap=config.min_frame_gap)
            record |= {"rank1": scores["rank1"], "mAP": scores["mAP"]}
        result.history.append(record)
        if config.progress:
            tqdm.write(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in record.items()))
        model.eval()
        checkpoint = checkpoint_from_model(
            model, train.input_hw, **metadata, **{f"last_{k}": v for k, v in record.items()},
            train_identities=len(identities), train_crops=len(train),
        )  # fmt: skip
        save_checkpoint(checkpoint, out)
    return result
