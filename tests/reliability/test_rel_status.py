"""The manifest as an operator sees it: done, failed with reasons, pending (files under the job's input
folders the database does not know yet), and the runs, including interrupted ones."""

from __future__ import annotations

import json
import shutil

import pytest
from rel_support import Archive, run_cli

from app.config import load_job
from app.job.status import job_status


@pytest.fixture
def half_done(archive, tmp_path):
    """Two clips processed (one good, one broken), then two more arrive: 1 done, 1 failed, 2 pending."""
    folder = Archive(tmp_path / "archive")
    shutil.copytree(archive.detections, folder.detections)
    shutil.copytree(archive.zones, folder.zones)
    folder.videos.mkdir()
    clips = archive.clips()
    shutil.copy(clips[0], folder.videos)
    (folder.videos / "broken.avi").write_bytes(b"not a video at all\n" * 10)
    shutil.copy(archive.detections / f"{clips[0].stem}.txt", folder.detections / "broken.txt")
    db = tmp_path / "traffic.duckdb"
    first = run_cli(folder.process_args(db))
    assert first.returncode == 1, first.stderr
    for clip in clips[1:3]:
        shutil.copy(clip, folder.videos)
    job = tmp_path / "job.toml"
    job.write_text(f'[input]\nfolders = ["{folder.videos}"]\n[output]\ndatabase = "{db}"\n')
    return folder, db, job, [folder.videos / clip.name for clip in clips[1:3]]


def test_job_status_counts_pending_done_and_failed_with_reasons(half_done):
    folder, db, job, arrived = half_done
    summary = job_status(load_job(job), [])
    assert summary["videos_by_status"] == {"done": 1, "processing": 0, "failed": 1}
    assert summary["pending"] == 2
    assert sorted(summary["pending_files"]) == sorted(str(p) for p in arrived)
    [failed] = summary["failed"]
    assert failed["path"].endswith("broken.avi") and "not a readable video" in failed["error"]
    assert [r["status"] for r in summary["runs"]] == ["failed"]
    assert job_status(load_job(None, {"output": {"database": str(db)}}), [])["pending"] is None  # no folders known


def test_db_status_prints_failures_with_their_reasons(half_done):
    _, db, _, _ = half_done
    shown = run_cli(["db", "status", "--db", str(db)])
    assert shown.returncode == 0, shown.stderr
    assert "done        1" in shown.stdout and "failed      1" in shown.stdout
    assert "broken.avi: " in shown.stdout and "not a readable video" in shown.stdout
    (failed_line,) = [line for line in shown.stdout.splitlines() if line.startswith("  failed: ")]
    assert failed_line.count("broken.avi") == 1, failed_line  # the path once, not again from the error
    as_json = json.loads(run_cli(["db", "status", "--db", str(db), "--json"]).stdout)
    assert as_json["videos_by_status"]["failed"] == 1


def test_db_status_with_the_job_shows_pending_files(half_done):
    _, db, job, _ = half_done
    shown = run_cli(["db", "status", "--job", str(job)])
    assert shown.returncode == 0, shown.stderr
    assert "pending     2" in shown.stdout


def test_db_status_before_the_first_run_lists_every_file_as_pending(half_done, tmp_path):
    """The operator's first check of a new job: no database yet is no error when the job names its folders."""
    folder, _, _, _ = half_done
    new_db = tmp_path / "new" / "traffic.duckdb"
    job = tmp_path / "first.toml"
    job.write_text(f'[input]\nfolders = ["{folder.videos}"]\n[output]\ndatabase = "{new_db}"\n')
    shown = run_cli(["db", "status", "--job", str(job)])
    assert shown.returncode == 0, shown.stderr
    assert shown.stdout.startswith(f"{new_db}: no database yet (the first `traffic-job process` creates it)")
    assert "pending     4" in shown.stdout and not new_db.parent.exists()
    bare = run_cli(["db", "status", "--db", str(new_db)])  # no folders to look in: nothing to say but that
    assert bare.returncode == 2 and "no such database" in bare.stderr
