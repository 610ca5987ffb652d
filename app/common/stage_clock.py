"""Seconds spent per stage of the job (decode, preprocess, detector, reid, ...), summed over calls.

    clock = StageClock()
    with clock("detector"):
        prediction = backend(batch)
    clock.seconds   # {"detector": 0.031}

The detector and the tracker each keep one; :func:`app.job.video_pipeline.analyse_video` reads them per video, and
``process --json`` reports the sum, so a run shows where its time went.
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager

STAGES = (
    "decode",
    "preprocess",
    "detector",
    "postprocess",
    "reid",
    "tracker",
    "classify",
    "analytics",
    "tables",
    "database",
)
"""The stages of a video in the order they run, as ``process`` reports them (``detect`` and ``track`` are
their sums: preprocess + detector + postprocess, and reid + tracker)."""


class StageClock:
    """Wall seconds per stage name, accumulated over every ``with clock(stage):`` block, from any thread (the
    detector's, run in several lanes at once, sums them)."""

    def __init__(self) -> None:
        self.seconds: defaultdict[str, float] = defaultdict(float)
        self._lock = threading.Lock()

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            elapsed = time.perf_counter() - start
            with self._lock:
                self.seconds[stage] += elapsed

    def snapshot(self) -> dict[str, float]:
        with self._lock:
            return dict(self.seconds)

    def since(self, snapshot: dict[str, float]) -> dict[str, float]:
        """Seconds per stage added after ``snapshot`` was taken."""
        return {stage: total - snapshot.get(stage, 0.0) for stage, total in self.seconds.items()}
