"""Progress on stderr: bars on a terminal, plain lines anywhere else (cron, systemd, a log file).

A bar redraws itself with carriage returns, which a log file keeps as fragments, one per redraw. So
:func:`progress` gives a tqdm bar only when stderr is a terminal; otherwise a :class:`LineProgress`, which prints
a whole line (no carriage return) at most once every :data:`EVERY_S` seconds, so a short video adds no line and a
long one one a minute. The job prints the line that starts a video and the one that ends it (status, frames,
tracks, seconds) itself, in :mod:`app.job.driver`.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

EVERY_S = 60.0
"""Seconds between two progress lines of one bar without a terminal."""


def log_line(message: str, stream: TextIO | None = None) -> None:
    """``message`` as a line on stderr (or ``stream``). A log that can no longer be written (its pipe closed: a
    ``| head``, a killed wrapper) loses the line, not the job: the work it reports on goes on."""
    try:
        print(message, file=stream or sys.stderr, flush=True)
    except (BrokenPipeError, OSError, ValueError):  # ValueError: the stream was closed
        pass


def stderr_is_terminal() -> bool:
    """Whether stderr is an interactive terminal (where bars can redraw in place)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced by an object without isatty, or closed
        return False


class LineProgress:
    """What a bar tells, as a line every ``every_s`` seconds: ``c010.mp4: 41% (400/984 frames) after 62 s,
    6.5 frames/s``. Same calls as the tqdm bars it replaces (``update``, ``close``)."""

    def __init__(
        self,
        total: int | None,
        desc: str,
        unit: str,
        stream: TextIO | None = None,
        every_s: float = EVERY_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total = total
        self.desc = desc
        self.unit = unit
        self.stream = stream
        self.every_s = every_s
        self.clock = clock
        self.n = 0
        self.started = self.last = clock()

    def update(self, n: int = 1) -> None:
        self.n += n
        now = self.clock()
        if now - self.last >= self.every_s:
            self.last = now
            log_line(self.line(now), self.stream)

    def line(self, now: float) -> str:
        elapsed = now - self.started
        done = f"{self.n}/{self.total} {self.unit}s" if self.total else f"{self.n} {self.unit}s"
        share = f"{100 * self.n / self.total:.0f}% ({done})" if self.total else done
        rate = f", {self.n / elapsed:.1f} {self.unit}s/s" if elapsed > 0 else ""
        return f"{self.desc}: {share} after {elapsed:.0f} s{rate}"

    def close(self) -> None:
        """Nothing to clear: the caller says how the work ended."""


def progress(total: int | None, desc: str, unit: str, enabled: bool, leave: bool = True) -> Any:
    """A progress bar for ``total`` items of ``unit``: tqdm on a terminal, :class:`LineProgress` elsewhere, one
    that prints nothing when not ``enabled``."""
    if not enabled:
        return LineProgress(total, desc, unit, every_s=math.inf)
    if not stderr_is_terminal():
        return LineProgress(total, desc, unit)
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, leave=leave)
