"""Executors on this machine: inline in the driver, or a pool of worker processes."""

from __future__ import annotations

import multiprocessing
import os
import select
import signal
import threading
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace

from app.analytics.zones import CameraZones
from app.common.processes import pid_exists
from app.job.lifecycle import VideoOutcome
from app.job.worker import WorkerSettings, run_video_task
from app.values import Video, VideoStatus

_Task = tuple[Video, CameraZones | None, WorkerSettings]

MAX_ATTEMPTS = 3
"""Tries of a video whose worker process died (killed, out of memory) before it fails."""


class InlineExecutor:
    """Runs each task in the driver, one at a time (signals and progress bars act on it directly)."""

    capacity = 1

    def __init__(self) -> None:
        self._queue: deque[_Task] = deque()

    def submit(self, video: Video, zones: CameraZones | None, settings: WorkerSettings) -> None:
        self._queue.append((video, zones, settings))

    def wait_any(self) -> list[VideoOutcome]:
        return [run_video_task(*self._queue.popleft())]

    def close(self, cancel: bool = False) -> None:
        self._queue.clear()


def threads_per_worker(workers: int) -> int:
    """Torch threads for each of ``workers`` processes on this machine: workers x threads <= cores."""
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def _init_worker(threads: int, driver_pid: int) -> None:
    # Ctrl-C, and the SIGHUP of a closed terminal, reach the whole process group: the driver decides what stops,
    # workers just die with the pool.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    # Before torch is imported (by the first task that needs a model), so its OpenMP pool starts this size.
    os.environ["OMP_NUM_THREADS"] = str(threads)
    _exit_with(driver_pid)


def _exit_with(driver_pid: int) -> None:
    """End this worker as soon as the driver process ends, however it ends (SIGKILL, out of memory).

    A worker's parent is the forkserver, not the driver, and it holds the forkserver's and the resource
    tracker's pipes open: without this, a killed driver leaves them all running, holding its stdout. A pidfd
    becomes readable when the driver exits (Linux 5.3+); elsewhere the driver's pid is polled once a second.
    A shard half-written when this fires stays under its ``.tmp-`` name, which the next run removes.
    """
    try:
        watch = os.pidfd_open(driver_pid)
    except ProcessLookupError:
        os._exit(1)  # the driver died before this worker started
    except (AttributeError, OSError):
        watch = None

    def wait_for_driver() -> None:
        if watch is not None:
            select.select([watch], [], [])
        else:
            while pid_exists(driver_pid):
                time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=wait_for_driver, name="driver-watch", daemon=True).start()


class ProcessExecutor:
    """``workers`` local processes (forkserver: no inherited locks or DuckDB handles), each with
    ``cores // workers`` torch threads. A worker that dies breaks the pool; it is rebuilt and the videos it held
    are run again, up to :data:`MAX_ATTEMPTS` tries each."""

    def __init__(self, workers: int) -> None:
        self.capacity = workers
        self.threads = threads_per_worker(workers)
        self._futures: dict[Future, _Task] = {}
        self._attempts: dict[int, int] = {}
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        context = multiprocessing.get_context("forkserver")
        return ProcessPoolExecutor(
            self.capacity, mp_context=context, initializer=_init_worker, initargs=(self.threads, os.getpid())
        )

    def submit(self, video: Video, zones: CameraZones | None, settings: WorkerSettings) -> None:
        settings = replace(settings, torch_threads=self.threads, progress=False)
        tries = self._attempts.get(video.video_id, 0)
        try:
            future = self._pool.submit(run_video_task, video, zones, settings)
            tries += 1
        except BrokenProcessPool as exc:  # a worker died since the last wait_any, which rebuilds the pool: no try
            future = Future()
            future.set_exception(exc)
        self._attempts[video.video_id] = tries
        self._futures[future] = (video, zones, settings)

    def wait_any(self) -> list[VideoOutcome]:
        while True:
            done, _ = wait(list(self._futures), return_when=FIRST_COMPLETED)
            outcomes: list[VideoOutcome] = []
            lost: list[_Task] = []
            for future in done:
                task = self._futures.pop(future)
                try:
                    outcomes.append(future.result())
                except BrokenProcessPool:
                    lost.append(task)
            if lost:
                # A dead worker fails every future of its pool: run them all again on a new pool.
                lost.extend(self._futures.values())
                self._futures.clear()
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()
                for video, zones, settings in lost:
                    if self._attempts[video.video_id] >= MAX_ATTEMPTS:
                        error = f"{video.path}: its worker process died {MAX_ATTEMPTS} times"
                        outcomes.append(VideoOutcome(video, VideoStatus.FAILED, error=error))
                    else:
                        self.submit(video, zones, settings)
            if outcomes:
                return outcomes

    def close(self, cancel: bool = False) -> None:
        if cancel:
            for process in list(getattr(self._pool, "_processes", {}).values()):
                process.terminate()
        self._pool.shutdown(wait=not cancel, cancel_futures=True)
