"""The Ray executor: one Ray task per video on a cluster, shards landing in a staging location every node sees.

Ray is imported here only, so traffic-job runs without it. A task reserves one CPU (and one GPU when the
detector runs on CUDA); Ray retries it up to :data:`MAX_RETRIES` times when its worker process or node dies,
and since a shard appears only once complete (written under a temporary name, then renamed), a retry never
meets half a result. Models stay loaded in each worker process between tasks (:mod:`app.job.worker`).

A cluster that loses its last node does not hang the run: Ray would keep the tasks pending for ever, so
:meth:`RayExecutor.wait_any` polls, and once no live node with a CPU has been seen for :data:`LOST_AFTER_S`
seconds it raises :class:`~app.errors.ClusterError`: the run stops, and the driver gives the claims of the videos
in flight back for the next run (which also ingests any shard the lost tasks still wrote).
"""

from __future__ import annotations

import time
from dataclasses import replace

from app.analytics.zones import CameraZones
from app.errors import ClusterError, ConfigError
from app.job.lifecycle import VideoOutcome
from app.job.worker import WorkerSettings, run_video_task
from app.values import Video, VideoStatus

MAX_RETRIES = 3
POLL_S = 5.0
"""How long one ``ray.wait`` blocks before the executor looks at the cluster's nodes."""
LOST_AFTER_S = 120.0
"""How long the cluster may show no live node with a CPU before the run stops."""


def import_ray():
    try:
        import ray
    except ImportError:
        raise ConfigError("--executor ray needs Ray: pip install 'traffic-job[ray]'") from None
    return ray


class RayExecutor:
    """Videos as Ray tasks; ``workers`` bounds the tasks in flight (None: twice the cluster's CPUs, so each
    CPU has its next video queued while the driver ingests)."""

    def __init__(self, address: str | None, workers: int | None, uses_gpu: bool) -> None:
        ray = import_ray()
        self._ray = ray
        self._own_cluster = False
        if not ray.is_initialized():
            if address is None:
                # A one-machine cluster of our own, reachable on loopback only.
                ray.init(include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False)
                self._own_cluster = True
            else:
                try:
                    ray.init(address=address, log_to_driver=False)
                except (ConnectionError, RuntimeError, ValueError) as exc:
                    raise ConfigError(f"--address {address}: cannot connect to the Ray cluster: {exc}") from None
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.capacity = workers or 2 * cpus
        self._remote = ray.remote(run_video_task).options(
            num_cpus=1, num_gpus=1 if uses_gpu else 0, max_retries=MAX_RETRIES, retry_exceptions=False
        )
        self._refs: dict = {}

    def submit(self, video: Video, zones: CameraZones | None, settings: WorkerSettings) -> None:
        ref = self._remote.remote(video, zones, replace(settings, torch_threads=1, progress=False))
        self._refs[ref] = video

    def wait_any(self) -> list[VideoOutcome]:
        ray = self._ray
        lost_since: float | None = None
        while True:
            done, _ = ray.wait(list(self._refs), num_returns=1, timeout=POLL_S)
            if done:
                break
            if self._has_live_node():
                lost_since = None
                continue
            now = time.monotonic()
            lost_since = now if lost_since is None else lost_since
            if now - lost_since >= LOST_AFTER_S:
                self._refs.clear()  # nothing left to cancel on a cluster that is gone
                raise ClusterError(f"the Ray cluster has had no live node with a CPU for {LOST_AFTER_S:.0f} s")
        rest = [r for r in self._refs if r not in done]
        more = ray.wait(rest, num_returns=len(rest), timeout=0)[0] if rest else []
        outcomes = []
        for ref in [*done, *more]:
            video = self._refs.pop(ref)
            try:
                outcomes.append(ray.get(ref))
            except ray.exceptions.RayError as exc:
                # Retries used up (the worker kept dying), or the cluster lost the task.
                first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                error = f"{video.path}: Ray task failed: {first_line}"
                outcomes.append(VideoOutcome(video, VideoStatus.FAILED, error=error))
        return outcomes

    def _has_live_node(self) -> bool:
        try:
            nodes = self._ray.nodes()
        except Exception:  # noqa: BLE001 - an unreachable control store counts as no node
            return False
        return any(node.get("Alive") and node.get("Resources", {}).get("CPU", 0) > 0 for node in nodes)

    def close(self, cancel: bool = False) -> None:
        if cancel:
            for ref in self._refs:
                self._ray.cancel(ref, force=True)
        self._refs.clear()
        if self._own_cluster:
            self._ray.shutdown()
