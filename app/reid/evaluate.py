"""ReID retrieval quality on a query/gallery split: rank-1 / rank-5 accuracy and mean average precision.

For each query the gallery is ranked by cosine distance. Gallery crops of the query's own identity taken in
the same source within ``min_frame_gap`` frames of it are junk (neither match nor miss): with the default 1
that drops the query's own crop (same track, same frame) if the gallery holds it, and, for still images
(frame -1), every same-camera crop of the identity, as in the VeRi and Market-1501 protocols. A larger gap
keeps the near-duplicate neighbours of a video track out. Queries left without any true match are skipped.

Example::

    query, gallery = query_gallery_split(held_out)
    evaluate_reid(embedder, query, gallery, min_frame_gap=10)   # {"rank1": 0.93, "rank5": ..., "mAP": ..., ...}
"""

from __future__ import annotations

import numpy as np

from app.reid.dataset import CropSet
from app.track.embedder import Embedder, check_features


def embed_crop_set(embedder: Embedder, crops: CropSet, chunk: int = 256) -> np.ndarray:
    """(N, dim) features of a CropSet through any Embedder: crops are stacked into one tall image per chunk
    and embedded with one box per crop, so the embedder sees them exactly as it sees detections."""
    h, w = crops.input_hw
    out = []
    for start in range(0, len(crops), chunk):
        part = crops.crops[start : start + chunk]
        n = len(part)
        mosaic = part.reshape(n * h, w, 3)
        top = np.arange(n, dtype=np.float32)[:, None] * h
        boxes = np.concatenate([np.zeros_like(top), top, np.full_like(top, w), top + h], axis=1)
        out.append(check_features(embedder.embed(mosaic, boxes), n, embedder.dim))
    return np.concatenate(out) if out else np.zeros((0, embedder.dim), np.float32)


def retrieval_metrics(
    query_features: np.ndarray,
    query: CropSet,
    gallery_features: np.ndarray,
    gallery: CropSet,
    min_frame_gap: int = 1,
) -> dict[str, float]:
    """rank1, rank5, mAP (fractions in [0, 1]) and queries (how many counted) from features.

    query_features: (Q, D) and gallery_features: (G, D) unit rows, in the order of ``query`` and ``gallery``.
    """
    dist = 1.0 - query_features @ gallery_features.T  # (Q, G) cosine distance
    same_id = query.identity[:, None] == gallery.identity[None, :]
    junk = (
        same_id
        & (query.source[:, None] == gallery.source[None, :])
        & (np.abs(query.frame[:, None] - gallery.frame[None, :]) < min_frame_gap)
    )
    dist = np.where(junk, np.inf, dist)
    order = np.argsort(dist, axis=1, kind="stable")
    match = np.take_along_axis(same_id & ~junk, order, axis=1)  # (Q, G) in rank order; junk sorts last (inf)
    has_match = match.any(axis=1)
    if not has_match.any():
        return {"rank1": 0.0, "rank5": 0.0, "mAP": 0.0, "queries": 0}
    match = match[has_match]
    hits = np.cumsum(match, axis=1)  # (Q', G) matches up to each rank
    ranks = np.arange(1, match.shape[1] + 1)
    average_precision = (match * hits / ranks).sum(axis=1) / match.sum(axis=1)
    first_hit = match.argmax(axis=1)
    return {
        "rank1": float((first_hit == 0).mean()),
        "rank5": float((first_hit < 5).mean()),
        "mAP": float(average_precision.mean()),
        "queries": int(has_match.sum()),
    }


def evaluate_reid(embedder: Embedder, query: CropSet, gallery: CropSet, min_frame_gap: int = 1) -> dict[str, float]:
    """rank1, rank5, mAP and queries of ``embedder`` on a query/gallery split (see the module docstring)."""
    return retrieval_metrics(
        embed_crop_set(embedder, query), query, embed_crop_set(embedder, gallery), gallery, min_frame_gap
    )
