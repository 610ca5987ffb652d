"""DeepSORT multi-object tracker (paper section 4, Figure 8), motion only or with an appearance embedder.

Each frame: predict every track one frame ahead, match confirmed tracks to detections in a cascade by age on
the gated cost of eq. 16, match what is left by IoU, give tentative tracks still unmatched a gated Mahalanobis
match on the detections still free, update the matched tracks, mark the rest missed, start a track for every
unmatched detection, and retire deleted tracks to the finished list.

The third stage is this project's addition (the cascade and the IoU stage are DeepSORT's, unchanged): at 10 fps
a newborn track, which has no velocity yet, predicts its box where the vehicle *was*, and a fast vehicle (22 px
a frame on a 66 px box) is already out of IoU range (IoU 0.49 < 1 - max_iou_distance) at the next frame. The
tentative track then died at its first miss and a new one was born, every frame, so the vehicle never reached
``n_init`` hits and was never output or counted. The Kalman filter knows how uncertain a newborn's motion is
(:data:`app.track.kalman_filter._BIRTH_CENTRE_VELOCITY_WEIGHT`), so its gate admits such a detection where IoU
cannot, and the update then learns the velocity, after which IoU works again. It runs after the IoU stage and
only on what IoU left, so every match DeepSORT would make is still made; tentative tracks only gain a second
chance on detections that would otherwise start a new track.

>>> from app.config import TrackerConfig
>>> from app.values import Detections
>>> tracker = Tracker(TrackerConfig(n_init=2))
>>> for frame in range(3):
...     out = tracker.update(Detections.from_arrays([[10 + frame, 10, 50 + frame, 40]], [0.9], [0]), frame, frame / 10)
>>> out.track_id.tolist()
[1]
>>> points, summary = tracker.finish()
>>> points.frame.tolist(), summary.n_points.tolist()
([0, 1, 2], [3])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import chdtri

from app.common.stage_clock import StageClock
from app.config import TrackerConfig
from app.track.crop_skipping import CropSkipping, unambiguous_partners
from app.track.embedder import Embedder, check_features
from app.track.iou_matching import iou_cost
from app.track.kalman_filter import KalmanFilter, measurement_to_xyxy, xyxy_to_measurement
from app.track.linear_assignment import (
    INFEASIBLE,
    complement,
    fused_cost,
    matching_cascade,
    min_cost_matching,
    pairs,
)
from app.track.nn_matching import gallery_cosine_distance, l2_normalise
from app.track.observation_matching import match_by_observation, reach_cost
from app.track.refine import closed_fragments, number_born_chains, refine_tracks, without_duplicates
from app.track.track import Track, TrackState
from app.values import Detections, TrackPoints, TrackSummary

_NO_MATCHES = np.zeros((0, 2), np.int64)


@dataclass(frozen=True)
class FrameTracks:
    """Confirmed tracks matched in one frame, sorted by track_id.

    track_id: (K,) int64. xyxy: (K, 4) float32 the matched detection's box in source pixels. conf: (K,) float32
    that detection's confidence. cls: (K,) int64 the track's confidence-weighted class vote so far.
    """

    track_id: np.ndarray
    xyxy: np.ndarray
    conf: np.ndarray
    cls: np.ndarray

    def __len__(self) -> int:
        return len(self.track_id)


class Tracker:
    """DeepSORT over one video at a time; :meth:`finish` ends the video and resets the tracker.

    With ``embedder`` None the association is motion only: the cascade cost is the gated Mahalanobis distance
    divided by its gate. With an embedder, each frame's detections are embedded (crops of the ``image`` passed
    to :meth:`update`) and the cascade uses the fused cost of eq. 16, its motion term gated at
    ``reid_gating_chi2_quantile``. The IoU stage and the tentative tracks' Mahalanobis stage are motion only
    either way (a tentative track's gallery holds a few crops at most). With crop skipping
    (:mod:`app.track.crop_skipping`, ``reid_skip_iou`` > 0) detections matched beyond doubt are not embedded.
    ``clock.seconds["reid"]``: the time spent embedding crops.
    """

    def __init__(self, config: TrackerConfig, embedder: Embedder | None = None) -> None:
        self.config = config
        self.embedder = embedder
        self.clock = StageClock()
        self.kf = KalmanFilter(config.kf)
        # eq. 12: the chi-square quantile for 4 dof (9.4877 at 0.95); chdtri inverts the upper tail
        self.mahalanobis_gate = float(chdtri(4, 1.0 - config.gating_chi2_quantile))
        appearance_quantile = config.reid_gating_chi2_quantile
        self.appearance_gate = float(chdtri(4, 1.0 - appearance_quantile))
        self.skipping = CropSkipping(
            config.reid_skip_iou,
            config.reid_skip_other_iou,
            config.reid_refresh_frames,
        )
        self._reset()

    def _reset(self) -> None:
        self._tracks: list[Track] = []
        self._mean = np.zeros((0, 8))  # (T, 8) Kalman means, aligned with self._tracks
        self._cov = np.zeros((0, 8, 8))  # (T, 8, 8) Kalman covariances
        self._next_serial = 1
        self._next_id = 1
        self._obs_mean = np.zeros((0, 8))  # (T, 8) each track's state right after its newest hit
        self._obs_cov = np.zeros((0, 8, 8))
        self._obs_z = np.zeros((0, 4))  # (T, 4) its newest hit's measurement
        self._finished_points: list[TrackPoints] = []  # retired, not yet refined (candidates: id -serial)
        self._finished_rows: list[tuple] = []
        self._finished_features: dict[int, np.ndarray] = {}
        self._ready: list[TrackPoints] = []  # final points, for drain()
        self._born: list[TrackPoints] = []  # chains born in batch, numbered when the video ends
        self._window_start_s: float | None = None
        self._processed_frames: list[int] = []
        self._processed_t: list[float] = []
        self._frame_interval_s: float | None = None

    @property
    def tracks(self) -> tuple[Track, ...]:
        """The live tracks (tentative and confirmed), in birth order."""
        return tuple(self._tracks)

    def update(
        self, detections: Detections, frame_index: int, t_seconds: float, image: np.ndarray | None = None
    ) -> FrameTracks:
        """Advance one frame with its detections; returns the confirmed tracks matched in this frame.

        frame_index: 0-based source frame index; t_seconds: its time in the video; image: (H, W, 3) uint8, needed
        only with an embedder. Detections below ``config.min_conf`` or with an empty box are ignored.
        """
        dets = self._admit(detections)
        self._note_frame(frame_index, t_seconds)
        self._predict(t_seconds)
        features, partners = self._embed(dets, image, frame_index)
        measurements = xyxy_to_measurement(dets.xyxy, self.kf.state_layout)
        crowded = self._crowded(dets, measurements)
        if self.config.association == "observation":
            matches, unmatched_tracks, unmatched_dets = self._match_by_observation(
                dets, measurements, features, t_seconds
            )
            self._reupdate_returning(matches, measurements)
        else:
            matches, unmatched_tracks, unmatched_dets = self._match(dets, measurements, features, partners)

        if len(matches):
            rows, cols = matches[:, 0], matches[:, 1]
            self._mean[rows], self._cov[rows] = self.kf.update(self._mean[rows], self._cov[rows], measurements[cols])
            self._obs_mean[rows], self._obs_cov[rows] = self._mean[rows], self._cov[rows]
            self._obs_z[rows] = measurements[cols]
        embedded = partners < 0
        self._record_hits(matches, dets, crowded, features, embedded, frame_index, t_seconds)
        self._mark_missed(unmatched_tracks, t_seconds)
        unmatched_dets = unmatched_dets[dets.conf[unmatched_dets] >= self.config.min_conf]  # only high ones start
        births = self._start_tracks(
            unmatched_dets, dets, measurements, crowded, features, embedded, frame_index, t_seconds
        )
        out = self._frame_tracks(dets, np.concatenate([matches, births]))
        self._retire_deleted()
        if self._window_start_s is None:
            self._window_start_s = t_seconds
        elif t_seconds - self._window_start_s >= self.config.refine_window_s:
            self._end_window(t_seconds)
            self._window_start_s = t_seconds
        return out

    def drain(self) -> tuple[TrackPoints, TrackSummary]:
        """The tracks that became final since the last call (sorted by track_id, frame) and their summary:
        nothing later in the video can change them. A caller that stores a long video as it goes calls this
        now and then and :meth:`finish` at the end; together they give the tracks :meth:`finish` alone would."""
        if not self._ready:
            return TrackPoints.empty(), TrackSummary.from_rows([])
        points = TrackPoints.concatenate(self._ready)
        self._ready = []
        return points, self._summary_of(points)

    def finish(self) -> tuple[TrackPoints, TrackSummary]:
        """All tracks ever confirmed in this video (points of their tentative phase included) and their summary,
        less those :meth:`drain` already handed out.

        Tentative-only tracks are dropped, except with the batch birth (``rescue_min_hits``), where the refinement
        decides on them. Resets the tracker: the next update starts a new video at id 1.
        """
        for track in self._tracks:
            track.state = TrackState.DELETED
        self._retire_deleted()
        self._end_window(None)
        if self._born:
            self._ready.append(number_born_chains(TrackPoints.concatenate(self._born), self._next_id))
        points, summary = self.drain()
        self._reset()
        return points, summary

    @property
    def held_points(self) -> int:
        """Points the tracker holds for tracks it has not handed out: finished but not final, final but not
        drained, and those of the live tracks."""
        parts = [*self._finished_points, *self._ready, *self._born]
        return sum(len(p) for p in parts) + sum(track.hits for track in self._tracks)

    def _summary_of(self, points: TrackPoints) -> TrackSummary:
        """The summary of final ``points``: from the refined points, or (no refinement) the tracks' own rows."""
        if self.config.refine:
            return TrackSummary.from_points(points)
        ids = set(points.track_id.tolist())
        rows = [row for row in self._finished_rows if row[0] in ids]
        self._finished_rows = [row for row in self._finished_rows if row[0] not in ids]
        return TrackSummary.from_rows(rows)

    def _end_window(self, now_t: float | None) -> None:
        """Refine the finished tracks nothing after ``now_t`` can change (all of them when None, the video's
        end) and move them to the final points; see the windows of :mod:`app.track.refine`."""
        if not self._finished_points:
            return
        finished = TrackPoints.concatenate(self._finished_points)
        if not self.config.refine:
            self._ready.append(finished)
            self._finished_points = []
            return
        config = self.config
        features = self._finished_features if self.embedder is not None else None
        if now_t is None:
            closed = np.ones(len(finished), bool)
        else:
            live = [track for track in self._tracks if track.hits]
            start = np.array([track.first_seen_s for track in live], np.float64)
            last = np.array([track.last_seen_s for track in live], np.float64)
            tentative = np.array([not track.is_confirmed for track in live], bool)
            if config.rescue_min_hits > 0:  # drop what is already known to be a duplicate: less to carry
                confirmed = [track.points() for track in live if track.is_confirmed]
                finished = without_duplicates(finished, TrackPoints.concatenate(confirmed))
            else:  # a tentative track that dies is dropped: it is no one's duplicate
                tentative[:] = False
            ids = closed_fragments(
                finished,
                now_t,
                start,
                last,
                start[tentative],
                config.link_max_gap_s,
                config.link_max_distance,
                features,
                config.max_cosine_distance,
            )
            closed = np.isin(finished.track_id, ids)
        self._finished_points = [finished.select(~closed)] if not closed.all() else []
        refined = refine_tracks(
            finished.select(closed) if not closed.all() else finished,
            np.asarray(self._processed_frames, np.int64),
            np.asarray(self._processed_t, np.float64),
            config.link_max_gap_s,
            config.link_max_distance,
            config.interpolate_max_gap_s,
            features,
            config.max_cosine_distance,
            config.rescue_min_hits,
            config.rescue_min_s,
            config.rescue_min_density,
            number_born=False,
        )
        born = refined.track_id < 0
        if born.any():
            self._born.append(refined.select(born))
            refined = refined.select(~born)
        if len(refined):
            self._ready.append(refined)
        for track_id in finished.track_id[closed].tolist():
            self._finished_features.pop(track_id, None)
        self._forget_processed_frames()

    def _forget_processed_frames(self) -> None:
        """Drop the processed frames before every point still to be refined (they fill no gap any more)."""
        starts = [track.first_seen_s for track in self._tracks if track.hits]
        starts += [float(p.t_seconds.min()) for p in self._finished_points if len(p)]
        keep_from = min(starts, default=self._processed_t[-1] if self._processed_t else 0.0)
        k = int(np.searchsorted(np.asarray(self._processed_t), keep_from, side="left"))
        del self._processed_frames[:k], self._processed_t[:k]

    def _admit(self, detections: Detections) -> Detections:
        """Detections at or above ``min_conf`` (or ``low_conf``, for the second pass) with a finite box of
        positive width and height."""
        xyxy = detections.xyxy
        floor = self.config.min_conf
        if self.config.association == "observation":
            floor = min(floor, self.config.low_conf)
        keep = (detections.conf >= floor) & np.isfinite(xyxy).all(axis=1)
        keep &= (xyxy[:, 2] > xyxy[:, 0]) & (xyxy[:, 3] > xyxy[:, 1])
        return detections if keep.all() else detections.select(keep)

    def _embed(
        self, dets: Detections, image: np.ndarray | None, frame_index: int
    ) -> tuple[np.ndarray | None, np.ndarray]:
        """Features (N, D) of the detections, L2-normalised (None without an embedder), and partners (N,): for
        a detection crop skipping left unembedded (its feature row is zero) the row of the one track it
        belongs to, -1 for the others. Needs the predicted track states (call after :meth:`_predict`)."""
        partners = np.full(len(dets), -1, np.int64)
        if self.embedder is None:
            return None, partners
        features = np.zeros((len(dets), self.embedder.dim), np.float32)
        if self.skipping.enabled and self._tracks and len(dets):
            predicted = measurement_to_xyxy(self._mean, self.kf.state_layout)
            partners = unambiguous_partners(predicted, dets.xyxy, self.skipping.min_iou, self.skipping.max_other_iou)
            # only a confirmed track matched in the previous frame: it picks first in the cascade, so no lost
            # track could have claimed the detection by appearance (see app.track.crop_skipping)
            followed = np.fromiter(
                (t.is_confirmed and t.time_since_update == 1 for t in self._tracks), bool, len(self._tracks)
            )
            last = np.fromiter((t.feature_frame for t in self._tracks), np.int64, len(self._tracks))
            row = np.maximum(partners, 0)
            partners[~followed[row] | (frame_index - last[row] >= self.skipping.refresh_frames)] = -1
        wanted = np.flatnonzero(partners < 0)
        if wanted.size:
            if image is None:
                raise ValueError("Tracker with an embedder needs the frame image in update()")
            with self.clock("reid"):
                raw = self.embedder.embed(image, dets.xyxy[wanted])
            features[wanted] = l2_normalise(check_features(raw, wanted.size, self.embedder.dim))
        return features, partners

    def _note_frame(self, frame_index: int, t_seconds: float) -> None:
        """Remember a processed frame (for the batch refinement) and the stream's frame interval."""
        if self._processed_t and t_seconds > self._processed_t[-1]:
            self._frame_interval_s = t_seconds - self._processed_t[-1]
        self._processed_frames.append(frame_index)
        self._processed_t.append(t_seconds)

    def _predict(self, t_seconds: float) -> None:
        """Kalman prediction of every live track at once (eqs. 4 and 8).

        With ``max_coast_s``, a track unseen for longer keeps its last predicted state.
        """
        if self._tracks:
            mean, cov = self.kf.predict(self._mean, self._cov)
            if self.config.max_coast_s is not None:
                unseen = t_seconds - np.fromiter((t.last_seen_s for t in self._tracks), float, len(self._tracks))
                coasting = unseen <= self.config.max_coast_s + 1e-9
                mean = np.where(coasting[:, None], mean, self._mean)
                cov = np.where(coasting[:, None, None], cov, self._cov)
            self._mean, self._cov = mean, cov
        for track in self._tracks:
            track.time_since_update += 1

    def _match_by_observation(
        self, dets: Detections, measurements: np.ndarray, features: np.ndarray | None, t_seconds: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Matches, unmatched track rows and unmatched detections of the ``observation`` association
        (:mod:`app.track.observation_matching`), then a last stage for tentative tracks: a young track knows
        nothing of its speed yet, and at 5 fps a vehicle near the camera moves more than its own length (and
        shrinks or grows by a third) between two frames, out of reach of IoU and of the Kalman gate; it may take
        the nearest detection within ``birth_reach`` box sizes per second (:func:`reach_cost`). An older track
        reaches ``track_reach`` box sizes per second, and only ahead: within ``reach_max_angle_deg`` of its heading
        (:meth:`_heading_angle`), so that it does not jump onto a neighbour beside it."""
        confirmed = np.fromiter((t.is_confirmed for t in self._tracks), bool, len(self._tracks))
        headed = self.config.direction_weight > 0 or self.config.reach_max_angle_deg < 180.0
        angle = self._heading_angle(dets) if headed and len(dets) else None
        cosine = None
        if features is not None and len(self._tracks) and len(dets):
            cosine = gallery_cosine_distance([t.gallery for t in self._tracks], features)
        predicted = measurement_to_xyxy(self._mean, self.kf.state_layout)
        observed = measurement_to_xyxy(self._obs_z, self.kf.state_layout) if self.config.recovery_iou > 0 else None
        matches, unmatched_tracks, free = match_by_observation(
            predicted,
            observed,
            confirmed,
            dets.xyxy,
            dets.conf >= self.config.min_conf,
            self.config.max_iou_distance,
            self.config.low_max_iou_distance,
            self.config.recovery_iou,
            cosine,
            self.config.max_cosine_distance,
            self.config.appearance_weight_z,
            self.config.direction_weight * angle if angle is not None and self.config.direction_weight > 0 else None,
        )
        recent = np.fromiter((t.time_since_update <= 2 for t in self._tracks), bool, len(self._tracks))
        reaching = unmatched_tracks[~confirmed[unmatched_tracks] | recent[unmatched_tracks]]
        high = free[dets.conf[free] >= self.config.min_conf]
        if reaching.size and high.size:
            newborn = np.fromiter((self._tracks[r].hits == 1 for r in reaching), bool, len(reaching))
            per_s = np.where(newborn, self.config.birth_reach, self.config.track_reach)
            elapsed = t_seconds - np.fromiter((self._tracks[r].last_seen_s for r in reaching), float, len(reaching))
            reach = per_s * elapsed
            cost = reach_cost(predicted[reaching], dets.xyxy[high], reach)
            if self.config.reach_max_angle_deg < 180.0:
                ahead = angle[reaching][:, high] <= self.config.reach_max_angle_deg / 180.0 + 1e-12
                cost = np.where(ahead, cost, INFEASIBLE)
            local, _, _ = min_cost_matching(cost, 1.0)
            by_motion = pairs(reaching[local[:, 0]], high[local[:, 1]])
            matches = np.concatenate([matches, by_motion])
            matches = matches[np.argsort(matches[:, 0], kind="stable")]
            unmatched_tracks = complement(matches[:, 0], len(self._tracks))
            free = free[~np.isin(free, by_motion[:, 1])]
        return matches, unmatched_tracks, free

    def _heading_angle(self, dets: Detections) -> np.ndarray:
        """(T, N) the angle, over pi, between each track's heading over its last few hits (:meth:`Track.heading`)
        and the step from its last hit to each detection; 0 for a track with one hit or a detection where it was."""
        ends = np.array([track.heading() for track in self._tracks], np.float64).reshape(-1, 4)
        last, heading = ends[:, 2:], ends[:, 2:] - ends[:, :2]
        step = (dets.xyxy[None, :, :2] + dets.xyxy[None, :, 2:]) / 2.0 - last[:, None, :]
        hn = np.sqrt((heading * heading).sum(axis=1))[:, None]
        sn = np.sqrt((step * step).sum(axis=2))
        cos = (heading[:, None, :] * step).sum(axis=2) / np.maximum(hn * sn, 1e-9)
        angle = np.arccos(np.clip(cos, -1.0, 1.0)) / np.pi
        return np.where((hn > 1e-6) & (sn > 1e-6), angle, 0.0)

    def _reupdate_returning(self, matches: np.ndarray, measurements: np.ndarray) -> None:
        """Observation-centric re-update (OC-SORT): a track matched after missing frames is re-run from its
        state at its last hit through a virtual trajectory, linear between that hit's measurement and the new
        one, instead of keeping the drift its unobserved predictions accumulated. Leaves it predicted to this
        frame, ready for the update with the new measurement."""
        for row, col in matches.tolist():
            gap = self._tracks[row].time_since_update
            if gap < 2 or not self._tracks[row].is_confirmed:
                continue
            mean, cov = self._obs_mean[row : row + 1], self._obs_cov[row : row + 1]
            start, end = self._obs_z[row], measurements[col]
            for k in range(1, gap):
                mean, cov = self.kf.predict(mean, cov)
                mean, cov = self.kf.update(mean, cov, start + (end - start) * (k / gap))
            self._mean[row : row + 1], self._cov[row : row + 1] = self.kf.predict(mean, cov)

    def _mark_missed(self, rows: np.ndarray, t_seconds: float) -> None:
        """Age the unmatched tracks: in frames (``max_age``, paper) or in seconds (``max_age_s``), a track that
        stood still when last seen living up to ``parked_max_age_s``."""
        config = self.config
        for row in rows.tolist():
            track = self._tracks[row]
            if config.max_age_s is None:
                track.mark_missed(config.max_age)
                continue
            memory = config.max_age_s
            if config.parked_max_age_s > memory and track.is_confirmed:
                if track.speed(1.0) <= config.parked_speed:
                    memory = config.parked_max_age_s
            track.expire(t_seconds, config.tentative_max_gap_s, memory)

    def _hits_to_confirm(self, track: Track) -> int:
        """Hits that confirm ``track`` now: ``n_init``, or ``confirm_s`` worth of frames at the stream's rate (at
        least ``n_init``) unless its detections are confident enough for ``n_init`` alone, and never fewer than
        ``crowded_n_init`` once the track was crowded. ``n_init`` for a track already confirmed, where nothing
        reads it."""
        config = self.config
        if track.is_confirmed:
            return config.n_init
        least = max(config.n_init, config.crowded_n_init if track.crowded else 0)
        if config.confirm_s is None or self._frame_interval_s is None or track.hits == 0:
            return least
        if track.mean_conf() >= config.fast_confirm_conf:
            return least
        return max(least, int(np.ceil(config.confirm_s / self._frame_interval_s - 1e-9)))

    def _match(
        self, dets: Detections, measurements: np.ndarray, features: np.ndarray | None, partners: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Matches (M, 2) ``[track row, detection]``, unmatched track rows, unmatched detections (ascending).

        Stage 1, the cascade, and stage 2, IoU, are DeepSORT's; stage 3 gives tentative tracks a gated
        Mahalanobis match on what stage 2 left (the module doc says why). partners: see :meth:`_embed`.
        """
        age = np.fromiter((t.time_since_update for t in self._tracks), np.int64, len(self._tracks))
        confirmed_mask = np.fromiter((t.is_confirmed for t in self._tracks), bool, len(self._tracks))
        confirmed = np.flatnonzero(confirmed_mask)
        free = np.arange(len(dets))

        # Stage 1: matching cascade of confirmed tracks on the gated (fused) cost.
        cascade = _NO_MATCHES
        lost = confirmed
        if confirmed.size and free.size:
            mahalanobis_sq = self.kf.gating_distance(self._mean[confirmed], self._cov[confirmed], measurements)
            cosine = None
            if features is not None:
                cosine = gallery_cosine_distance([self._tracks[i].gallery for i in confirmed], features)
                _skipped_as_matches(cosine, confirmed, partners)
            cost = fused_cost(
                mahalanobis_sq,
                self.mahalanobis_gate if features is None else self.appearance_gate,
                cosine,
                self.config.max_cosine_distance,
                self.config.appearance_weight_z,
            )
            local, lost_local, free = matching_cascade(cost, age[confirmed], max_cost=1.0)
            cascade = pairs(confirmed[local[:, 0]], local[:, 1])
            lost = confirmed[lost_local]

        # Stage 2: IoU on tentative tracks and on confirmed tracks missed in this frame only.
        tentative = np.flatnonzero(~confirmed_mask)
        candidates = np.sort(np.concatenate([tentative, lost[age[lost] == 1]]))
        by_iou = _NO_MATCHES
        if candidates.size and free.size:
            cost = iou_cost(measurement_to_xyxy(self._mean[candidates], self.kf.state_layout), dets.xyxy[free])
            local, _, free_local = min_cost_matching(cost, self.config.max_iou_distance)
            by_iou = pairs(candidates[local[:, 0]], free[local[:, 1]])
            free = free[free_local]

        # Stage 3: tentative tracks IoU left unmatched, on the gated Mahalanobis distance (see the module doc).
        by_motion = _NO_MATCHES
        tentative = tentative[~np.isin(tentative, by_iou[:, 0])]
        if tentative.size and free.size:
            mahalanobis_sq = self.kf.gating_distance(self._mean[tentative], self._cov[tentative], measurements[free])
            cost = fused_cost(mahalanobis_sq, self.mahalanobis_gate)
            local, _, free_local = min_cost_matching(cost, 1.0)
            by_motion = pairs(tentative[local[:, 0]], free[local[:, 1]])
            free = free[free_local]

        matches = np.concatenate([cascade, by_iou, by_motion])
        matches = matches[np.argsort(matches[:, 0], kind="stable")]
        unmatched_tracks = complement(matches[:, 0], len(self._tracks))
        return matches, unmatched_tracks, np.sort(free)

    def _record_hits(
        self,
        matches: np.ndarray,
        dets: Detections,
        crowded: np.ndarray,
        features: np.ndarray | None,
        embedded: np.ndarray,
        frame_index: int,
        t: float,
    ) -> None:
        """Store each match's detection on its track and number tracks as they are confirmed.

        crowded: (N,) bool, see :meth:`_crowded`; features: (N, D) or None; embedded: (N,) bool, False where crop
        skipping left a detection unembedded (its track's gallery is then not updated).
        """
        cols = matches[:, 1]
        boxes, confs, classes = dets.xyxy[cols].tolist(), dets.conf[cols].tolist(), dets.cls[cols].tolist()
        crowded = crowded[cols].tolist()
        for k, row in enumerate(matches[:, 0].tolist()):
            feature = features[cols[k]] if features is not None and embedded[cols[k]] else None
            track = self._tracks[row]
            track.crowded |= crowded[k]
            confirmed_now = track.record_hit(
                frame_index,
                t,
                boxes[k],
                confs[k],
                classes[k],
                self._hits_to_confirm(track),
                feature,
                self.config.nn_budget,
            )
            if confirmed_now:
                track.track_id = self._next_id
                self._next_id += 1

    def _crowded(self, dets: Detections, measurements: np.ndarray) -> np.ndarray:
        """(N,) bool: whether another detection at or above ``min_conf`` has its centre within ``crowd_radius`` of
        each detection's box height (``crowded_n_init``); all False with the rule off. measurements: (N, 4) the
        detections' ``u, v, w|a, h``, whose centre and height it reads. A confirmed track may be marked too:
        nothing reads the mark once a track is confirmed."""
        config = self.config
        if config.crowded_n_init == 0 or len(dets) < 2:
            return np.zeros(len(dets), bool)
        others = (dets.conf >= config.min_conf).nonzero()[0]
        step = measurements[:, None, :2] - measurements[None, others, :2]
        distance = np.sqrt((step * step).sum(axis=2))
        height = np.maximum(measurements[:, 3], 1.0)
        near = (distance < config.crowd_radius * height[:, None]) & (others[None, :] != np.arange(len(dets))[:, None])
        return near.any(axis=1)

    def _start_tracks(
        self,
        new: np.ndarray,
        dets: Detections,
        measurements: np.ndarray,
        crowded: np.ndarray,
        features: np.ndarray | None,
        embedded: np.ndarray,
        frame_index: int,
        t: float,
    ) -> np.ndarray:
        """A tentative track for each unmatched detection ``new`` (ascending); returns (B, 2) ``[row, detection]``."""
        if new.size == 0:
            return _NO_MATCHES
        mean, cov = self.kf.initiate(measurements[new])
        self._mean = np.concatenate([self._mean, mean])
        self._cov = np.concatenate([self._cov, cov])
        self._obs_mean = np.concatenate([self._obs_mean, mean])
        self._obs_cov = np.concatenate([self._obs_cov, cov])
        self._obs_z = np.concatenate([self._obs_z, measurements[new]])
        births = pairs(np.arange(len(self._tracks), len(self._tracks) + new.size), new)
        self._tracks.extend(Track(self._next_serial + k) for k in range(new.size))
        self._next_serial += new.size
        self._record_hits(births, dets, crowded, features, embedded, frame_index, t)
        return births

    def _retire_deleted(self) -> None:
        """Drop deleted tracks from the live set; keep the points of those that were ever confirmed (and, for the
        batch birth, of the others as candidates)."""
        alive = [track.state != TrackState.DELETED for track in self._tracks]
        if all(alive):
            return
        rescue = self.config.refine and self.config.rescue_min_hits > 0
        for track, keep in zip(self._tracks, alive):
            if not keep and track.track_id == 0 and rescue and track.hits:
                candidate = track.points()
                candidate.track_id[:] = -track.serial
                self._finished_points.append(candidate)
            if not keep and track.track_id > 0:
                self._finished_points.append(track.points())
                if not self.config.refine:  # the refinement's summary comes from its points
                    self._finished_rows.append(track.summary_row())
                if track.gallery is not None:
                    self._finished_features[track.track_id] = l2_normalise(track.gallery.mean(axis=0, keepdims=True))[0]
        mask = np.asarray(alive, bool)
        self._tracks = [track for track, keep in zip(self._tracks, alive) if keep]
        self._mean, self._cov = self._mean[mask], self._cov[mask]
        self._obs_mean, self._obs_cov, self._obs_z = self._obs_mean[mask], self._obs_cov[mask], self._obs_z[mask]

    def _frame_tracks(self, dets: Detections, hits: np.ndarray) -> FrameTracks:
        """The confirmed tracks among this frame's ``hits`` (H, 2) ``[track row, detection]``, by track_id."""
        cols, ids, classes = [], [], []
        for row, col in hits.tolist():
            track = self._tracks[row]
            if track.is_confirmed:
                cols.append(col)
                ids.append(track.track_id)
                classes.append(track.voted_class())
        order = np.argsort(ids)
        cols = np.asarray(cols, np.int64)[order]
        return FrameTracks(
            np.asarray(ids, np.int64)[order], dets.xyxy[cols], dets.conf[cols], np.asarray(classes, np.int64)[order]
        )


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
