"""Run an iterator in a background thread, a bounded number of items ahead of its consumer.

Decoding a frame (FFmpeg, in C) releases the GIL, so decoding the next frames overlaps the consumer's
detector and tracker work.

Example::

    for frame in prefetched(read_frames(path), depth=8):
        ...          # a ``break`` here stops and joins the decoding thread
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Generator, Iterator
from typing import TypeVar

T = TypeVar("T")

_END = object()
_POLL_S = 0.05
"""How often a producer blocked on a full queue checks whether the consumer has gone."""


class _Failure:
    """An exception raised by the source, carried through the queue to the consumer."""

    def __init__(self, exc: Exception) -> None:
        self.exc = exc


def prefetched(source: Iterator[T], depth: int, name: str = "prefetch") -> Generator[T, None, None]:
    """Yield the items of ``source`` in order while a daemon thread keeps up to ``depth`` of them ready.

    The thread starts on the first ``next``. An exception raised by ``source`` is re-raised to the consumer
    after the items produced before it. Closing the returned iterator (explicitly, or by dropping it after a
    ``break``) stops the thread, closes ``source`` in that thread (so a generator's ``finally`` runs and
    releases its file) and joins it.
    """
    if depth < 1:
        raise ValueError(f"prefetch depth must be >= 1, got {depth}")
    items: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(item: object) -> bool:
        # A bounded put that gives up once the consumer is gone, so the thread never blocks forever.
        while not stop.is_set():
            try:
                items.put(item, timeout=_POLL_S)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in source:
                if not put(item):
                    return
            put(_END)
        except Exception as exc:  # any failure is handed to the consumer, which re-raises it
            put(_Failure(exc))
        finally:
            close = getattr(source, "close", None)
            if close is not None:
                close()

    thread = threading.Thread(target=produce, name=name, daemon=True)

    def consume() -> Generator[T, None, None]:
        thread.start()
        try:
            while True:
                item = items.get()
                if item is _END:
                    return
                if isinstance(item, _Failure):
                    raise item.exc
                yield item
        finally:
            stop.set()
            thread.join()

    return consume()
