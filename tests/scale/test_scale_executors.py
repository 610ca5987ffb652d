"""Every executor gives the serial run's database, table by table; killed workers and drivers lose nothing."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path

import pyarrow as pa
import pytest
from rel_support import Archive, assert_no_half_written_video, snapshot

import app.job.executors.local as local_executors
from app.common.files import file_sha256
from app.config import ScaleConfig, load_job
from app.errors import ClusterError, ConfigError
from app.job.driver import process_videos
from app.job.executors.local import ProcessExecutor
from app.job.lifecycle import VideoOutcome
from app.job.shards import read_shard, remove_stale_temporaries, shard_name, write_shard
from app.job.worker import WorkerSettings, run_video_task
from app.values import Video, video_id_for

SESSION_SCRIPT = Path(__file__).with_name("scale_ray_session.py")


def _config(archive: Archive, db: Path):
    overrides = {
        "output": {"database": str(db), "zones": str(archive.zones)},
        "detector": {"detections_dir": str(archive.detections)},
    }
    return load_job(None, overrides)


def _run(archive: Archive, db: Path, scale: ScaleConfig | None = None):
    config = replace(_config(archive, db), scale=scale or ScaleConfig())
    return process_videos(config, [archive.videos], ["test"], progress=False)


@pytest.fixture(scope="module")
def serial(scale_archive: Archive, tmp_path_factory) -> dict:
    db = tmp_path_factory.mktemp("serial") / "serial.duckdb"
    report = _run(scale_archive, db)
    assert report.exit_code == 0 and report.count("done") == 4
    return snapshot(db)


def test_two_local_workers_store_what_a_serial_run_stores(scale_archive, serial, tmp_path):
    db = tmp_path / "w2.duckdb"
    report = _run(scale_archive, db, ScaleConfig(workers=2))
    assert report.exit_code == 0 and report.count("done") == 4
    assert snapshot(db) == serial
    assert not Path(f"{db.resolve()}.staging").exists()  # every shard ingested and removed


def test_driver_killed_after_shards_landed_resumes_from_them_without_recomputing(
    scale_archive, serial, tmp_path, monkeypatch
):
    """Shards a dead driver's workers finished are ingested by the next run; only the rest is computed."""
    db = tmp_path / "resume.duckdb"
    staging = tmp_path / "staging"
    config = _config(scale_archive, db)
    # What the killed run left: two finished shards (computed with this config, for these files).
    from app.camera_file import find_camera_zones, zones_hash
    from app.job.plan import discover_videos, identified, plan_videos

    planned, _ = plan_videos(config, discover_videos([scale_archive.videos], config.inputs.patterns, False))
    for item in planned[:2]:
        sha = file_sha256(item.path)
        model = file_sha256(scale_archive.detections / f"{item.path.stem}.txt")
        zones = find_camera_zones(config.zones_dir, item.camera_id)
        video = identified(
            item, sha, config.tracking_hash(), model, analytics_hash=config.analytics.rows_hash(zones_hash(zones))
        )
        outcome = run_video_task(video, zones, WorkerSettings(config, str(staging)))
        assert outcome.status == "done" and read_shard(str(staging), video) is not None
    landed = sorted(p.name for p in staging.iterdir())
    assert len(landed) == 2

    computed = []

    def counting(video, zones, settings):
        computed.append(video.path.name)
        return run_video_task(video, zones, settings)

    monkeypatch.setattr(local_executors, "run_video_task", counting)
    report = _run(scale_archive, db, ScaleConfig(staging=str(staging)))
    assert report.exit_code == 0 and report.count("done") == 4
    resumed = sorted(o.video.path.name for o in report.outcomes if o.resumed)
    assert resumed == sorted(p.path.name for p in planned[:2])
    assert sorted(computed) == sorted(p.path.name for p in planned[2:])  # the landed two were not recomputed
    assert snapshot(db) == serial
    assert not staging.exists() or not any(staging.iterdir())


def test_a_shard_of_another_config_or_a_torn_one_is_not_used(tmp_path):
    video = Video(Path("/videos/a.mp4"), sha256="a" * 64, config_hash="b" * 64, model_sha256="c" * 64)
    table = pa.table({"video_id": [video_id_for("a" * 64)], "track_id": [1]})
    write_shard(str(tmp_path), replace(video, frames_decoded=1), {"tracks": table})
    assert read_shard(str(tmp_path), video)[1]["tracks"].num_rows == 1
    assert read_shard(str(tmp_path), replace(video, config_hash="d" * 64)) is None
    assert read_shard(str(tmp_path), replace(video, analytics_hash="e" * 64)) is None
    name = shard_name(video)
    (tmp_path / name / "tracks.parquet").write_bytes(b"torn")
    assert read_shard(str(tmp_path), video) is None and not (tmp_path / name).exists()
    dead = tmp_path / f".tmp-{name}-node-7-4242-abcd1234"
    live = tmp_path / f".tmp-{name}-node-7-4343-abcd1234"
    dead.mkdir(), live.mkdir()
    assert remove_stale_temporaries(str(tmp_path), lambda pid, host: host != "node-7" or pid != 4242) == 1
    assert not dead.exists() and live.exists()


def test_ray_executor_without_ray_is_a_one_line_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    from app.job.executors.ray_executor import RayExecutor

    with pytest.raises(ConfigError, match=r"pip install 'traffic-job\[ray\]'"):
        RayExecutor(None, None, False)


class _ClusterThatDies:
    """Stands in for the ``ray`` module: tasks are accepted, but no task ever finishes, and after ``live_polls``
    polls the cluster's only node is dead."""

    class exceptions:  # noqa: N801 - the attribute name of the ray module
        RayError = RuntimeError

    def __init__(self, live_polls: int) -> None:
        self.live_polls = live_polls
        self.polls = 0
        self.submitted: list = []

    def is_initialized(self) -> bool:
        return True

    def cluster_resources(self) -> dict:
        return {"CPU": 2}

    def remote(self, function):
        cluster = self

        class Task:
            def options(self, **_):
                return self

            def remote(self, video, *_):
                cluster.submitted.append(video.path)
                return object()

        return Task()

    def wait(self, refs, num_returns, timeout=None):
        return [], refs

    def nodes(self) -> list[dict]:
        self.polls += 1
        return [{"Alive": self.polls <= self.live_polls, "Resources": {"CPU": 2.0}}]

    def cancel(self, ref, force=False) -> None:
        raise AssertionError("a lost cluster's tasks are not cancelled")


def test_a_ray_cluster_that_loses_its_last_node_stops_the_run_in_one_line_and_loses_nothing(
    scale_archive, serial, tmp_path, monkeypatch
):
    """Ray keeps tasks pending for ever when no node is left; the executor stops the run instead (it hung)."""
    from app.job.executors import ray_executor

    cluster = _ClusterThatDies(live_polls=3)
    monkeypatch.setitem(sys.modules, "ray", cluster)
    monkeypatch.setattr(ray_executor, "POLL_S", 0.0)
    monkeypatch.setattr(ray_executor, "LOST_AFTER_S", 0.05)
    db = tmp_path / "lost.duckdb"
    with pytest.raises(ClusterError, match=r"^the Ray cluster has had no live node with a CPU for 0 s$"):
        _run(scale_archive, db, ScaleConfig(executor="ray", address="127.0.0.1:6379"))
    assert cluster.polls > 3 and len(cluster.submitted) == 4  # it waited while the node lived
    assert_no_half_written_video(db)
    monkeypatch.undo()
    again = _run(scale_archive, db)
    assert again.exit_code == 0 and again.count("done") == 4
    assert snapshot(db) == serial


def test_bad_scale_settings_name_the_field(tmp_path):
    with pytest.raises(ConfigError, match="workers"):
        load_job(None, {"scale": {"workers": 0}})
    with pytest.raises(ConfigError, match="executor"):
        load_job(None, {"scale": {"executor": "dask"}})
    job = tmp_path / "job.toml"
    job.write_text('[scale]\naddress = "auto"\n')
    with pytest.raises(ConfigError, match=rf"^{job}: scale.address: only used with scale.executor = 'ray'$"):
        load_job(job)
    assert load_job(job, {"scale": {"executor": "ray"}}).scale.address == "auto"


# -- a real Ray cluster on loopback ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_runs(scale_archive: Archive, tmp_path_factory) -> dict:
    """One Ray head (in a network namespace of its own: loopback only) and two runs on it: a plain one, and
    one during which a worker process is SIGKILLed in the middle of a video."""
    pytest.importorskip("ray")
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        pytest.skip("needs unshare and ip to give Ray a loopback-only network namespace")
    probe = subprocess.run(["unshare", "--net", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot create a network namespace here: {probe.stderr.decode().strip()}")
    root = tmp_path_factory.mktemp("ray")
    spec = {
        "videos": str(scale_archive.videos),
        "zones": str(scale_archive.zones),
        "detections": str(scale_archive.detections),
        "scenarios": {
            "plain": {"db": str(root / "ray.duckdb"), "staging": str(root / "staging-plain")},
            "killed": {
                "db": str(root / "killed.duckdb"),
                "staging": str(root / "staging-killed"),
                "kill_worker_after_s": 0.05,
            },
        },
    }
    (root / "spec.json").write_text(json.dumps(spec))
    report_path = root / "report.json"
    command = f"ip link set lo up && exec {sys.executable} {SESSION_SCRIPT} {root / 'spec.json'} {report_path}"
    # The session's own watchdog ends it after 180 s with Ray's logs on stderr; this timeout is the backstop.
    try:
        done = subprocess.run(
            ["unshare", "--net", "--", "sh", "-c", command], capture_output=True, text=True, timeout=240
        )
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"the Ray session hung past its watchdog; its stderr ended:\n{(exc.stderr or b'')[-6000:]!r}")
    assert done.returncode == 0, done.stderr[-6000:]
    report = json.loads(report_path.read_text())
    report["root"] = root
    return report


def test_ray_cluster_listens_on_loopback_only(ray_runs):
    addresses = [line.split()[3] for line in ray_runs["listening"].splitlines() if line.strip()]
    assert addresses
    hosts = {a.rsplit(":", 1)[0] for a in addresses}
    assert hosts <= {"127.0.0.1", "0.0.0.0", "*", "[::]", "[::1]", "[::ffff:127.0.0.1]"}, hosts


def test_ray_executor_stores_what_a_serial_run_stores(ray_runs, serial):
    plain = ray_runs["scenarios"]["plain"]
    assert plain["exit_code"] == 0 and [o[1] for o in plain["outcomes"]] == ["done"] * 4
    assert snapshot(ray_runs["root"] / "ray.duckdb") == serial


def test_ray_worker_killed_mid_video_is_retried_and_nothing_is_lost(ray_runs, serial):
    killed = ray_runs["scenarios"]["killed"]
    assert killed["killed"], "no worker was caught running a video"
    assert killed["exit_code"] == 0 and [o[1] for o in killed["outcomes"]] == ["done"] * 4, killed["outcomes"]
    db = ray_runs["root"] / "killed.duckdb"
    assert_no_half_written_video(db)
    assert snapshot(db) == serial


class _BrokenPool:
    """A process pool one of whose workers died after the last wait: it refuses new work, as concurrent.futures'
    does."""

    def submit(self, *task):
        raise BrokenProcessPool("A child process terminated abruptly, the process pool is not usable anymore")

    def shutdown(self, wait=True, cancel_futures=False):
        pass


def test_a_pool_that_broke_between_two_videos_is_rebuilt_and_runs_the_next(monkeypatch, tmp_path):
    """A worker killed (the OOM killer) while the driver stored another video: the next submit met the broken
    pool and the whole run ended in a BrokenProcessPool traceback, instead of rebuilding it as wait_any does."""
    executor = ProcessExecutor(2)
    executor.close(cancel=True)
    executor._pool = _BrokenPool()
    monkeypatch.setattr(executor, "_new_pool", lambda: ThreadPoolExecutor(2))  # in this process: the fake task runs
    monkeypatch.setattr(local_executors, "run_video_task", lambda video, zones, settings: VideoOutcome(video, "done"))
    video = Video(Path("/videos/a.mp4"), sha256="a" * 64, video_id=video_id_for("a" * 64))
    executor.submit(video, None, WorkerSettings(load_job(None, {}), str(tmp_path)))
    assert [(o.video.video_id, o.status) for o in executor.wait_any()] == [(video.video_id, "done")]
    executor.close()
