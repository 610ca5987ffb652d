"""The UI server's JSON API: token, hosts, ids, camera-file names, labels in DuckDB, zone files round-tripped."""

from __future__ import annotations

from pathlib import Path

import duckdb
import pytest

from app.camera_file import load_zones
from tests.ui.conftest import TOKEN

AUTH = {"X-Traffic-Job-Token": TOKEN}


def _first_card(client) -> dict:
    page = client.get("/api/tracks?labelled=all&limit=5").get_json()
    assert page["total"] > 5 and len(page["cards"]) == 5
    return page["cards"][0]


def _labels(database: Path) -> list[tuple]:
    connection = duckdb.connect(str(database), read_only=True)
    try:
        return connection.execute("SELECT video_id, track_id, label, labelled_by FROM track_labels").fetchall()
    finally:
        connection.close()


def test_pages_carry_the_token_and_load_nothing_from_outside(client):
    for url in ("/", "/zones"):
        response = client.get(url)
        html = response.get_data(as_text=True)
        assert response.status_code == 200
        assert f'content="{TOKEN}"' in html
        assert "http://" not in html and "https://" not in html
        assert "default-src 'self'" in response.headers["Content-Security-Policy"]
    for name in ("common.js", "labels.js", "zones.js", "ui.css"):
        text = client.get(f"/static/{name}").get_data(as_text=True)
        assert "http://" not in text and "https://" not in text, name


def test_label_needs_the_token_and_lands_in_duckdb(client, ui_dirs):
    card = _first_card(client)
    body = {"video_id": card["video_id"], "track_id": card["track_id"], "label": "van"}
    assert client.post("/api/labels", json=body).status_code == 403
    assert client.post("/api/labels", json=body, headers={"X-Traffic-Job-Token": "wrong"}).status_code == 403
    assert client.post("/api/labels", data="label=van", headers=AUTH).status_code == 415
    assert _labels(ui_dirs[0]) == []
    response = client.post("/api/labels", json=body, headers=AUTH)
    assert response.status_code == 200
    assert _labels(ui_dirs[0]) == [(int(card["video_id"]), card["track_id"], "van", "tester")]
    relabel = client.post("/api/labels", json={**body, "label": "car"}, headers=AUTH)
    assert relabel.status_code == 200
    assert [row[2] for row in _labels(ui_dirs[0])] == ["car"]
    labelled = client.get("/api/tracks?labelled=labelled").get_json()
    assert [(c["track_id"], c["label"]) for c in labelled["cards"]] == [(card["track_id"], "car")]


@pytest.mark.parametrize(
    "body, status",
    [
        ({"video_id": "1", "track_id": 1, "label": "van"}, 404),  # no such track
        ({"video_id": -1, "track_id": 1, "label": "van"}, 400),
        ({"video_id": "12ab", "track_id": 1, "label": "van"}, 400),
        ({"video_id": True, "track_id": 1, "label": "van"}, 400),
        ({"video_id": 2**63, "track_id": 1, "label": "van"}, 400),
        ({"video_id": 1, "track_id": 1, "label": "lorry"}, 400),
        ([1, 2, 3], 400),
    ],
)
def test_bad_label_requests_are_refused(client, ui_dirs, body, status):
    assert client.post("/api/labels", json=body, headers=AUTH).status_code == status
    assert _labels(ui_dirs[0]) == []


def test_crops_are_addressed_by_track_id_only(client):
    card = _first_card(client)
    jpeg = client.get(f"/api/crop/{card['video_id']}/{card['track_id']}/0.jpg")
    assert jpeg.status_code == 200 and jpeg.mimetype == "image/jpeg" and jpeg.data[:2] == b"\xff\xd8"
    assert client.get(f"/api/crop/{card['video_id']}/{card['track_id']}/3.jpg").status_code == 404
    assert client.get(f"/api/crop/{card['video_id']}/999999/0.jpg").status_code == 404
    assert client.get("/api/crop/1/1/0.jpg").status_code == 404
    assert client.get("/api/crop/..%2F..%2Fetc/passwd/0.jpg").status_code == 404


def test_requests_for_another_host_are_refused(client):
    assert client.get("/api/filters", headers={"Host": "evil.example:8765"}).status_code == 403
    assert client.get("/api/filters", headers={"Host": "127.0.0.1:8765"}).status_code == 200


def test_filters_and_bad_query_values(client):
    options = client.get("/api/filters").get_json()
    assert options["cameras"] == ["synth"] and "car" in options["classes"] and "count_line" in options["lines"]
    crossed = client.get("/api/tracks?line=count_line&labelled=all&limit=200").get_json()
    assert crossed["total"] > 0 and all("count_line" in c["lines"] for c in crossed["cards"])
    assert client.get("/api/tracks?camera=nowhere").get_json()["total"] == 0
    assert client.get("/api/tracks?limit=100000").status_code == 400
    assert client.get("/api/tracks?offset=-3").status_code == 400
    assert client.get("/api/tracks?labelled=maybe").status_code == 400


@pytest.mark.parametrize("name", ["..", ".hidden", "a/b", "a%2Fb", "..%2F..%2Fetc%2Fpasswd", "x" * 120])
def test_camera_file_names_cannot_leave_the_zones_folder(client, ui_dirs, name):
    body = {"frame_size": [640, 360], "lines": [], "polygons": []}
    assert client.get(f"/api/zones/{name}").status_code in (400, 404)
    assert client.post(f"/api/zones/{name}", json=body, headers=AUTH).status_code in (400, 404)
    outside = sorted(p.name for p in ui_dirs[1].parent.iterdir())
    assert outside == ["traffic.duckdb", "zones"]


def test_every_example_camera_file_round_trips_unchanged(client, ui_dirs):
    zones_dir = ui_dirs[1]
    examples = sorted(zones_dir.glob("*.yaml"))
    assert len(examples) >= 2
    for path in examples:
        before = path.read_bytes()
        shown = client.get(f"/api/zones/{path.stem}").get_json()
        assert "invalid" not in shown, shown
        body = {k: shown[k] for k in ("frame_size", "anchor", "lines", "polygons")}
        response = client.post(f"/api/zones/{path.stem}", json=body, headers=AUTH)
        assert response.status_code == 200 and response.get_json()["saved"] is False, path.name
        assert path.read_bytes() == before, path.name


def test_an_edit_keeps_comments_and_an_invalid_one_is_refused_with_the_validator_message(client, ui_dirs):
    path = ui_dirs[1] / "example_c010.yaml"
    shown = client.get("/api/zones/example_c010").get_json()
    body = {k: shown[k] for k in ("frame_size", "anchor", "lines", "polygons")}
    body["lines"].append({"id": "new_line", "points": [[10, 10], [500, 400]], "directions": ["in", "out"],
                          "classes": ["van"]})  # fmt: skip
    assert client.post("/api/zones/example_c010", json=body, headers=AUTH).get_json()["saved"] is True
    text = path.read_text()
    assert "# a polyline" in text and "# optional filter" in text
    assert [line.id for line in load_zones(path).lines] == ["main_road", "new_line"]
    body["lines"].append({"id": "main_road", "points": [[0, 0], [5000, 5]], "directions": ["a", "b"]})
    refused = client.post("/api/zones/example_c010", json=body, headers=AUTH)
    assert refused.status_code == 400
    assert "lines[2].points: point [5000, 5] is outside the frame 1920x1080" in refused.get_json()["error"]
    assert path.read_text() == text


def test_a_new_camera_file_is_written_inside_the_zones_folder(client, ui_dirs):
    body = {"frame_size": [640, 360], "lines": [{"id": "l1", "points": [[0, 100], [640, 120]],
            "directions": ["down", "up"], "classes": None}], "polygons": []}  # fmt: skip
    assert client.post("/api/zones/cam_new", json=body, headers=AUTH).get_json()["saved"] is True
    zones = load_zones(ui_dirs[1] / "cam_new.yaml")
    assert zones.camera == "cam_new" and zones.lines[0].directions == ("down", "up")
    frame = client.get("/api/frame/synth.jpg")
    assert frame.status_code == 200 and frame.data[:2] == b"\xff\xd8"
    assert client.get("/api/frame/cam_new.jpg").status_code == 404  # no video of that camera


@pytest.mark.parametrize(
    "entry",
    [
        {"id": ["x"], "points": [[0, 0], [5, 5]], "directions": ["a", "b"]},
        {"id": "x", "points": [[0, 0], [5, 5]], "directions": "ab"},
        {"id": "x", "points": [[0, 0], [5, 5]], "directions": ["a", "b"], "classes": [1]},
        {"id": "x", "points": "0,0 5,5", "directions": ["a", "b"]},
        {"id": "x", "points": [[0, 0], [5, 5]]},
        {"id": "x", "points": [[0, 0], ["x", 5]], "directions": ["a", "b"]},  # names the line: lines[0].points
    ],
)
def test_malformed_zone_entries_are_refused_before_anything_is_written(client, ui_dirs, entry):
    path = ui_dirs[1] / "synth.yaml"
    before = path.read_bytes()
    response = client.post("/api/zones/synth", json={"frame_size": [640, 360], "lines": [entry]}, headers=AUTH)
    assert response.status_code == 400 and response.get_json()["error"].startswith("lines[0]")
    assert path.read_bytes() == before


def test_videos_not_where_the_database_says_are_pointed_out(client, ui_dirs, tmp_path):
    from app.config import UiConfig
    from app.ui.server import create_app
    from tests.ui.conftest import sql

    assert client.get("/api/videos/missing").get_json() == {"missing": 0, "stored": 1, "examples": [],
                                                            "videos_dir": None}  # fmt: skip
    stored = Path(sql(ui_dirs[0], "SELECT path FROM videos")[0][0])
    elsewhere = tmp_path / "moved"
    elsewhere.mkdir()
    moved = create_app(UiConfig(ui_dirs[0], ui_dirs[1], elsewhere, "tester", token=TOKEN)).test_client()
    assert moved.get("/api/videos/missing").get_json() == {"missing": 1, "stored": 1, "examples": [str(stored)],
                                                           "videos_dir": str(elsewhere)}  # fmt: skip
    (elsewhere / stored.name).symlink_to(stored)
    assert moved.get("/api/videos/missing").get_json()["missing"] == 0
    (elsewhere / stored.name).unlink()
    sql(ui_dirs[0], "UPDATE videos SET start_source = 'import'")  # imported tracks: no video to look for
    assert moved.get("/api/videos/missing").get_json() == {"missing": 0, "stored": 0, "examples": [],
                                                           "videos_dir": str(elsewhere)}  # fmt: skip
    assert 'id="notice"' in moved.get("/").get_data(as_text=True)
