"""SIGINT, SIGTERM and SIGHUP during a batch run: the first stops the run after the current video, the second
aborts it.

A nightly run is stopped by Ctrl-C, ``kill``, ``systemctl stop``, a shutdown, or its terminal or ssh session
closing (SIGHUP, left alone when the run ignores it, as under ``nohup``). Stopping between videos loses
nothing, so the first signal only asks the run to stop once the current video is stored. A second signal aborts
the current video: :class:`RunAborted` is raised in the main thread, the job gives up the video's claim and
nothing of it stays behind. While a database transaction is being written the abort waits for it to end
(:meth:`Interrupts.shielded`), so the job always knows whether the video got stored; a transaction is atomic
anyway, and a SIGKILL, which cannot be caught, is cleaned up by the next run.

Python runs a signal handler wherever the main thread is, and an exception raised in a finaliser (a ``__del__``,
a weakref callback) is printed and dropped: the video then went on and was stored, although the run had said
"nothing of it will be stored" (seen in CI, in a weakref callback). So the abort stands until the job says it
got it (:meth:`Interrupts.received`): one that Python reports as dropped (:data:`sys.unraisablehook`) is raised
again a moment later, and :meth:`Interrupts.check`, which the job calls before it stores a video, raises it too.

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

import _thread
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

from app.common.progress import log_line

HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

RAISE_AGAIN_AFTER_S = 0.05
"""How long after a finaliser dropped the abort it is raised again (in whatever the main thread does then)."""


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
        self._received = False
        self._dropped = False
        """A finaliser dropped the abort: the next call of the handler (sent by :meth:`_raise_again`) raises it."""
        self._shield_depth = 0
        self._previous: dict[int, Any] = {}
        self._previous_hook: Callable[[Any], object] | None = None
        self._lock = threading.Lock()
        self._done = threading.Event()
        """Set once the abort needs no raising again: the job got it, or the block is left."""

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
            self._previous_hook, sys.unraisablehook = sys.unraisablehook, self._unraisable
        return self

    def __exit__(self, *exc: object) -> None:
        with self._lock:  # no abort is raised again once the handlers are gone
            self._done.set()
            for signum, handler in self._previous.items():
                signal.signal(signum, handler)
            self._previous.clear()
            if self._previous_hook is not None:
                sys.unraisablehook, self._previous_hook = self._previous_hook, None

    @property
    def _unreceived(self) -> bool:
        """An abort the job has not got yet: dropped by a finaliser, or held back by a shield."""
        return self._aborting and not self._received

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        if self._dropped:  # the abort a finaliser dropped, sent again (or a signal that came first)
            self._dropped = False
            if self._unreceived and not self._shield_depth:
                raise RunAborted(self.signum or signum)
            return  # held by a shield, then raised by check(), or the job got it meanwhile
        if self.signum is None:
            self.signum = signum
            self._log(f"{name}: stopping after the current video (send it again to abort the video now)")
            return
        if self._aborting:
            self._log(f"{name}: already aborting, cleaning up the current video")
            return
        self._aborting = True
        if self._shield_depth:  # checked when the write is over
            self._log(
                f"{name}: aborting the current video once the database write in progress ends "
                "(a video it stores stays stored)"
            )
            return
        self._log(f"{name}: aborting the current video; nothing of it will be stored")
        raise RunAborted(self.signum)

    def received(self) -> None:
        """The job got the abort (it caught :class:`RunAborted`), or has nothing left to abort: nothing raises it
        again, and a further signal only says so."""
        self._received = True
        self._done.set()

    def _unraisable(self, unraisable: Any) -> None:
        """Python's hook for an exception it cannot raise, one from a finaliser: the abort is raised again a moment
        later (:meth:`_raise_again`). Anything else goes to the hook there was before."""
        if isinstance(unraisable.exc_value, RunAborted):
            self._dropped = True
            # not threading.Thread: its start() waits, and the handler would run here, inside this hook
            _thread.start_new_thread(self._raise_again, ())
            return
        assert self._previous_hook is not None
        self._previous_hook(unraisable)

    def _raise_again(self) -> None:
        """After :data:`RAISE_AGAIN_AFTER_S`, have the main thread call the handler (sent from the main thread, it
        would run at once, in the finaliser's hook), unless the job got the abort or the handlers are gone."""
        if self._done.wait(RAISE_AGAIN_AFTER_S):
            return
        with self._lock:
            if self._dropped and self._unreceived and self._previous and not self._done.is_set():
                signum = self.signum if self.signum in self._previous else next(iter(self._previous))
                _thread.interrupt_main(signal.Signals(signum))

    @contextmanager
    def shielded(self) -> Iterator[None]:
        """Hold an abort back until the block (a database transaction) is over; :meth:`check` raises it."""
        self._shield_depth += 1
        try:
            yield
        finally:
            self._shield_depth -= 1

    def check(self) -> None:
        """Raise :class:`RunAborted` if an abort came that the job has not got: one held back by a shielded
        block, or one a finaliser dropped."""
        if self._unreceived and not self._shield_depth:
            raise RunAborted(self.signum or signal.SIGINT)
