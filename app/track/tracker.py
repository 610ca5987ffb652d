"""DeepSORT multi-object tracker (paper section 4, Figure 8), motion only or with an appearance embedder.

Each frame (:meth:`Tracker.update`): predict every track one frame ahead, embed the detections (with an
embedder), match them to the tracks (the association strategy the configuration names, chosen once:
:mod:`app.track.association`), update the matched tracks, mark the rest missed and start a track for every
unmatched detection (the lifecycle's rules: :mod:`app.track.lifecycle`), and hand deleted tracks on to
:class:`app.track.finished.FinishedTracks`, which refines them in windows when the configuration asks for it.
Each concern has its own section of :class:`app.config.TrackerConfig`.

>>> from app.config import LifecycleConfig, TrackerConfig
>>> from app.values import Detections
>>> tracker = Tracker(TrackerConfig(lifecycle=LifecycleConfig(n_init=2)))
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

from app.common.boxes import box_iou
from app.common.stage_clock import StageClock
from app.config import TrackerConfig
from app.detect.nms import nms
from app.track.appearance import Appearance
from app.track.association import association_for
from app.track.embedder import Embedder
from app.track.finished import FinishedTracks
from app.track.kalman_filter import KalmanFilter, xyxy_to_measurement
from app.track.lifecycle import Lifecycle
from app.track.linear_assignment import pairs
from app.track.track import LiveTracks, Track, TrackState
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

    With ``embedder`` None the association is motion only. With an embedder, each frame's detections are
    embedded (crops of the ``image`` passed to :meth:`update`, :class:`app.track.appearance.Appearance`) and the
    association weighs appearance too. ``clock.seconds["reid"]``: the time spent embedding crops.
    """

    def __init__(self, config: TrackerConfig, embedder: Embedder | None = None) -> None:
        self.config = config
        self.clock = StageClock()
        self.kf = KalmanFilter(config.kf)
        self.lifecycle = Lifecycle(config.lifecycle)
        self.association = association_for(config.association, config.appearance, self.kf)
        self.appearance = None if embedder is None else Appearance(embedder, config.appearance, config.kf, self.clock)
        self._reset()

    def _reset(self) -> None:
        self._live = LiveTracks()
        self._next_serial = 1
        self._next_id = 1
        self._last_t: float | None = None
        self._frame_interval_s: float | None = None
        max_cosine_distance = None if self.appearance is None else self.config.appearance.max_cosine_distance
        self._finished = FinishedTracks(self.config.refinement, max_cosine_distance)

    @property
    def tracks(self) -> tuple[Track, ...]:
        """The live tracks (tentative and confirmed), in birth order."""
        return tuple(self._live.tracks)

    def update(
        self, detections: Detections, frame_index: int, t_seconds: float, image: np.ndarray | None = None
    ) -> FrameTracks:
        """Advance one frame with its detections; returns the confirmed tracks matched in this frame.

        frame_index: 0-based source frame index; t_seconds: its time in the video; image: (H, W, 3) uint8, needed
        only with an embedder. Detections below the association's floor (``min_conf``, or ``low_conf`` for the
        ``observation`` association's second pass) or with an empty box are ignored.
        """
        dets = self._admit(detections)
        self._note_frame(frame_index, t_seconds)
        self._predict(t_seconds)
        features, partners = self._embed(dets, image, frame_index)
        measurements = xyxy_to_measurement(dets.xyxy, self.kf.state_layout)
        high = dets.conf >= self.config.association.min_conf
        crowded = self.lifecycle.crowded(measurements, high)
        matches, unmatched_tracks, unmatched_dets = self.association.match(
            self._live, dets, measurements, features, partners, t_seconds
        )

        if len(matches):
            rows, cols = matches[:, 0], matches[:, 1]
            mean, cov = self.kf.update(self._live.mean[rows], self._live.cov[rows], measurements[cols])
            self._live.observe(rows, mean, cov, measurements[cols])
        embedded = partners < 0
        self._record_hits(matches, dets, crowded, features, embedded, frame_index, t_seconds)
        self.lifecycle.mark_missed(self._live, unmatched_tracks, t_seconds)
        unmatched_dets = unmatched_dets[high[unmatched_dets]]  # only high ones start
        births = self._start_tracks(
            unmatched_dets, dets, measurements, crowded, features, embedded, frame_index, t_seconds
        )
        out = self._frame_tracks(dets, np.concatenate([matches, births]))
        self._retire_deleted()
        self._finished.after_frame(t_seconds, self._live.tracks)
        return out

    def drain(self) -> tuple[TrackPoints, TrackSummary]:
        """The tracks that became final since the last call (sorted by track_id, frame) and their summary:
        nothing later in the video can change them. A caller that stores a long video as it goes calls this
        now and then and :meth:`finish` at the end; together they give the tracks :meth:`finish` alone would."""
        return self._finished.drain()

    def finish(self) -> tuple[TrackPoints, TrackSummary]:
        """All tracks ever confirmed in this video (points of their tentative phase included) and their summary,
        less those :meth:`drain` already handed out.

        Tentative-only tracks are dropped, except with the batch birth (``rescue_min_hits``), where the refinement
        decides on them. Resets the tracker: the next update starts a new video at id 1.
        """
        for track in self._live.tracks:
            track.state = TrackState.DELETED
        self._retire_deleted()
        points, summary = self._finished.finish(self._next_id)
        self._reset()
        return points, summary

    @property
    def held_points(self) -> int:
        """Points the tracker holds for tracks it has not handed out: finished but not final, final but not
        drained, and those of the live tracks."""
        return self._finished.held_points + sum(track.hits for track in self._live.tracks)

    def _admit(self, detections: Detections) -> Detections:
        """Detections at or above the association's floor with a finite box of positive width and height, less the
        duplicates of one vehicle (``duplicate_iou``: of two boxes overlapping more, whatever their classes, the
        lower-scored), in their input order."""
        xyxy = detections.xyxy
        keep = (detections.conf >= self.association.floor) & np.isfinite(xyxy).all(axis=1)
        keep &= (xyxy[:, 2] > xyxy[:, 0]) & (xyxy[:, 3] > xyxy[:, 1])
        duplicate_iou = self.config.association.duplicate_iou
        if duplicate_iou > 0 and keep.sum() > 1:
            admitted = keep.nonzero()[0]
            overlap = box_iou(xyxy[admitted], xyxy[admitted])
            if (np.triu(overlap, 1) > duplicate_iou).any():  # most frames have no duplicate: no greedy pass
                keep[admitted] = False
                keep[admitted[nms(xyxy[admitted], detections.conf[admitted], duplicate_iou)]] = True
        return detections if keep.all() else detections.select(keep)

    def _embed(
        self, dets: Detections, image: np.ndarray | None, frame_index: int
    ) -> tuple[np.ndarray | None, np.ndarray]:
        """Features (N, D) of the detections (None without an embedder) and the partners of crop skipping
        (:meth:`app.track.appearance.Appearance.embed`; all -1 without an embedder)."""
        if self.appearance is None:
            return None, np.full(len(dets), -1, np.int64)
        return self.appearance.embed(self._live, dets, image, frame_index)

    def _note_frame(self, frame_index: int, t_seconds: float) -> None:
        """Remember a processed frame (for the batch refinement) and the stream's frame interval."""
        if self._last_t is not None and t_seconds > self._last_t:
            self._frame_interval_s = t_seconds - self._last_t
        self._last_t = t_seconds
        self._finished.note_frame(frame_index, t_seconds)

    def _predict(self, t_seconds: float) -> None:
        """Kalman prediction of every live track at once (eqs. 4 and 8); a track the lifecycle no longer lets
        coast (``max_coast_s``) keeps its last predicted state."""
        live = self._live
        if live.tracks:
            mean, cov = self.kf.predict(live.mean, live.cov)
            coasting = self.lifecycle.coasting(live, t_seconds)
            if coasting is not None:
                mean = np.where(coasting[:, None], mean, live.mean)
                cov = np.where(coasting[:, None, None], cov, live.cov)
            live.mean, live.cov = mean, cov
        for track in live.tracks:
            track.time_since_update += 1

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

        crowded: (N,) bool, see :meth:`app.track.lifecycle.Lifecycle.crowded`; features: (N, D) or None;
        embedded: (N,) bool, False where crop skipping left a detection unembedded (its track's gallery is then
        not updated).
        """
        cols = matches[:, 1]
        boxes, confs, classes = dets.xyxy[cols].tolist(), dets.conf[cols].tolist(), dets.cls[cols].tolist()
        crowded_at = crowded[cols].tolist()
        for k, row in enumerate(matches[:, 0].tolist()):
            feature = features[cols[k]] if features is not None and embedded[cols[k]] else None
            track = self._live.tracks[row]
            track.crowded |= crowded_at[k]
            confirmed_now = track.record_hit(
                frame_index,
                t,
                boxes[k],
                confs[k],
                classes[k],
                self.lifecycle.hits_to_confirm(track, self._frame_interval_s),
                feature,
                self.config.appearance.nn_budget,
            )
            if confirmed_now:
                track.track_id = self._next_id
                self._next_id += 1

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
        births = pairs(np.arange(len(self._live), len(self._live) + new.size), new)
        self._live.add([Track(self._next_serial + k) for k in range(new.size)], mean, cov, measurements[new])
        self._next_serial += new.size
        self._record_hits(births, dets, crowded, features, embedded, frame_index, t)
        return births

    def _retire_deleted(self) -> None:
        """Hand deleted tracks on to the finished ones (which keep those ever confirmed and, for the batch
        birth, the others as candidates) and drop them from the live set."""
        alive = np.fromiter((track.state != TrackState.DELETED for track in self._live.tracks), bool, len(self._live))
        if alive.all():
            return
        for track, keep in zip(self._live.tracks, alive.tolist()):
            if not keep:
                self._finished.end(track)
        self._live.keep(alive)

    def _frame_tracks(self, dets: Detections, hits: np.ndarray) -> FrameTracks:
        """The confirmed tracks among this frame's ``hits`` (H, 2) ``[track row, detection]``, by track_id."""
        cols, ids, classes = [], [], []
        for row, col in hits.tolist():
            track = self._live.tracks[row]
            if track.is_confirmed:
                cols.append(col)
                ids.append(track.track_id)
                classes.append(track.voted_class())
        order = np.argsort(ids)
        return FrameTracks(
            np.asarray(ids, np.int64)[order],
            dets.xyxy[np.asarray(cols, np.int64)[order]],
            dets.conf[np.asarray(cols, np.int64)[order]],
            np.asarray(classes, np.int64)[order],
        )
