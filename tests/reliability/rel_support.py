"""Helpers of the reliability tests: a tiny archive of generated clips, the real CLI in a subprocess, and
table-by-table checksums of a database.

Every test here drives ``traffic-job`` as its own process, as cron or systemd would, and judges the database
file afterwards with a separate read-only DuckDB connection.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

import duckdb

from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene

REPO = Path(__file__).resolve().parents[2]
TRAFFIC_JOB = Path(sys.executable).with_name("traffic-job")

RUN_SPECIFIC: dict[str, set[str] | None] = {
    "runs": None,  # the whole table: a killed or interrupted run is still a run, so the counts differ
    "videos": {"run_id", "processed_at", "owner_pid", "owner_host"},
    "cameras": {"updated_at"},
    "calibrations": {"updated_at"},
}
"""Columns left out when two databases are compared (None: the whole table). Everything else, in every table
and view, must be equal row for row."""

PER_VIDEO_TABLES = ("tracks", "track_points", "line_crossings", "zone_visits", "movements")


@dataclass(frozen=True)
class Archive:
    """A folder of clips with their detections and camera files: ``process VIDEOS --detections --zones``."""

    root: Path

    @property
    def videos(self) -> Path:
        return self.root / "videos"

    @property
    def detections(self) -> Path:
        return self.root / "det"

    @property
    def zones(self) -> Path:
        return self.root / "zones"

    def process_args(self, db: Path, *extra: str) -> list[str]:
        return [
            "process",
            str(self.videos),
            "--db",
            str(db),
            "--zones",
            str(self.zones),
            "--detections",
            str(self.detections),
            "--quiet",
            *extra,
        ]

    def clips(self) -> list[Path]:
        return sorted(self.videos.glob("*.avi"))


def make_archive(root: Path, cameras: dict[str, int], duration_s: float = 3.0, seed: int = 0) -> Archive:
    """Render ``cameras[name]`` clips per camera into ``root`` (each with its det file; one zones file a camera)."""
    archive = Archive(root)
    for folder in (archive.videos, archive.detections, archive.zones):
        folder.mkdir(parents=True, exist_ok=True)
    k = seed
    for camera, n in cameras.items():
        for i in range(n):
            scratch = root / "scratch"
            files = render_scene(
                SceneSpec(duration_s=duration_s, seed=k),
                scratch,
                camera=camera,
                start=datetime(2024, 1, 1, 8) + timedelta(minutes=5 * i),
            )
            shutil.move(str(files.video), archive.videos / files.video.name)
            noisy_detections(files.gt, archive.detections / f"{files.video.stem}.txt", seed=k)
            shutil.copy(files.zones, archive.zones / f"{camera}.yaml")
            shutil.rmtree(scratch)
            k += 1
    return archive


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str
    wall_s: float


def run_cli(args: list[str], timeout: float = 120.0, **popen) -> Result:
    """``traffic-job ARGS`` to the end, as its own process."""
    started = time.monotonic()
    done = subprocess.run([str(TRAFFIC_JOB), *args], capture_output=True, text=True, timeout=timeout, **popen)
    return Result(done.returncode, done.stdout, done.stderr, time.monotonic() - started)


def start_cli(args: list[str], **popen) -> subprocess.Popen:
    """``traffic-job ARGS`` started in the background (stderr piped, stdout to a pipe too)."""
    return subprocess.Popen(
        [str(TRAFFIC_JOB), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen
    )


def query(db: Path, sql: str, params: list | None = None, timeout: float = 30.0) -> list[tuple]:
    """Run one read-only query, retrying while a writer holds the file (what any reader has to do)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            connection = duckdb.connect(str(db), read_only=True)
        except duckdb.IOException as exc:
            if "lock" not in str(exc).lower() or time.monotonic() > deadline:
                raise
            time.sleep(0.02)
            continue
        try:
            return connection.execute(sql, params or []).fetchall()
        finally:
            connection.close()


def _relations(connection: duckdb.DuckDBPyConnection) -> list[str]:
    tables = [
        r[0]
        for r in connection.execute(
            "SELECT table_name FROM duckdb_tables() WHERE schema_name = 'main' ORDER BY 1"
        ).fetchall()
    ]
    views = [
        r[0]
        for r in connection.execute(
            "SELECT view_name FROM duckdb_views() WHERE schema_name = 'main' AND NOT internal ORDER BY 1"
        ).fetchall()
    ]
    return tables + views


def _columns(connection: duckdb.DuckDBPyConnection, relation: str) -> list[str]:
    rows = connection.execute(
        "SELECT column_name FROM information_schema.columns WHERE table_schema = 'main' AND table_name = ? "
        "ORDER BY ordinal_position",
        [relation],
    ).fetchall()
    return [r[0] for r in rows]


def _checksum(rows: list[tuple]) -> str:
    return hashlib.sha256(repr(rows).encode()).hexdigest()


def snapshot(db: Path) -> dict[str, tuple[int, str]]:
    """``{table or view: (rows, sha256 of its ordered content)}`` without the :data:`RUN_SPECIFIC` columns."""
    connection = _open_read_only(db)
    try:
        result = {}
        for relation in _relations(connection):
            excluded = RUN_SPECIFIC.get(relation, set())
            if excluded is None:
                continue
            columns = [c for c in _columns(connection, relation) if c not in excluded]
            select = ", ".join(f'"{c}"' for c in columns)
            rows = connection.execute(f"SELECT {select} FROM {relation} ORDER BY ALL").fetchall()
            result[relation] = (len(rows), _checksum(rows))
        return result
    finally:
        connection.close()


def per_video_snapshot(db: Path) -> dict[int, dict[str, str]]:
    """``{video_id: {table: checksum of that video's ordered rows}}`` over the per-video tables."""
    connection = _open_read_only(db)
    try:
        ids = [r[0] for r in connection.execute("SELECT video_id FROM videos ORDER BY 1").fetchall()]
        out: dict[int, dict[str, str]] = {v: {} for v in ids}
        for table in PER_VIDEO_TABLES:
            for video_id in ids:
                rows = connection.execute(
                    f"SELECT * FROM {table} WHERE video_id = ? ORDER BY ALL", [video_id]
                ).fetchall()
                out[video_id][table] = _checksum(rows)
        return out
    finally:
        connection.close()


def _open_read_only(db: Path, timeout: float = 30.0) -> duckdb.DuckDBPyConnection:
    deadline = time.monotonic() + timeout
    while True:
        try:
            return duckdb.connect(str(db), read_only=True)
        except duckdb.IOException as exc:
            if "lock" not in str(exc).lower() or time.monotonic() > deadline:
                raise
            time.sleep(0.02)


def assert_no_half_written_video(db: Path) -> None:
    """Rows only of done videos (or of a done video being reprocessed), and nothing left ``processing``."""
    connection = _open_read_only(db)
    try:
        for table in PER_VIDEO_TABLES:
            orphans = connection.execute(
                f"SELECT DISTINCT t.video_id, v.status FROM {table} t LEFT JOIN videos v USING (video_id) "
                "WHERE v.status IS DISTINCT FROM 'done'"
            ).fetchall()
            assert not orphans, f"{table} has rows of videos that are not done: {orphans}"
    finally:
        connection.close()


def wait_for(predicate, timeout: float, interval: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return False


def processing_rows(db: Path) -> int:
    """Videos claimed and not yet stored (0 while the file does not exist or has no schema yet)."""
    if not db.exists():
        return 0
    try:
        return query(db, "SELECT count(*) FROM videos WHERE status = 'processing'", timeout=5.0)[0][0]
    except duckdb.CatalogException:
        return 0


_PR_CAPBSET_DROP = 24
_CAP_DAC_OVERRIDE, _CAP_DAC_READ_SEARCH = 1, 2


def _drop_file_override() -> None:
    """In the child before exec: drop the capabilities that let root ignore file modes (the bounding set, so
    the exec'd program never gets them back)."""
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (_CAP_DAC_OVERRIDE, _CAP_DAC_READ_SEARCH):
        if libc.prctl(_PR_CAPBSET_DROP, cap, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), f"prctl(PR_CAPBSET_DROP, {cap})")


def unprivileged(probe_dir: Path) -> dict:
    """Popen arguments under which ``chmod 000`` really stops the CLI reading a file; {} when not root.

    Root reads any file whatever its mode, and CI runs tests as root. Running as another user would not do
    (the interpreter may live under /root), so the CLI stays root but without CAP_DAC_OVERRIDE and
    CAP_DAC_READ_SEARCH, which is what makes mode bits bind it. Raises RuntimeError when that is not possible
    here (no CAP_SETPCAP in a container, not Linux).
    """
    if os.geteuid() != 0:
        return {}
    locked = probe_dir / "probe-locked"
    locked.write_text("x")
    locked.chmod(0)
    try:
        probe = subprocess.run(
            [sys.executable, "-c", f"open({str(locked)!r}).read()"],
            preexec_fn=_drop_file_override,
            capture_output=True,
            text=True,
            timeout=60,
        )
    except (OSError, subprocess.SubprocessError) as exc:
        raise RuntimeError(f"cannot drop CAP_DAC_OVERRIDE for the CLI: {exc}") from exc
    finally:
        locked.unlink()
    if "PermissionError" not in probe.stderr:
        raise RuntimeError(f"root without CAP_DAC_OVERRIDE still reads a chmod 000 file: {probe.stderr[-200:]}")
    return {"preexec_fn": _drop_file_override}


def _cli_child(args: list[str], cwd: str, out_path: str, err_path: str) -> None:
    """Body of a forked CLI process: the console script's ``main`` with stdout/stderr sent to files."""
    import io

    from app.cli import main

    os.chdir(cwd)
    out = open(out_path, "w")
    err = open(err_path, "w")
    os.dup2(out.fileno(), 1)
    os.dup2(err.fileno(), 2)
    sys.stdout, sys.stderr = (
        io.TextIOWrapper(os.fdopen(1, "wb", closefd=False)),
        io.TextIOWrapper(os.fdopen(2, "wb", closefd=False)),
    )
    sys.argv = ["traffic-job", *args]
    code = 1
    try:
        main(args=list(args), prog_name="traffic-job")
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


class ForkedCli:
    """Runs ``traffic-job`` as separate processes forked from a server that imported the CLI once.

    Each run is a real process with its own exit code, stdout and stderr, like the console script (which calls
    ``app.cli:run``: ``main``, then a frozen heap at exit), minus the second of interpreter start and imports
    that 50 runs would cost.
    """

    def __init__(self) -> None:
        import multiprocessing

        self._context = multiprocessing.get_context("forkserver")
        self._context.set_forkserver_preload(["app.cli", "app.job.driver", "app.analytics.zones"])

    def run(self, args: list[str], cwd: Path, scratch: Path) -> Result:
        started = time.monotonic()
        out, err = scratch / "stdout.txt", scratch / "stderr.txt"
        process = self._context.Process(target=_cli_child, args=(list(args), str(cwd), str(out), str(err)))
        process.start()
        process.join(timeout=120)
        if process.exitcode is None:
            process.kill()
            raise TimeoutError(f"traffic-job {' '.join(args)} did not finish")
        return Result(process.exitcode, out.read_text(), err.read_text(), time.monotonic() - started)
