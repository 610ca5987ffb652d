"""Who owns a claim or a run: a pid that now belongs to another process is not the owner, and a run whose process
is gone is closed by the next one, however it died (before its first claim, between videos, on a held lock)."""

from __future__ import annotations

import hashlib
import os
import socket
import subprocess
import sys
from datetime import datetime

import pytest
from rel_support import query

from app.common.processes import owner_alive, process_token
from app.store import Database, manifest
from app.values import Video, video_id_for


def _video(owner_pid: int) -> Video:
    sha = hashlib.sha256(b"clip").hexdigest()
    return Video(
        video_id=video_id_for(sha),
        camera_id="c1",
        path="/videos/c1.mp4",
        sha256=sha,
        size_bytes=1,
        recorded_at=datetime(2024, 1, 1),
        start_source="filename",
        model_sha256="m",
        config_hash="c",
        owner_pid=owner_pid,
        owner_host=socket.gethostname(),
    )


@pytest.fixture
def db(tmp_path) -> Database:
    database = Database(tmp_path / "t.duckdb")
    database.ensure_schema()
    return database


@pytest.fixture
def bystander():
    """A live process that is no traffic-job run: what a dead run's pid may belong to after a reboot."""
    process = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    yield process.pid
    process.kill()
    process.wait()


def _dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


@pytest.mark.skipif(process_token(os.getpid()) is None, reason="no /proc process start times on this system")
def test_a_claim_whose_pid_now_belongs_to_another_process_is_taken_over(db, bystander):
    stale_token = "an-earlier-boot:12345"
    old_run = db.run(manifest.begin_run, ["process"], "{}", "0", (bystander, socket.gethostname(), stale_token))
    db.run(manifest.claim_video, _video(bystander), old_run, False, owner_alive)
    assert owner_alive(bystander, socket.gethostname())  # by pid alone it looks alive

    claim = db.run(manifest.claim_video, _video(os.getpid()), old_run + 1, False, owner_alive)
    assert claim[0] == "processing"  # not "busy" forever


def test_the_claims_of_a_live_owner_stay_busy(db, bystander):
    token = process_token(bystander)
    run = db.run(manifest.begin_run, ["process"], "{}", "0", (bystander, socket.gethostname(), token))
    db.run(manifest.claim_video, _video(bystander), run, False, owner_alive)
    assert db.run(manifest.claim_video, _video(os.getpid()), run + 1, False, owner_alive)[0] == "busy"
    assert db.run(manifest.cleanup_dead_runs, owner_alive) == []
    assert query(db.path, "SELECT status FROM runs") == [("running",)]


def test_runs_whose_process_died_without_a_claim_are_closed_on_start(db, bystander):
    host = socket.gethostname()
    dead = db.run(manifest.begin_run, ["process"], "{}", "0", (_dead_pid(), host, None))
    reused = db.run(manifest.begin_run, ["process"], "{}", "0", (bystander, host, "an-earlier-boot:1"))
    live = db.run(manifest.begin_run, ["process"], "{}", "0", (bystander, host, process_token(bystander)))
    elsewhere = db.run(manifest.begin_run, ["process"], "{}", "0", (1, "another-host", None))
    db.run(manifest.cleanup_dead_runs, owner_alive)
    status = dict(query(db.path, "SELECT run_id, status FROM runs"))
    expected_reused = "interrupted" if process_token(bystander) is not None else "running"
    assert status == {dead: "interrupted", reused: expected_reused, live: "running", elsewhere: "running"}
    assert query(db.path, "SELECT count(*) FROM runs WHERE status = 'interrupted' AND finished_at IS NULL") == [(0,)]
