"""SIGINT, SIGTERM and SIGHUP during a batch run: the first stops the run after the current video, the second
aborts it.

A nightly run is stopped by Ctrl-C, ``kill``, ``systemctl stop``, a shutdown, or its terminal or ssh session
closing (SIGHUP, left alone when the run ignores it, as under ``nohup``). Stopping between videos loses
nothing, so the first signal only asks the run to stop once the current video is stored. A second signal aborts
the current video: :class:`RunAborted` is raised in the main thread, the job gives up the video's claim and
nothing of it stays behind. While a database transaction is being written the abort waits for it to end
(:meth:`Interrupts.shielded`), so the job always knows whether the video got stored; a transaction is atomic
anyway, and a SIGKILL, which cannot be caught, is cleaned up by the next run.

Example::

    with Interrupts(log) as interrupts:
        for video in videos:
            if interrupts.stop_requested:
                break
            ...                              # a second signal raises RunAborted here
            with interrupts.shielded():
                db.run(results.write_video_result, ...)   # ... but not in here
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

from app.common.progress import log_line

HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class RunAborted(BaseException):
    """Raised by the second signal. A BaseException, like KeyboardInterrupt, so ``except Exception`` lets it by.

    ``signum`` is the first signal received: the run exits with ``128 + signum`` (130 for SIGINT, 143 for
    SIGTERM), as a shell reports a process ended by that signal.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(f"aborted by {signal.Signals(signum).name}")
        self.signum = signum


class Interrupts:
    """Installs the two-step SIGINT/SIGTERM handling for the duration of a ``with`` block.

    Outside the main thread, where Python cannot install handlers, it installs nothing and Ctrl-C arrives as
    KeyboardInterrupt as usual.
    """

    def __init__(self, log: Callable[[str], None] = log_line) -> None:
        self.signum: int | None = None
        """The first signal received, None while none was."""
        self._log = log
        self._aborting = False
        self._shield_depth = 0
        self._abort_pending = False
        self._previous: dict[int, Any] = {}

    @property
    def stop_requested(self) -> bool:
        """True once a signal arrived: start no new video."""
        return self.signum is not None

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():
            for signum in HANDLED_SIGNALS:
                if signum == signal.SIGHUP and signal.getsignal(signum) == signal.SIG_IGN:
                    continue  # started under nohup: a closed terminal is no reason to stop
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        if self.signum is None:
            self.signum = signum
            self._log(f"{name}: stopping after the current video (send it again to abort the video now)")
            return
        if self._aborting:
            self._log(f"{name}: already aborting, cleaning up the current video")
            return
        self._aborting = True
        self._log(f"{name}: aborting the current video; nothing of it will be stored")
        if self._shield_depth:
            self._abort_pending = True
            return
        raise RunAborted(self.signum)

    @contextmanager
    def shielded(self) -> Iterator[None]:
        """Hold an abort back until the block (a database transaction) is over; :meth:`check` raises it."""
        self._shield_depth += 1
        try:
            yield
        finally:
            self._shield_depth -= 1

    def check(self) -> None:
        """Raise :class:`RunAborted` if a second signal arrived during a shielded block."""
        if self._abort_pending and not self._shield_depth:
            self._abort_pending = False
            raise RunAborted(self.signum or signal.SIGINT)
