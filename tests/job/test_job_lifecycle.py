"""The video lifecycle's types: the shard manifest round trip and its refusals, the status strings the database
keeps, the stream facts travelling on their own, and the bar of at most three dataclasses describing a video."""

from __future__ import annotations

import ast
import json
from dataclasses import fields, replace
from datetime import datetime
from pathlib import Path

import pyarrow as pa
import pytest

from app.job.shards import Shard, ShardManifestError, read_shard, shard_name, write_shard
from app.store.manifest import video_row
from app.values import STREAM_FACTS, Video, VideoStatus, video_id_for

APP = Path(__file__).resolve().parents[2] / "app"

VIDEO = Video(
    Path("/videos/c010_20240305T064500.mp4"),
    camera_id="c010",
    recorded_at=datetime(2024, 3, 5, 6, 45, 0, 250000),
    start_source="filename",
    sha256="ab" * 32,
    size_bytes=123456,
    fps=29.97,
    frame_count=1700,
    width=1280,
    height=720,
    fourcc="h264",
    frames_decoded=1699,
    model_sha256="m" * 64,
    config_hash="c" * 64,
    analytics_hash="a" * 64,
    owner_pid=4242,
    owner_host="node-7",
)
SHARD = Shard(VIDEO, {"tracks": 3, "track_points": 40}, {"decode": 0.5, "wall": 2.0}, "node-7:4242")


def _manifest() -> dict:
    return json.loads(SHARD.to_json())


def test_a_manifest_reads_back_as_the_shard_that_wrote_it() -> None:
    assert Shard.from_json(SHARD.to_json()) == SHARD
    unprobed = Shard(Video(Path("/v.mp4"), sha256="cd" * 32), {}, {}, "")
    assert Shard.from_json(unprobed.to_json()) == unprobed  # None and 0 fields too


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda m: m["video"].pop("fps"), r"manifest\.video: missing fields \['fps'\]"),
        (lambda m: m.pop("rows"), r"manifest: missing fields \['rows'\]"),
        (lambda m: m["video"].update(codec="h264"), r"manifest\.video: .*unknown fields \['codec'\]"),
        (lambda m: m.update(extra=1), r"manifest: .*unknown fields \['extra'\]"),
        (lambda m: m["video"].update(frame_count="1700"), r"manifest\.video\.frame_count: expected int, got '1700'"),
        (lambda m: m["video"].update(width=1280.0), r"manifest\.video\.width: expected int, got 1280\.0"),
        (lambda m: m["video"].update(recorded_at="yesterday"), r"manifest\.video\.recorded_at: .*yesterday"),
        (lambda m: m["rows"].update(tracks=None), r"manifest\.rows\['tracks'\]: expected int, got None"),
        (lambda m: m.update(worker=7), r"manifest\.worker: expected str, got 7"),
        (lambda m: m.update(video=[]), r"manifest\.video: expected an object, got list"),
        (lambda m: m.update(format=1), r"manifest format 1, expected 2"),
    ],
)
def test_a_manifest_with_a_missing_unknown_or_mistyped_field_is_refused(change, message) -> None:
    manifest = _manifest()
    change(manifest)
    with pytest.raises(ShardManifestError, match=message):
        Shard.from_json(json.dumps(manifest))


def test_a_shard_with_a_bad_manifest_is_dropped_to_be_recomputed(tmp_path) -> None:
    table = pa.table({"video_id": [VIDEO.video_id], "track_id": [1]})
    write_shard(str(tmp_path), VIDEO, {"tracks": table})
    shard, tables = read_shard(str(tmp_path), VIDEO)
    assert shard.video == VIDEO and shard.rows == {"tracks": 1} and tables["tracks"].num_rows == 1
    manifest = tmp_path / shard_name(VIDEO) / "manifest.json"
    document = json.loads(manifest.read_text())
    document["video"]["fps"] = "fast"
    manifest.write_text(json.dumps(document))
    assert read_shard(str(tmp_path), VIDEO) is None and not manifest.parent.exists()


def test_stream_facts_travel_from_the_shard_to_the_row_on_their_own() -> None:
    claimed = Video(VIDEO.path, camera_id="c010", recorded_at=VIDEO.recorded_at, sha256=VIDEO.sha256)
    landed = claimed.with_stream(Shard.from_json(SHARD.to_json()).video)
    assert {name: getattr(landed, name) for name in STREAM_FACTS} == {n: getattr(VIDEO, n) for n in STREAM_FACTS}
    row = video_row(landed)
    assert (row["fps"], row["frame_count"], row["width"], row["height"], row["frames_decoded"]) == (
        29.97,
        1700,
        1280,
        720,
        1699,
    )
    assert row["path"] == "/videos/c010_20240305T064500.mp4" and row["video_id"] == video_id_for(VIDEO.sha256)
    assert "fourcc" not in row  # no column for it: a fact of the shard, not of the row
    unprobed = video_row(claimed)
    assert (unprobed["fps"], unprobed["frame_count"], unprobed["width"], unprobed["height"]) == (None,) * 4


def test_video_id_and_times_follow_the_store_conventions() -> None:
    from datetime import timedelta, timezone

    video = Video(
        "/v.mp4",
        sha256="00000000000000f" + "0" * 49,
        recorded_at=datetime(2024, 1, 1, 9, tzinfo=timezone(timedelta(hours=2))),
    )
    assert video.video_id == 15 and video.path == Path("/v.mp4") and video.recorded_at == datetime(2024, 1, 1, 7)
    assert replace(video, fps=25.0, frame_count=50).duration_s == 2.0
    with pytest.raises(ValueError, match="not probed"):
        _ = video.duration_s


def test_the_status_strings_are_those_the_database_stores() -> None:
    assert [s.value for s in VideoStatus] == ["processing", "done", "failed", "re-analysed", "skipped", "busy"]
    assert f"{VideoStatus.DONE}" == "done" and json.dumps(VideoStatus.FAILED) == '"failed"'


NOT_A_VIDEO = {
    "analytics/events.py:VideoEvents": "the events of a video's tracks",
    "config.py:VideoConfig": "the [video] section: how to decode",
    "report/render.py:RenderResult": "a rendered overlay file",
    "store/labels.py:TrackBoxes": "one track's boxes",
}
"""Dataclasses the search below finds that describe something else than a video (its rows, its settings)."""


def _video_dataclasses() -> list[str]:
    """Dataclasses in app/ whose fields or name say they are about one video (a path with a video id, a
    video id, or Video in the name)."""
    found = []
    for path in APP.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(node, ast.ClassDef):
                continue
            decorators = [ast.unparse(d) for d in node.decorator_list]
            if not any(d.startswith(("dataclass", "dataclasses.dataclass")) for d in decorators):
                continue
            names = {t.target.id for t in node.body if isinstance(t, ast.AnnAssign) and isinstance(t.target, ast.Name)}
            annotations = " ".join(ast.unparse(t.annotation) for t in node.body if isinstance(t, ast.AnnAssign))
            if "video_id" in names or "Video" in node.name or "Video" in annotations.split():
                found.append(f"{path.relative_to(APP)}:{node.name}")
    return sorted(set(found) - set(NOT_A_VIDEO))


def test_at_most_three_dataclasses_describe_a_video() -> None:
    assert _video_dataclasses() == ["job/lifecycle.py:VideoOutcome", "job/shards.py:Shard", "values.py:Video"]
    assert {f.name for f in fields(Video)} >= set(STREAM_FACTS)
