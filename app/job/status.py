"""``traffic-job db status``: what a database holds, and which files of the job's folders it does not know yet."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from app.common.files import FileHashes
from app.common.processes import owner_alive
from app.config import JobConfig
from app.job.plan import discover_videos
from app.store import queries
from app.store.database import Database
from app.values import RunStatus


def job_status(config: JobConfig, paths: list[Path], max_pending: int = 20) -> dict[str, Any]:
    """What ``traffic-job db status`` shows: the database's summary and, when input folders are known (``paths``
    or the job's ``input.folders``), the files there that are not in the database yet.

    A file counts as known when a videos row has its path and size. A file under another path with the size of
    a stored video is hashed: when its content is stored (a copy, or a file moved after it was processed) it is
    listed under ``copies`` with the stored path and that video's status, as a run would find it, not as
    pending. Files are opened read-only. Before the first run (no database file yet) every file found is pending,
    and ``revision`` is None.
    """
    folders = list(paths) or list(config.inputs.folders)
    found = discover_videos(folders, config.inputs.patterns, config.inputs.recursive) if folders else []
    if folders and not config.database.exists():  # before the first run: every file found is pending
        pending = [str(path) for path in found]
        return {
            "revision": None, "videos_by_status": {}, "failed": [], "processing": [], "runs": [], "tracks": 0,
            "track_points": 0, "pruned": 0, "pending": len(pending), "pending_files": pending[:max_pending],
            "copies": [],
        }  # fmt: skip
    db = Database(config.database, lock_timeout_s=config.lock_timeout_s, read_only=True)
    summary = db.run(queries.status_summary)
    _mark_dead_owners(summary)
    summary["pending"] = None
    summary["pending_files"] = []
    summary["copies"] = []
    if folders:
        rows = db.run(queries.video_files)
        known = {(row["path"], row["size_bytes"]) for row in rows}
        by_size: dict[int, dict[str, dict[str, Any]]] = {}
        for row in rows:
            by_size.setdefault(row["size_bytes"], {})[row["sha256"]] = row
        hashes = FileHashes()
        pending = []
        for path in found:
            try:
                size = path.stat().st_size
            except OSError:
                continue
            if (str(path), size) in known:
                continue
            try:
                stored = by_size.get(size, {}).get(hashes.sha256(path)) if size in by_size else None
            except OSError:  # unreadable: a run could not skip it either, so it waits like any new file
                stored = None
            if stored is not None:
                summary["copies"].append({"path": str(path), "stored_as": stored["path"], "status": stored["status"]})
            else:
                pending.append(str(path))
        summary["pending"] = len(pending)
        summary["pending_files"] = pending[:max_pending]
    return summary


def _mark_dead_owners(summary: dict[str, Any]) -> None:
    """Give each running run and each video held in ``processing`` ``owner_alive``: False when the process that
    holds it is gone (killed, the machine restarted), which the next run cleans up; True when it may still run."""
    alive_of_run = {}
    for run in summary["runs"]:
        pid, host, token = run.pop("owner_pid"), run.pop("owner_host"), run.pop("owner_started")
        running = run["status"] == RunStatus.RUNNING and pid is not None
        run["owner_alive"] = running and owner_alive(int(pid), host or "", token)
        alive_of_run[run["run_id"]] = run["owner_alive"]
    for held in summary["processing"]:
        pid = held["owner_pid"]
        known = alive_of_run.get(held["run_id"])
        held["owner_alive"] = (
            known if known is not None else pid is not None and owner_alive(int(pid), held["owner_host"] or "")
        )
