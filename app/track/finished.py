"""What becomes of a video's tracks once they end: handed on as they are, or refined in windows.

Without refinement (``[tracker] refine = false``, the paper) a track that ends is final: its points and its
own summary row are handed on. With it, ended tracks wait until nothing still to come can change them
(:func:`app.track.refine.closed_fragments`), are then linked and gap-filled (:func:`app.track.refine.refine_tracks`)
and handed on; with the batch birth (``rescue_min_hits`` > 0) tracks that die unconfirmed wait too, as
candidates. Settings: :class:`app.config.RefinementConfig`.
"""

from __future__ import annotations

import numpy as np

from app.config import RefinementConfig
from app.track.appearance import mean_feature
from app.track.refine import (
    FragmentFeatures,
    closed_fragments,
    number_born_chains,
    refine_tracks,
    without_duplicates,
)
from app.track.track import Track
from app.values import TrackPoints, TrackSummary


class FinishedTracks:
    """The ended tracks of one video until they are final, and the final points until they are drained.

    max_cosine_distance: the appearance gate of the linking when the tracks carry appearance features, None
    for motion only.
    """

    def __init__(self, config: RefinementConfig, max_cosine_distance: float | None) -> None:
        self.config = config
        self._waiting: list[TrackPoints] = []  # ended, not yet refined (candidates: id -serial)
        self._rows: list[tuple] = []  # without refinement: the summary rows of the ended tracks
        self._features = None if max_cosine_distance is None else FragmentFeatures({}, max_cosine_distance)
        self._ready: list[TrackPoints] = []  # final points, for drain()
        self._born: list[TrackPoints] = []  # chains born in batch, numbered when the video ends
        self._window_start_s: float | None = None
        self._processed_frames: list[int] = []
        self._processed_t: list[float] = []

    @property
    def held_points(self) -> int:
        """Points held for ended tracks: not yet final, or final but not drained."""
        return sum(len(p) for p in [*self._waiting, *self._ready, *self._born])

    def note_frame(self, frame_index: int, t_seconds: float) -> None:
        """Remember a processed frame: the refinement fills gaps at the frames the tracker saw."""
        if self.config.enabled:
            self._processed_frames.append(frame_index)
            self._processed_t.append(t_seconds)

    def end(self, track: Track) -> None:
        """Take over a deleted ``track``: one that was confirmed, or, for the batch birth, a candidate."""
        if track.track_id == 0:
            if self.config.rescues and track.hits:
                candidate = track.points()
                candidate.track_id[:] = -track.serial
                self._waiting.append(candidate)
            return
        self._waiting.append(track.points())
        if not self.config.enabled:  # the refinement's summary comes from its points
            self._rows.append(track.summary_row())
        feature = mean_feature(track)
        if self._features is not None and feature is not None:
            self._features.by_track[track.track_id] = feature

    def after_frame(self, t_seconds: float, live: list[Track]) -> None:
        """Close a window when ``refine_window_s`` of video passed since the last one; live: the live tracks."""
        if self._window_start_s is None:
            self._window_start_s = t_seconds
        elif t_seconds - self._window_start_s >= self.config.window_s:
            self._end_window(t_seconds, live)
            self._window_start_s = t_seconds

    def drain(self) -> tuple[TrackPoints, TrackSummary]:
        """The tracks that became final since the last call (sorted by track_id, frame) and their summary."""
        if not self._ready:
            return TrackPoints.empty(), TrackSummary.from_rows([])
        points = TrackPoints.concatenate(self._ready)
        self._ready = []
        return points, self._summary_of(points)

    def finish(self, next_id: int) -> tuple[TrackPoints, TrackSummary]:
        """Every ended track made final (chains born in batch numbered from ``next_id`` on), less what
        :meth:`drain` already handed out. Call once the live tracks have all ended."""
        self._end_window(None, [])
        if self._born:
            self._ready.append(number_born_chains(TrackPoints.concatenate(self._born), next_id))
        return self.drain()

    def _summary_of(self, points: TrackPoints) -> TrackSummary:
        """The summary of final ``points``: from the refined points, or (no refinement) the tracks' own rows."""
        if self.config.enabled:
            return TrackSummary.from_points(points)
        ids = set(points.track_id.tolist())
        rows = [row for row in self._rows if row[0] in ids]
        self._rows = [row for row in self._rows if row[0] not in ids]
        return TrackSummary.from_rows(rows)

    def _end_window(self, now_t: float | None, live: list[Track]) -> None:
        """Refine the ended tracks nothing after ``now_t`` can change (all of them when None, the video's end)
        and move them to the final points; see the windows of :mod:`app.track.refine`."""
        if not self._waiting:
            return
        finished = TrackPoints.concatenate(self._waiting)
        if not self.config.enabled:
            self._ready.append(finished)
            self._waiting = []
            return
        config = self.config
        if now_t is None:
            closed = np.ones(len(finished), bool)
        else:
            seen = [track for track in live if track.hits]
            start = np.array([track.first_seen_s for track in seen], np.float64)
            last = np.array([track.last_seen_s for track in seen], np.float64)
            tentative = np.array([not track.is_confirmed for track in seen], bool)
            if config.rescue_min_hits > 0:  # drop what is already known to be a duplicate: less to carry
                confirmed = [track.points() for track in seen if track.is_confirmed]
                finished = without_duplicates(finished, TrackPoints.concatenate(confirmed))
            else:  # a tentative track that dies is dropped: it is no one's duplicate
                tentative[:] = False
            ids = closed_fragments(finished, now_t, start, last, start[tentative], config, self._features)
            closed = np.isin(finished.track_id, ids)
        self._waiting = [finished.select(~closed)] if not closed.all() else []
        refined = refine_tracks(
            finished.select(closed) if not closed.all() else finished,
            np.asarray(self._processed_frames, np.int64),
            np.asarray(self._processed_t, np.float64),
            config,
            self._features,
            number_born=False,
        )
        born = refined.track_id < 0
        if born.any():
            self._born.append(refined.select(born))
            refined = refined.select(~born)
        if len(refined):
            self._ready.append(refined)
        if self._features is not None:
            for track_id in finished.track_id[closed].tolist():
                self._features.by_track.pop(track_id, None)
        self._forget_processed_frames(live)

    def _forget_processed_frames(self, live: list[Track]) -> None:
        """Drop the processed frames before every point still to be refined (they fill no gap any more)."""
        starts = [track.first_seen_s for track in live if track.hits]
        starts += [float(p.t_seconds.min()) for p in self._waiting if len(p)]
        keep_from = min(starts, default=self._processed_t[-1] if self._processed_t else 0.0)
        k = int(np.searchsorted(np.asarray(self._processed_t), keep_from, side="left"))
        del self._processed_frames[:k], self._processed_t[:k]
