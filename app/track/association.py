"""Association: which detection continues which live track, one strategy per ``[tracker] association``.

A strategy is chosen once, when the tracker is built (:func:`association_for`), and answers one question per
frame (:meth:`Association.match`). Two are built in:

- :class:`Cascade` (``cascade``, the paper): DeepSORT's matching cascade of confirmed tracks by age on the
  gated cost of eq. 16, IoU for what is left, and a gated Mahalanobis stage for tentative tracks (this
  project's addition, see the class).
- :class:`ObservationCentric` (``observation``, the ``counting`` preset): the four IoU stages of
  :mod:`app.track.observation_matching` (ByteTrack's low-confidence pass, OC-SORT's recovery), a reach stage
  for young and heading tracks, and OC-SORT's re-update of tracks that return after missed frames.

Settings: :class:`app.config.AssociationConfig` (and the appearance terms of
:class:`app.config.AppearanceConfig`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
from scipy.special import chdtri

from app.config import AppearanceConfig, AssociationConfig
from app.track.iou_matching import iou_cost
from app.track.kalman_filter import KalmanFilter, measurement_to_xyxy
from app.track.linear_assignment import INFEASIBLE, complement, fused_cost, matching_cascade, min_cost_matching, pairs
from app.track.nn_matching import gallery_cosine_distance
from app.track.observation_matching import match_by_observation, reach_cost
from app.track.track import LiveTracks, Track
from app.values import Detections

_NO_MATCHES = np.zeros((0, 2), np.int64)

Matching = tuple[np.ndarray, np.ndarray, np.ndarray]
"""Matches (M, 2) int64 ``[track row, detection]`` sorted by track row, unmatched track rows, unmatched
detections (both ascending)."""


class Association(Protocol):
    """How one frame's detections are matched to the live tracks."""

    floor: float
    """The lowest detection confidence it uses; the tracker drops detections below it."""

    def match(
        self,
        live: LiveTracks,
        dets: Detections,
        measurements: np.ndarray,
        features: np.ndarray | None,
        partners: np.ndarray,
        t_seconds: float,
    ) -> Matching:
        """Match ``dets`` (N) to the ``live`` tracks (T) predicted to this frame; the strategy may correct a
        matched track's predicted state before the tracker's update (it never updates it itself).

        measurements: (N, 4) the detections as Kalman measurements. features: (N, D) their L2-normalised
        appearance features, or None without an embedder. partners: (N,) the track row each detection crop
        skipping left unembedded belongs to, -1 for the others (:class:`app.track.appearance.Appearance`).
        t_seconds: the frame's time."""
        ...


def association_for(association: AssociationConfig, appearance: AppearanceConfig, kf: KalmanFilter) -> Association:
    """The strategy ``association.strategy`` names, on the Kalman filter ``kf`` of the tracker."""
    strategies: dict[str, type[Cascade] | type[ObservationCentric]] = {
        "cascade": Cascade,
        "observation": ObservationCentric,
    }
    return strategies[association.strategy](association, appearance, kf)


class Cascade:
    """DeepSORT's association (paper section 4), in three stages on what the previous stages left.

    1. the matching cascade of confirmed tracks, by age, on the gated Mahalanobis distance divided by its gate,
       or with an embedder on the fused cost of eq. 16, its motion term gated at ``reid_gating_chi2_quantile``;
    2. IoU on tentative tracks and on confirmed tracks missed in the previous frame only (motion only);
    3. tentative tracks IoU left unmatched, on the gated Mahalanobis distance (motion only).

    The third stage is this project's addition (the cascade and the IoU stage are DeepSORT's, unchanged): at 10
    fps a newborn track, which has no velocity yet, predicts its box where the vehicle *was*, and a fast vehicle
    (22 px a frame on a 66 px box) is already out of IoU range (IoU 0.49 < 1 - max_iou_distance) at the next
    frame. The tentative track then died at its first miss and a new one was born, every frame, so the vehicle
    never reached ``n_init`` hits and was never output or counted. The Kalman filter knows how uncertain a
    newborn's motion is (:data:`app.track.kalman_filter._BIRTH_CENTRE_VELOCITY_WEIGHT`), so its gate admits such
    a detection where IoU cannot, and the update then learns the velocity, after which IoU works again. It runs
    after the IoU stage and only on what IoU left, so every match DeepSORT would make is still made; tentative
    tracks only gain a second chance on detections that would otherwise start a new track.
    """

    def __init__(self, config: AssociationConfig, appearance: AppearanceConfig, kf: KalmanFilter) -> None:
        self.config = config
        self.appearance = appearance
        self.kf = kf
        self.floor = config.min_conf
        # eq. 12: the chi-square quantile for 4 dof (9.4877 at 0.95); chdtri inverts the upper tail
        self.mahalanobis_gate = float(chdtri(4, 1.0 - config.gating_chi2_quantile))
        self.appearance_gate = float(chdtri(4, 1.0 - appearance.reid_gating_chi2_quantile))

    def match(
        self,
        live: LiveTracks,
        dets: Detections,
        measurements: np.ndarray,
        features: np.ndarray | None,
        partners: np.ndarray,
        t_seconds: float,
    ) -> Matching:
        """See :meth:`Association.match`; the stages of the class doc."""
        age = np.fromiter((t.time_since_update for t in live.tracks), np.int64, len(live))
        confirmed_mask = live.confirmed()
        confirmed = np.flatnonzero(confirmed_mask)
        free = np.arange(len(dets))

        # Stage 1: matching cascade of confirmed tracks on the gated (fused) cost.
        cascade = _NO_MATCHES
        lost = confirmed
        if confirmed.size and free.size:
            mahalanobis_sq = self.kf.gating_distance(live.mean[confirmed], live.cov[confirmed], measurements)
            cosine = None
            if features is not None:
                cosine = gallery_cosine_distance([live.tracks[i].gallery for i in confirmed], features)
                _skipped_as_matches(cosine, confirmed, partners)
            cost = fused_cost(
                mahalanobis_sq,
                self.mahalanobis_gate if features is None else self.appearance_gate,
                cosine,
                self.appearance.max_cosine_distance,
                self.appearance.appearance_weight_z,
            )
            local, lost_local, free = matching_cascade(cost, age[confirmed], max_cost=1.0)
            cascade = pairs(confirmed[local[:, 0]], local[:, 1])
            lost = confirmed[lost_local]

        # Stage 2: IoU on tentative tracks and on confirmed tracks missed in this frame only.
        tentative = np.flatnonzero(~confirmed_mask)
        candidates = np.sort(np.concatenate([tentative, lost[age[lost] == 1]]))
        by_iou = _NO_MATCHES
        if candidates.size and free.size:
            cost = iou_cost(measurement_to_xyxy(live.mean[candidates], self.kf.state_layout), dets.xyxy[free])
            local, _, free_local = min_cost_matching(cost, self.config.max_iou_distance)
            by_iou = pairs(candidates[local[:, 0]], free[local[:, 1]])
            free = free[free_local]

        # Stage 3: tentative tracks IoU left unmatched, on the gated Mahalanobis distance (see the class doc).
        by_motion = _NO_MATCHES
        tentative = tentative[~np.isin(tentative, by_iou[:, 0])]
        if tentative.size and free.size:
            mahalanobis_sq = self.kf.gating_distance(live.mean[tentative], live.cov[tentative], measurements[free])
            cost = fused_cost(mahalanobis_sq, self.mahalanobis_gate)
            local, _, free_local = min_cost_matching(cost, 1.0)
            by_motion = pairs(tentative[local[:, 0]], free[local[:, 1]])
            free = free[free_local]

        matches = np.concatenate([cascade, by_iou, by_motion])
        matches = matches[np.argsort(matches[:, 0], kind="stable")]
        return matches, complement(matches[:, 0], len(live)), np.sort(free)


def _skipped_as_matches(cosine: np.ndarray, confirmed: np.ndarray, partners: np.ndarray) -> None:
    """In place on ``cosine`` (C, N), C = the ``confirmed`` track rows (ascending): a detection crop skipping
    left unembedded is at distance 0 from its partner track and 1 (beyond any gate) from every other track."""
    skipped = np.flatnonzero(partners >= 0)
    if skipped.size == 0:
        return
    cosine[:, skipped] = 1.0
    pos = np.minimum(np.searchsorted(confirmed, partners[skipped]), len(confirmed) - 1)
    in_cascade = confirmed[pos] == partners[skipped]
    cosine[pos[in_cascade], skipped[in_cascade]] = 0.0


class ObservationCentric:
    """The ``observation`` association: :func:`app.track.observation_matching.match_by_observation`, then a
    last stage for tracks still free, then OC-SORT's re-update of the tracks that return.

    The last stage: a young track knows nothing of its speed yet, and at 5 fps a vehicle near the camera moves
    more than its own length (and shrinks or grows by a third) between two frames, out of reach of IoU and of
    the Kalman gate; it may take the nearest detection within ``birth_reach`` box sizes per second
    (:func:`app.track.observation_matching.reach_cost`). An older track reaches ``track_reach`` box sizes per
    second, and only ahead: within ``reach_max_angle_deg`` of its heading (:meth:`heading_angle`), so that it
    does not jump onto a neighbour beside it. Detections from ``low_conf`` up take part (ByteTrack's second
    pass); only those at or above ``min_conf`` may start a track.
    """

    def __init__(self, config: AssociationConfig, appearance: AppearanceConfig, kf: KalmanFilter) -> None:
        self.config = config
        self.appearance = appearance
        self.kf = kf
        self.floor = min(config.min_conf, config.low_conf)

    def match(
        self,
        live: LiveTracks,
        dets: Detections,
        measurements: np.ndarray,
        features: np.ndarray | None,
        partners: np.ndarray,
        t_seconds: float,
    ) -> Matching:
        """See :meth:`Association.match` and the class doc."""
        matches, unmatched_tracks, free = self._match(live, dets, features, t_seconds)
        self._reupdate_returning(live, matches, measurements)
        return matches, unmatched_tracks, free

    def _match(self, live: LiveTracks, dets: Detections, features: np.ndarray | None, t_seconds: float) -> Matching:
        config = self.config
        confirmed = live.confirmed()
        headed = config.direction_weight > 0 or config.reach_max_angle_deg < 180.0
        angle = self.heading_angle(live.tracks, dets) if headed and len(dets) else None
        cosine = None
        if features is not None and len(live) and len(dets):
            cosine = gallery_cosine_distance([t.gallery for t in live.tracks], features)
        predicted = measurement_to_xyxy(live.mean, self.kf.state_layout)
        observed = measurement_to_xyxy(live.obs_z, self.kf.state_layout) if config.recovery_iou > 0 else None
        matches, unmatched_tracks, free = match_by_observation(
            predicted,
            observed,
            confirmed,
            dets.xyxy,
            dets.conf >= config.min_conf,
            config.max_iou_distance,
            config.low_max_iou_distance,
            config.recovery_iou,
            cosine,
            self.appearance.max_cosine_distance,
            self.appearance.appearance_weight_z,
            config.direction_weight * angle if angle is not None and config.direction_weight > 0 else None,
        )
        recent = np.fromiter((t.time_since_update <= 2 for t in live.tracks), bool, len(live))
        reaching = unmatched_tracks[~confirmed[unmatched_tracks] | recent[unmatched_tracks]]
        high = free[dets.conf[free] >= config.min_conf]
        if reaching.size and high.size:
            newborn = np.fromiter((live.tracks[r].hits == 1 for r in reaching), bool, len(reaching))
            per_s = np.where(newborn, config.birth_reach, config.track_reach)
            elapsed = t_seconds - np.fromiter((live.tracks[r].last_seen_s for r in reaching), float, len(reaching))
            reach = per_s * elapsed
            cost = reach_cost(predicted[reaching], dets.xyxy[high], reach)
            if angle is not None and config.reach_max_angle_deg < 180.0:
                ahead = angle[reaching][:, high] <= config.reach_max_angle_deg / 180.0 + 1e-12
                cost = np.where(ahead, cost, INFEASIBLE)
            local, _, _ = min_cost_matching(cost, 1.0)
            by_motion = pairs(reaching[local[:, 0]], high[local[:, 1]])
            matches = np.concatenate([matches, by_motion])
            matches = matches[np.argsort(matches[:, 0], kind="stable")]
            unmatched_tracks = complement(matches[:, 0], len(live))
            free = free[~np.isin(free, by_motion[:, 1])]
        return matches, unmatched_tracks, free

    @staticmethod
    def heading_angle(tracks: Sequence[Track], dets: Detections) -> np.ndarray:
        """(T, N) the angle, over pi, between each track's heading over its last few hits
        (:meth:`app.track.track.Track.heading`) and the step from its last hit to each detection; 0 for a track
        with one hit or a detection where it was."""
        ends = np.array([track.heading() for track in tracks], np.float64).reshape(-1, 4)
        last, heading = ends[:, 2:], ends[:, 2:] - ends[:, :2]
        step = (dets.xyxy[None, :, :2] + dets.xyxy[None, :, 2:]) / 2.0 - last[:, None, :]
        hn = np.sqrt((heading * heading).sum(axis=1))[:, None]
        sn = np.sqrt((step * step).sum(axis=2))
        cos = (heading[:, None, :] * step).sum(axis=2) / np.maximum(hn * sn, 1e-9)
        angle = np.arccos(np.clip(cos, -1.0, 1.0)) / np.pi
        return np.asarray(np.where((hn > 1e-6) & (sn > 1e-6), angle, 0.0))

    def _reupdate_returning(self, live: LiveTracks, matches: np.ndarray, measurements: np.ndarray) -> None:
        """Observation-centric re-update (OC-SORT): a track matched after missing frames is re-run from its
        state at its last hit through a virtual trajectory, linear between that hit's measurement and the new
        one, instead of keeping the drift its unobserved predictions accumulated. Leaves it predicted to this
        frame, ready for the update with the new measurement."""
        for row, col in matches.tolist():
            gap = live.tracks[row].time_since_update
            if gap < 2 or not live.tracks[row].is_confirmed:
                continue
            mean, cov = live.obs_mean[row : row + 1], live.obs_cov[row : row + 1]
            start, end = live.obs_z[row], measurements[col]
            for k in range(1, gap):
                mean, cov = self.kf.predict(mean, cov)
                mean, cov = self.kf.update(mean, cov, start + (end - start) * (k / gap))
            live.mean[row : row + 1], live.cov[row : row + 1] = self.kf.predict(mean, cov)
