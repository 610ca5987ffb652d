"""Who computes the videos of a run: the driver itself, local worker processes, or a Ray cluster.

Every executor runs :func:`app.job.worker.run_video_task`, which turns one claimed video into a result
shard in staging (:mod:`app.job.shards`); the driver alone ingests shards into DuckDB, so the database holds
the same rows whatever computed them.
"""

from __future__ import annotations

from typing import Protocol

from app.analytics.zones import CameraZones
from app.config import ScaleConfig
from app.job.lifecycle import VideoOutcome
from app.job.worker import WorkerSettings
from app.values import Video


class Executor(Protocol):
    """What the driver needs of an executor (:class:`~app.job.executors.local.InlineExecutor`,
    :class:`~app.job.executors.local.ProcessExecutor`, :class:`~app.job.executors.ray_executor.RayExecutor`)."""

    capacity: int
    """Videos it can have in flight at once."""

    def submit(self, video: Video, zones: CameraZones | None, settings: WorkerSettings) -> None:
        """Start computing ``video`` (returns at once, or when ``wait_any`` runs it, for the inline executor)."""

    def wait_any(self) -> list[VideoOutcome]:
        """Block until at least one submitted video ends; their outcomes (``DONE`` with a shard, or ``FAILED``)."""

    def close(self, cancel: bool = False) -> None:
        """Release workers; ``cancel`` stops the tasks still running."""


def make_executor(scale: ScaleConfig, uses_gpu: bool) -> Executor:
    """The executor ``scale`` asks for (Ray imported only here, and only when asked for)."""
    if scale.executor == "ray":
        from app.job.executors.ray_executor import RayExecutor

        return RayExecutor(scale.address, scale.workers, uses_gpu)
    workers = scale.workers or 1
    if workers == 1:
        from app.job.executors.local import InlineExecutor

        return InlineExecutor()
    from app.job.executors.local import ProcessExecutor

    return ProcessExecutor(workers)
