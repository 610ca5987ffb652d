"""The lifecycle of tracks: when a tentative track is confirmed, how long a lost one lives, how far it coasts.

The paper's rules (DeepSORT): ``n_init`` hits in a row confirm a track, a tentative track dies at its first
miss, a confirmed one after ``max_age`` missed frames. The ``counting`` preset counts in seconds instead, so
that one setting holds at every sampling rate: ``confirm_s`` of hits confirm (unless the detections are
confident enough for ``n_init`` alone), a tentative track survives ``tentative_max_gap_s`` unseen, a confirmed
one ``max_age_s`` (``parked_max_age_s`` when it stood still), and a lost track's prediction stops after
``max_coast_s``. A track that was crowded by another detection needs ``crowded_n_init`` hits whatever the rest
says. Settings: :class:`app.config.LifecycleConfig`.
"""

from __future__ import annotations

import numpy as np

from app.config import LifecycleConfig
from app.track.track import LiveTracks, Track


class Lifecycle:
    """The lifecycle rules of :class:`app.config.LifecycleConfig` applied to a video's live tracks."""

    def __init__(self, config: LifecycleConfig) -> None:
        self.config = config

    def coasting(self, live: LiveTracks, t_seconds: float) -> np.ndarray | None:
        """(T,) bool: which live tracks' Kalman states are still extrapolated at ``t_seconds`` (unseen for at most
        ``max_coast_s``); None when every track is (no limit)."""
        if self.config.max_coast_s is None:
            return None
        unseen = t_seconds - np.fromiter((t.last_seen_s for t in live.tracks), float, len(live))
        return unseen <= self.config.max_coast_s + 1e-9

    def crowded(self, measurements: np.ndarray, high: np.ndarray) -> np.ndarray:
        """(N,) bool: whether another detection at or above ``min_conf`` (``high``, (N,) bool) has its centre
        within ``crowd_radius`` of each detection's box height (``crowded_n_init``); all False with the rule
        off. measurements: (N, 4) the detections' ``u, v, w|a, h``, whose centre and height it reads. A confirmed
        track may be marked too: nothing reads the mark once a track is confirmed."""
        config = self.config
        n = len(measurements)
        if config.crowded_n_init == 0 or n < 2:
            return np.zeros(n, bool)
        others = high.nonzero()[0]
        step = measurements[:, None, :2] - measurements[None, others, :2]
        distance = np.sqrt((step * step).sum(axis=2))
        height = np.maximum(measurements[:, 3], 1.0)
        near = (distance < config.crowd_radius * height[:, None]) & (others[None, :] != np.arange(n)[:, None])
        return np.asarray(near.any(axis=1))

    def hits_to_confirm(self, track: Track, frame_interval_s: float | None) -> int:
        """Hits that confirm ``track`` now: ``n_init``, or ``confirm_s`` worth of frames at the stream's rate
        (``frame_interval_s`` apart, None before the second frame; at least ``n_init``) unless its detections are
        confident enough for ``n_init`` alone, and never fewer than ``crowded_n_init`` once the track was
        crowded. ``n_init`` for a track already confirmed, where nothing reads it."""
        config = self.config
        if track.is_confirmed:
            return config.n_init
        least = max(config.n_init, config.crowded_n_init if track.crowded else 0)
        if config.confirm_s is None or frame_interval_s is None or track.hits == 0:
            return least
        if track.mean_conf() >= config.fast_confirm_conf:
            return least
        return max(least, int(np.ceil(config.confirm_s / frame_interval_s - 1e-9)))

    def mark_missed(self, live: LiveTracks, rows: np.ndarray, t_seconds: float) -> None:
        """Age the tracks at ``rows`` that no detection matched: in frames (``max_age``, paper) or in seconds
        (``max_age_s``), a track that stood still when last seen living up to ``parked_max_age_s``."""
        config = self.config
        for row in rows.tolist():
            track = live.tracks[row]
            if config.max_age_s is None:
                track.mark_missed(config.max_age)
                continue
            memory = config.max_age_s
            if config.parked_max_age_s > memory and track.is_confirmed:
                if track.speed(1.0) <= config.parked_speed:
                    memory = config.parked_max_age_s
            track.expire(t_seconds, config.tentative_max_gap_s, memory)
