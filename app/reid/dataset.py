"""ReID training data: fixed-size crops grouped by identity, from any source.

Every source ends as a :class:`CropSet`: crops already cut and resized to the net's input (the same
:func:`~app.reid.crops.cut_crops` the embedders use, so training sees what tracking sees), one identity per
crop, plus where and when the crop was taken (``source``, ``frame``) so evaluation can skip trivial matches.

Sources: MOTChallenge ground truth + its video (:func:`crops_from_mot`), tracks of this project
(:func:`crops_from_track_points`, e.g. read from DuckDB), a VeRi-style folder of ``vehicleid_camera_*.jpg``
(:func:`crops_from_veri_folder`), or any list of ``(crop image, identity)`` pairs (:meth:`CropSet.from_samples`).
:meth:`CropSet.concatenate` joins them.

Example::

    train = CropSet.concatenate([crops_from_mot(v, g, source=i) for i, (v, g) in enumerate(clips)])
    for batch in pk_batches(train.identity, p=8, k=4, rng=np.random.default_rng(0)):
        ...                                    # (32,) indices: 8 identities x 4 crops
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.common.motfile import read_mot
from app.errors import InputFormatError
from app.reid.crops import cut_crops
from app.values import TrackPoints, TrackSummary
from app.video.reader import probe, read_frames

INPUT_HW: tuple[int, int] = (64, 128)
"""Default crop size (height, width): vehicles are wide (paper 5.1)."""

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")


@dataclass(frozen=True)
class CropSet:
    """Crops with identities.

    crops: (N, h, w, 3) uint8 BGR, all at one size. identity: (N,) int64 vehicle identity. source: (N,) int64
    the clip or camera a crop comes from. frame: (N,) int64 0-based frame index in its source, -1 for still
    images.
    """

    crops: np.ndarray
    identity: np.ndarray
    source: np.ndarray
    frame: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.crops)
        if self.crops.ndim != 4 or self.crops.shape[3] != 3 or self.crops.dtype != np.uint8:
            raise ValueError(f"crops must be (N, h, w, 3) uint8, got {self.crops.shape} {self.crops.dtype}")
        if any(a.shape != (n,) for a in (self.identity, self.source, self.frame)):
            raise ValueError(
                f"CropSet arrays disagree: {n} crops, identity {self.identity.shape}, "
                f"source {self.source.shape}, frame {self.frame.shape}"
            )

    def __len__(self) -> int:
        return len(self.crops)

    @property
    def input_hw(self) -> tuple[int, int]:
        return int(self.crops.shape[1]), int(self.crops.shape[2])

    @property
    def identities(self) -> np.ndarray:
        """(I,) the distinct identities, sorted."""
        return np.unique(self.identity)

    def select(self, mask_or_index: np.ndarray) -> CropSet:
        pick = mask_or_index
        return CropSet(self.crops[pick], self.identity[pick], self.source[pick], self.frame[pick])

    @classmethod
    def empty(cls, input_hw: tuple[int, int] = INPUT_HW) -> CropSet:
        z = np.zeros(0, np.int64)
        return cls(np.zeros((0, *input_hw, 3), np.uint8), z, z.copy(), z.copy())

    @classmethod
    def from_samples(
        cls, samples: Iterable[tuple[np.ndarray, int]], input_hw: tuple[int, int] = INPUT_HW, source: int = 0
    ) -> CropSet:
        """From ``(crop, identity)`` pairs, each crop an (h_i, w_i, 3) uint8 BGR image of one vehicle of any size.

        This is the seam for new sources (DuckDB tracks, other datasets): produce the pairs, get a CropSet.
        """
        crops, ids = [], []
        for image, identity in samples:
            crops.append(_resize_whole(image, input_hw))
            ids.append(int(identity))
        if not crops:
            return cls.empty(input_hw)
        n = len(crops)
        return cls(np.stack(crops), np.asarray(ids, np.int64), np.full(n, source, np.int64), np.full(n, -1, np.int64))

    @classmethod
    def concatenate(cls, parts: list[CropSet], separate_identities: bool = True) -> CropSet:
        """Join parts. ``separate_identities``: parts are different clips whose ids are unrelated (MOT gt, track
        ids), so each part's identities (and sources) are shifted past the previous parts'; False when ids are
        global (a VeRi folder split in parts)."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty()
        if len({p.input_hw for p in parts}) > 1:
            raise ValueError(f"crops of different sizes: {sorted({p.input_hw for p in parts})}")
        identity, source = [], []
        id_offset = src_offset = 0
        for p in parts:
            identity.append(p.identity + id_offset)
            source.append(p.source + src_offset)
            if separate_identities:
                id_offset = int(identity[-1].max()) + 1
                src_offset = int(source[-1].max()) + 1
        return cls(
            np.concatenate([p.crops for p in parts]),
            np.concatenate(identity),
            np.concatenate(source),
            np.concatenate([p.frame for p in parts]),
        )


def _resize_whole(image: np.ndarray, input_hw: tuple[int, int]) -> np.ndarray:
    """(h_i, w_i, 3) uint8 image -> (h, w, 3), resized like every other crop."""
    return cut_crops(image, np.array([[0, 0, image.shape[1], image.shape[0]]]), input_hw)[0]


def _spread_per_identity(identity: np.ndarray, max_per_id: int | None) -> np.ndarray:
    """Indices keeping at most ``max_per_id`` rows per identity, evenly spread over each identity's rows."""
    if max_per_id is None:
        return np.arange(len(identity))
    keep = []
    for value in np.unique(identity):
        rows = np.flatnonzero(identity == value)
        if len(rows) > max_per_id:
            rows = rows[np.linspace(0, len(rows) - 1, max_per_id).round().astype(np.int64)]
        keep.append(rows)
    return np.sort(np.concatenate(keep)) if keep else np.zeros(0, np.int64)


def crops_from_boxes(
    video_path: Path,
    frame: np.ndarray,
    identity: np.ndarray,
    xyxy: np.ndarray,
    input_hw: tuple[int, int] = INPUT_HW,
    source: int = 0,
) -> CropSet:
    """Cut boxes out of a video in one decoding pass.

    frame: (M,) 0-based frame indices. identity: (M,) int. xyxy: (M, 4) source pixels. Rows whose frame the
    video does not reach are dropped. The result is ordered by frame.
    """
    frame = np.asarray(frame, np.int64)
    order = np.argsort(frame, kind="stable")
    frame, identity, xyxy = frame[order], np.asarray(identity, np.int64)[order], np.asarray(xyxy, np.float32)[order]
    if len(frame) == 0:
        return CropSet.empty(input_hw)
    bounds = np.searchsorted(frame, np.arange(int(frame[-1]) + 2))  # rows of frame f: bounds[f]:bounds[f + 1]
    crops, kept = [], []
    for f in read_frames(video_path, keep_partial=True):
        if f.index > frame[-1]:
            break
        a, b = bounds[f.index], bounds[f.index + 1]
        if b > a:
            crops.append(cut_crops(f.image, xyxy[a:b], input_hw))
            kept.append(np.arange(a, b))
    if not crops:
        return CropSet.empty(input_hw)
    rows = np.concatenate(kept)
    return CropSet(np.concatenate(crops), identity[rows], np.full(len(rows), source, np.int64), frame[rows])


def crops_from_mot(
    video_path: Path,
    gt_path: Path,
    min_visibility: float = 0.6,
    max_per_id: int | None = 50,
    input_hw: tuple[int, int] = INPUT_HW,
    min_size_px: float = 8.0,
    keep_truncated: bool = False,
    classes: Sequence[int] | None = None,
    source: int = 0,
) -> CropSet:
    """Crops of every ground-truth identity of a MOTChallenge ``gt.txt`` (``frame,id,x,y,w,h,consider,class,
    visibility``, frames 1-based) from its video.

    Rows are kept when their consider flag is not 0, their visibility is at least ``min_visibility`` (an
    unknown visibility, -1, is kept), both box sides are at least ``min_size_px`` and, unless
    ``keep_truncated``, the box does not touch the frame border (a vehicle half out of the picture, which the
    resize would stretch into a smear); then at most ``max_per_id`` rows per identity, evenly spread along its
    track. ``classes``: keep only these class ids (8th column), e.g. the vehicle classes of a MOT17 file.
    """
    rows = read_mot(gt_path)
    keep = (
        (rows.score != 0)
        & ((rows.visibility >= min_visibility) | (rows.visibility < 0))
        & (rows.xywh[:, 2] >= min_size_px)
        & (rows.xywh[:, 3] >= min_size_px)
        & (rows.ids >= 0)
    )
    if classes is not None:
        keep &= np.isin(rows.cls, np.asarray(classes, np.int64))
    if not keep_truncated:
        info = probe(video_path)
        xyxy = rows.xyxy
        keep &= (xyxy[:, :2] > 0.5).all(axis=1) & (xyxy[:, 2] < info.width - 0.5) & (xyxy[:, 3] < info.height - 0.5)
    rows = rows.select(keep)
    rows = rows.select(_spread_per_identity(rows.ids, max_per_id))
    return crops_from_boxes(video_path, rows.frame - 1, rows.ids, rows.xyxy, input_hw, source)


def crops_from_track_points(
    video_path: Path,
    points: TrackPoints,
    max_per_id: int | None = 50,
    input_hw: tuple[int, int] = INPUT_HW,
    min_size_px: float = 8.0,
    source: int = 0,
) -> CropSet:
    """Crops of this project's own tracks of a video (e.g. read back from the database), one identity per
    track, at most ``max_per_id`` per track evenly spread along it."""
    size = points.xyxy[:, 2:] - points.xyxy[:, :2]
    points_kept = np.flatnonzero((size >= min_size_px).all(axis=1))
    rows = points_kept[_spread_per_identity(points.track_id[points_kept], max_per_id)]
    return crops_from_boxes(video_path, points.frame[rows], points.track_id[rows], points.xyxy[rows], input_hw, source)


def confident_tracks(
    points: TrackPoints, summary: TrackSummary, min_points: int = 30, min_conf: float = 0.7
) -> TrackPoints:
    """The points of the tracks of ``summary`` with at least ``min_points`` points and a mean detection
    confidence of at least ``min_conf``: long, confident tracks are the ones most likely to follow one vehicle
    from start to end, so each can serve as one training identity."""
    keep = summary.track_id[(summary.n_points >= min_points) & (summary.mean_conf >= min_conf)]
    return points.select(np.isin(points.track_id, keep))


def crops_from_stored_tracks(
    videos: Sequence[tuple[Path, TrackPoints]], max_per_id: int | None = 50, input_hw: tuple[int, int] = INPUT_HW
) -> CropSet:
    """Crops of this project's processed tracks (source (c) of ``traffic-job reid train --db``): one
    ``(video path, track points)`` pair per stored video, each video its own source and identity namespace.

    A vehicle that the tracker split into two tracks becomes two identities (label noise the long-track filter
    of :func:`confident_tracks` keeps rare); identities never span videos.
    """
    parts = [crops_from_track_points(path, points, max_per_id, input_hw) for path, points in videos if len(points)]
    return CropSet.concatenate(parts) if parts else CropSet.empty(input_hw)


_VERI_NAME = re.compile(r"^(?P<vehicle>\d+)_c?(?P<camera>\d+)_")


def crops_from_veri_folder(
    folder: Path, input_hw: tuple[int, int] = INPUT_HW, max_per_id: int | None = None
) -> CropSet:
    """A VeRi-style folder of vehicle images named ``<vehicle id>_<camera>_....jpg`` (e.g.
    ``0002_c002_00030600_0.jpg``): identity = vehicle id, source = camera number, frame = -1.

    InputFormatError naming the file for an image whose name does not follow the pattern or that cannot be read.
    """
    folder = Path(folder)
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    ids, cams = [], []
    for path in files:
        match = _VERI_NAME.match(path.name)
        if match is None:
            raise InputFormatError(f"{path}: not named <vehicle id>_<camera>_....jpg")
        ids.append(int(match["vehicle"]))
        cams.append(int(match["camera"]))
    identity = np.asarray(ids, np.int64)
    keep = _spread_per_identity(identity, max_per_id)
    crops = []
    for i in keep:
        image = cv2.imread(str(files[i]), cv2.IMREAD_COLOR)
        if image is None:
            raise InputFormatError(f"{files[i]}: cannot be read as an image")
        crops.append(_resize_whole(image, input_hw))
    if not crops:
        return CropSet.empty(input_hw)
    return CropSet(np.stack(crops), identity[keep], np.asarray(cams, np.int64)[keep], np.full(len(keep), -1, np.int64))


def crops_from_sources(
    mot: Sequence[tuple[Path, Path]] = (),
    veri: Sequence[Path] = (),
    min_visibility: float = 0.6,
    max_per_id: int | None = 50,
    input_hw: tuple[int, int] = INPUT_HW,
) -> CropSet:
    """One CropSet from ``(video, gt.txt)`` pairs and VeRi-style folders (what ``traffic-job reid train`` reads).

    Identities of different MOT clips stay apart (a clip's ids are its own); VeRi folders come after them, each
    a namespace of its own too (its cameras become separate sources).
    """
    parts = [crops_from_mot(v, g, min_visibility, max_per_id, input_hw) for v, g in mot]
    parts += [crops_from_veri_folder(folder, input_hw, max_per_id) for folder in veri]
    return CropSet.concatenate(parts) if parts else CropSet.empty(input_hw)


def split_identities(crops: CropSet, held_out: float | int, seed: int = 0) -> tuple[CropSet, CropSet]:
    """(train, held-out) with disjoint identities; ``held_out`` is a fraction (< 1) or a count of identities."""
    ids = crops.identities
    n_out = int(round(held_out * len(ids))) if held_out < 1 else int(held_out)
    if not 0 < n_out < len(ids):
        raise ValueError(f"cannot hold out {n_out} of {len(ids)} identities")
    out_ids = np.random.default_rng(seed).choice(ids, n_out, replace=False)
    mask = np.isin(crops.identity, out_ids)
    return crops.select(~mask), crops.select(mask)


def query_gallery_split(crops: CropSet, queries_per_id: int = 1, seed: int = 0) -> tuple[CropSet, CropSet]:
    """(query, gallery): ``queries_per_id`` random crops of every identity with at least two crops as queries,
    everything else the gallery."""
    rng = np.random.default_rng(seed)
    query_rows = []
    for value in crops.identities:
        rows = np.flatnonzero(crops.identity == value)
        if len(rows) >= 2:
            query_rows.append(rng.choice(rows, min(queries_per_id, len(rows) - 1), replace=False))
    is_query = np.zeros(len(crops), bool)
    if query_rows:
        is_query[np.concatenate(query_rows)] = True
    return crops.select(is_query), crops.select(~is_query)


def pk_batches(
    identity: np.ndarray, p: int, k: int, rng: np.random.Generator, n_batches: int | None = None
) -> Iterator[np.ndarray]:
    """PK sampling for batch-hard triplets: each batch is (p * k,) indices, ``p`` distinct identities (fewer when
    the set has fewer) times ``k`` crops each (drawn with replacement when an identity has fewer than ``k``).

    n_batches: batches to yield (default: one pass's worth, ``len(identity) // (p * k)``, at least 1).
    """
    ids, inverse = np.unique(identity, return_inverse=True)
    by_id = [np.flatnonzero(inverse == i) for i in range(len(ids))]
    p = min(p, len(ids))
    n_batches = max(1, len(identity) // (p * k)) if n_batches is None else n_batches
    for _ in range(n_batches):
        chosen = rng.choice(len(ids), p, replace=False)
        yield np.concatenate([rng.choice(by_id[c], k, replace=len(by_id[c]) < k) for c in chosen])
