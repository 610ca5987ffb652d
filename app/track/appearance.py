"""Appearance: each frame's detections embedded by a ReID network, with crop skipping (paper section 4.3).

The embedder (:class:`app.track.embedder.Embedder`) gives one L2-normalised feature per detection crop; the
tracks keep the newest ``nn_budget`` of them as their gallery (:mod:`app.track.nn_matching`), and the
association weighs the cosine distance to a gallery against the motion term (eq. 16, ``appearance_weight_z``).
Crop skipping (:mod:`app.track.crop_skipping`, ``reid_skip_iou`` > 0) leaves detections matched beyond doubt
unembedded. Settings: :class:`app.config.AppearanceConfig`.
"""

from __future__ import annotations

import numpy as np

from app.common.stage_clock import StageClock
from app.config import AppearanceConfig
from app.track.crop_skipping import unambiguous_partners
from app.track.embedder import Embedder, check_features
from app.track.kalman_filter import measurement_to_xyxy
from app.track.nn_matching import l2_normalise
from app.track.track import LiveTracks, Track
from app.values import Detections


class Appearance:
    """An embedder applied to each frame's detections; ``clock.seconds["reid"]``: the time spent embedding.

    kf: the Kalman state layout of the tracks' means (``xywh`` or ``xyah``), for their predicted boxes.
    """

    def __init__(self, embedder: Embedder, config: AppearanceConfig, kf: str, clock: StageClock) -> None:
        self.embedder = embedder
        self.config = config
        self.kf = kf
        self.clock = clock

    def embed(
        self, live: LiveTracks, dets: Detections, image: np.ndarray | None, frame_index: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Features (N, D) of the detections, L2-normalised, and partners (N,): for a detection crop skipping
        left unembedded (its feature row is zero) the row of the one live track it belongs to, -1 for the
        others. Needs the live tracks predicted to this frame. image: (H, W, 3) uint8, the frame."""
        config = self.config
        partners = np.full(len(dets), -1, np.int64)
        features = np.zeros((len(dets), self.embedder.dim), np.float32)
        if config.reid_skip_iou > 0.0 and len(live) and len(dets):
            predicted = measurement_to_xyxy(live.mean, self.kf)
            partners = unambiguous_partners(predicted, dets.xyxy, config.reid_skip_iou, config.reid_skip_other_iou)
            # only a confirmed track matched in the previous frame: it picks first in the cascade, so no lost
            # track could have claimed the detection by appearance (see app.track.crop_skipping)
            followed = np.fromiter((t.is_confirmed and t.time_since_update == 1 for t in live.tracks), bool, len(live))
            last = np.fromiter((t.feature_frame for t in live.tracks), np.int64, len(live))
            row = np.maximum(partners, 0)
            partners[~followed[row] | (frame_index - last[row] >= config.reid_refresh_frames)] = -1
        wanted = np.flatnonzero(partners < 0)
        if wanted.size:
            if image is None:
                raise ValueError("Tracker with an embedder needs the frame image in update()")
            with self.clock("reid"):
                raw = self.embedder.embed(image, dets.xyxy[wanted])
            features[wanted] = l2_normalise(check_features(raw, wanted.size, self.embedder.dim))
        return features, partners


def mean_feature(track: Track) -> np.ndarray | None:
    """(D,) the L2-normalised mean of ``track``'s gallery (what the refinement compares fragments by), or None."""
    if track.gallery is None:
        return None
    return l2_normalise(track.gallery.mean(axis=0, keepdims=True))[0]
