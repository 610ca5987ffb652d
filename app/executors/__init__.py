"""Who computes the videos of a run: the driver itself, local worker processes, or a Ray cluster.

Every executor runs :func:`app.executors.task.run_video_task`, which turns one claimed video into a result
shard in staging (:mod:`app.store.shards`); the driver alone ingests shards into DuckDB, so the database holds
the same rows whatever computed them. An executor has a ``capacity`` (videos in flight), ``submit(task)``,
``wait_any()`` (blocks until at least one task ends, returns their :class:`TaskOutcome`) and ``close(cancel)``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from app.errors import ConfigError


@dataclass(frozen=True)
class ScaleConfig:
    """How a run spreads its videos; none of it changes a video's rows (not part of the processing hash)."""

    executor: str = "local"
    """``local`` (the driver, or ``workers`` local processes) or ``ray``."""
    workers: int | None = None
    """local: worker processes (None or 1: in the driver); ray: videos in flight (None: twice the cluster's CPUs)."""
    address: str | None = None
    """Ray cluster address (``auto``, ``HOST:PORT``, ``ray://HOST:10001``); None starts a local one."""
    staging: str | None = None
    """Folder or pyarrow filesystem URI for result shards, seen by every node; None: ``<database>.staging``."""

    def __post_init__(self) -> None:
        if self.executor not in ("local", "ray"):
            raise ConfigError(f"executor: {self.executor!r} is not one of local, ray")
        if self.workers is not None and self.workers < 1:
            raise ConfigError(f"workers: {self.workers} must be >= 1")
        if self.address is not None and self.executor != "ray":
            raise ConfigError("address: only used with --executor ray")


def make_executor(scale: ScaleConfig, uses_gpu: bool):
    """The executor ``scale`` asks for (Ray imported only here, and only when asked for)."""
    if scale.executor == "ray":
        from app.executors.ray_executor import RayExecutor

        return RayExecutor(scale.address, scale.workers, uses_gpu)
    if (scale.workers or 1) == 1:
        from app.executors.local import InlineExecutor

        return InlineExecutor()
    from app.executors.local import ProcessExecutor

    return ProcessExecutor(scale.workers)


def threads_per_worker(workers: int) -> int:
    """Torch threads for each of ``workers`` processes on this machine: workers x threads <= cores."""
    return max(1, (os.cpu_count() or 1) // max(1, workers))
