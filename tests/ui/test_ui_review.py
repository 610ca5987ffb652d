"""The review grid and the tally mode of the UI server: filters, heavy classes first, decisions stored, replaced and
counted at once (flows, speeds, the HTML report), refused when bad, unauthorised or about a track that changed; the
tally stored as manual_counts rows; and decisions surviving a SIGKILL of a real server."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import urllib.request
from datetime import datetime, timedelta
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.config import UiConfig
from app.report.html_report import write_html
from app.store import labels as label_store
from app.store import queries, report_queries
from app.store.database import Database
from app.ui.server import create_app
from tests.ui.conftest import TOKEN
from tests.ui.conftest import sql as _sql

AUTH = {"X-Traffic-Job-Token": TOKEN}


@pytest.fixture()
def review_client(review_db, ui_dirs):
    return create_app(UiConfig(review_db, ui_dirs[1], None, "tester", token=TOKEN)).test_client()


def _cards(client, **args) -> dict:
    response = client.get("/api/review/crossings", query_string={"limit": 200, **args})
    assert response.status_code == 200, response.get_json()
    return response.get_json()


def _decide(client, card: dict, decision: str, cls: str | None = None, **changes):
    body = {k: card[k] for k in ("video_id", "track_id", "line_id", "frame", "first_frame", "last_frame")}
    body.update(decision=decision, **changes)
    if cls is not None:
        body["class"] = cls
    return client.post("/api/review", json=body, headers=AUTH)


def _card(cards: list[dict], cls: str) -> dict:
    return next(c for c in cards if c["counted_class"] == cls)


def test_pages_carry_the_token_and_load_nothing_from_outside(review_client):
    for url in ("/review", "/tally"):
        response = review_client.get(url)
        html = response.get_data(as_text=True)
        assert response.status_code == 200 and f'content="{TOKEN}"' in html
        assert "http://" not in html and "https://" not in html
    for name in ("review.js", "tally.js"):
        text = review_client.get(f"/static/{name}").get_data(as_text=True)
        assert "http://" not in text and "https://" not in text, name


def test_heavy_classes_come_first_then_by_time_and_the_filters_hold(review_client, review_db):
    every = _cards(review_client)
    stored = _sql(review_db, "SELECT count(*) FROM line_crossings")[0][0]
    assert every["total"] == stored == len(every["cards"]) == 17
    classes = [c["class"] for c in every["cards"]]
    assert classes[:3] == ["van", "bus", "truck"] and set(classes[3:]) == {"car"}
    times = [c["ts"] for c in every["cards"]]
    assert times[:3] == sorted(times[:3]) and times[3:] == sorted(times[3:])
    assert all(c["decision"] is None and c["camera_id"] == "synth" for c in every["cards"])
    options = review_client.get("/api/review/filters").get_json()
    assert options == {"cameras": ["synth"], "lines": ["count_line", "north_exit"],
                       "classes": ["bus", "car", "truck", "van"]}  # fmt: skip
    assert [c["class"] for c in _cards(review_client, **{"class": "bus"})["cards"]] == ["bus"]
    north = _cards(review_client, line="north_exit")
    assert north["total"] == 1 and north["cards"][0]["line_id"] == "north_exit"
    assert _cards(review_client, camera="nowhere")["total"] == 0
    middle = sorted(times)[8]
    window = _cards(review_client, **{"from": middle.replace(" ", "T"), "to": "2024-01-01T09:00:00"})
    assert window["total"] == 9 and all(c["ts"] >= middle for c in window["cards"])
    page = _cards(review_client, offset=2, limit=3)
    assert [c["ts"] for c in page["cards"]] == times[2:5] and page["total"] == 17


@pytest.mark.parametrize(
    "query",
    ["limit=100000", "limit=0", "offset=-3", "reviewed=maybe", "from=yesterday", "to=2024-13-01"],
)
def test_bad_grid_queries_are_refused(review_client, query):
    response = review_client.get(f"/api/review/crossings?{query}")
    assert response.status_code == 400 and response.get_json()["error"]


LINE_CROSSING_SPEEDS = """
SELECT v.camera_id, c.line_id, c.direction, c.class, count(*), avg(c.speed_kmh), quantile_cont(c.speed_kmh, 0.15),
       quantile_cont(c.speed_kmh, 0.5), quantile_cont(c.speed_kmh, 0.85), max(c.speed_kmh)
FROM line_crossings AS c JOIN videos AS v ON v.video_id = c.video_id
WHERE c.speed_kmh IS NOT NULL AND (?::TIMESTAMP IS NULL OR c.ts >= ?) AND (?::TIMESTAMP IS NULL OR c.ts < ?)
GROUP BY ALL ORDER BY ALL
"""


def _speeds_equal_the_macro(db: Database) -> None:
    """Without reviews, speed statistics (the ``speed_stats_in`` macro, over ``counted_crossings`` since 0010) are
    those of every stored crossing, whole period and a window."""
    t0 = datetime(2024, 1, 1, 8, 0, 5)
    for start, end in ((None, None), (t0, t0 + timedelta(seconds=10))):
        ours = db.run(report_queries.speed_stats, None, start, end)
        stored = _sql(db.path, LINE_CROSSING_SPEEDS, start, start, end, end)
        assert [tuple(r.values()) for r in ours] == stored and 0 < sum(r[4] for r in stored) <= 17
    assert len(db.run(report_queries.speed_stats)) == 6


def test_decisions_are_stored_replaced_and_counted_at_once(review_client, review_db, tmp_path):
    cards = _cards(review_client)["cards"]
    van, truck, car = _card(cards, "van"), _card(cards, "truck"), _card(cards, "car")
    db = Database(review_db)

    def flows() -> dict[tuple[str, str], int]:
        rows = db.run(report_queries.flow_counts, 60)
        out: dict[tuple[str, str], int] = {}
        for r in rows:
            out[(r["line_id"], r["class"])] = out.get((r["line_id"], r["class"]), 0) + r["vehicles"]
        return out

    _speeds_equal_the_macro(db)
    before = flows()
    bus = (van["line_id"], "bus")
    assert before[(van["line_id"], "van")] == 1 and before[bus] == 1
    saved = _decide(review_client, van, "reclass", "bus")
    assert saved.status_code == 200 and saved.get_json()["saved"] is True
    assert saved.get_json()["class"] == "bus"
    after = flows()
    assert (van["line_id"], "van") not in after
    assert after[bus] == 2
    assert _decide(review_client, truck, "duplicate").status_code == 200
    assert _decide(review_client, car, "confirm").status_code == 200
    after = flows()
    assert (truck["line_id"], "truck") not in after
    assert sum(after.values()) == sum(before.values()) - 1
    reviews = _sql(review_db, "SELECT track_id, line_id, decision, class, reviewed_by FROM crossing_reviews "
                   "ORDER BY reviewed_at")  # fmt: skip
    assert reviews == [(van["track_id"], van["line_id"], "reclass", "bus", "tester"),
                       (truck["track_id"], truck["line_id"], "duplicate", None, "tester"),
                       (car["track_id"], car["line_id"], "confirm", "car", "tester")]  # fmt: skip
    labels = dict(_sql(review_db, "SELECT track_id, label FROM track_labels"))
    assert labels[van["track_id"]] == "bus" and labels[car["track_id"]] == "car"
    assert truck["track_id"] not in labels  # counted twice: the vehicle is real, its class not judged
    trained_on = {r["track_id"]: r["label"] for r in db.run(label_store.labelled_tracks)}  # what classify train reads
    assert trained_on == {van["track_id"]: "bus", car["track_id"]: "car"}
    shown = {(c["track_id"], c["line_id"]): c for c in _cards(review_client)["cards"]}
    assert shown[(van["track_id"], van["line_id"])]["class"] == "bus"
    assert shown[(truck["track_id"], truck["line_id"])]["decision"] == "duplicate"  # still on the grid
    assert _cards(review_client, reviewed="reviewed")["total"] == 3
    assert _cards(review_client, reviewed="unreviewed")["total"] == 14
    # a second decision replaces the first, and the label follows it
    assert _decide(review_client, van, "not_vehicle").status_code == 200
    assert _sql(review_db, "SELECT decision, class FROM crossing_reviews WHERE track_id = ? AND line_id = ?",
                van["track_id"], van["line_id"]) == [("not_vehicle", None)]  # fmt: skip
    assert dict(_sql(review_db, "SELECT track_id, label FROM track_labels"))[van["track_id"]] == "other"
    assert flows()[bus] == 1
    # speeds, per-video counts and the HTML flow report read the reviewed crossings too
    speeds = db.run(report_queries.speed_stats)
    assert sum(r["vehicles"] for r in speeds) == 15 and not any(r["class"] in ("van", "truck") for r in speeds)
    assert _sql(review_db, "SELECT sum(vehicles) FROM speed_stats") == [(15,)]  # users' SQL sees the reviews too
    assert len(db.run(report_queries.crossing_speeds)) == 15
    video_id = int(van["video_id"])
    assert len(db.run(report_queries.video_crossings, video_id)) == 15
    per_video = db.run(queries.line_counts, video_id)
    assert sum(n for d in per_video.values() for c in d.values() for n in c.values()) == 15
    html = write_html(review_db, tmp_path / "flows.html", kind="flows").read_text()
    assert "Reviewed by a person: 1 of the 15 counted crossings (7 %)" in html
    assert "3 crossings reviewed by a person, 2 of them no longer counted (counted twice, or of a vehicle" in html
    # a period inside one interval is widened to it: the notes count the widened period, as the table beside them
    (first,) = _sql(review_db, "SELECT min(ts) FROM line_crossings")[0]
    inside = {"start": first + timedelta(seconds=1), "end": first + timedelta(seconds=2)}
    html = write_html(review_db, tmp_path / "inside.html", kind="flows", **inside).read_text()
    assert "Reviewed by a person: 1 of the 15 counted crossings (7 %)" in html
    assert "3 crossings reviewed by a person, 2 of them no longer counted" in html


def test_decisions_need_the_token_and_json(review_client, review_db):
    card = _cards(review_client)["cards"][0]
    body = {k: card[k] for k in ("video_id", "track_id", "line_id", "frame", "first_frame", "last_frame")}
    body["decision"] = "confirm"
    assert review_client.post("/api/review", json=body).status_code == 403
    assert review_client.post("/api/review", json=body, headers={"X-Traffic-Job-Token": "x"}).status_code == 403
    assert review_client.post("/api/review", data="decision=confirm", headers=AUTH).status_code == 415
    assert review_client.post("/api/review", json=body, headers={**AUTH, "Host": "evil.example"}).status_code == 403
    assert _sql(review_db, "SELECT count(*) FROM crossing_reviews") == [(0,)]


@pytest.mark.parametrize(
    "change, status",
    [
        ({"decision": "maybe"}, 400),
        ({"decision": "reclass"}, 400),  # no class
        ({"decision": "reclass", "class": "lorry"}, 400),
        ({"video_id": -1}, 400),
        ({"track_id": "12ab"}, 400),
        ({"frame": True}, 400),
        ({"line_id": ""}, 400),
        ({"line_id": 3}, 400),
        ({"first_frame": None}, 400),
        ({"frame": 10**6}, 409),  # no crossing at that frame
        ({"line_id": "south_exit"}, 409),
        ({"last_frame": 10**6}, 409),  # the page saw another extent of the track
    ],
)
def test_bad_decisions_are_refused_and_store_nothing(review_client, review_db, change, status):
    card = _cards(review_client)["cards"][0]
    body = {k: card[k] for k in ("video_id", "track_id", "line_id", "frame", "first_frame", "last_frame")}
    body.update({"decision": "confirm", **change})
    response = review_client.post("/api/review", json=body, headers=AUTH)
    assert response.status_code == status and response.get_json()["error"]
    assert _sql(review_db, "SELECT count(*) FROM crossing_reviews") == [(0,)]
    assert _sql(review_db, "SELECT count(*) FROM track_labels") == [(0,)]


def test_a_review_does_not_follow_a_track_id_reused_by_a_rerun(review_client, review_db):
    card = _card(_cards(review_client)["cards"], "van")
    assert _decide(review_client, card, "duplicate").status_code == 200
    assert _cards(review_client, reviewed="reviewed")["total"] == 1
    # a rerun stored another vehicle under the same id: the review no longer counts, and a decision made on the old
    # grid is refused
    _sql(review_db, "UPDATE tracks SET last_frame = last_frame + 1 WHERE video_id = ? AND track_id = ?",
         int(card["video_id"]), card["track_id"])  # fmt: skip
    assert _cards(review_client, reviewed="reviewed")["total"] == 0
    refused = _decide(review_client, card, "confirm")
    assert refused.status_code == 409 and "reload" in refused.get_json()["error"]
    counted = _sql(review_db, "SELECT reviewed FROM counted_crossings WHERE track_id = ? AND line_id = ?",
                   card["track_id"], card["line_id"])  # fmt: skip
    assert counted == [(False,)]


def _two_line_track(client) -> tuple[dict, dict]:
    """The cards of the scene's one vehicle that crosses both lines: (count_line, north_exit)."""
    cards = _cards(client)["cards"]
    north = next(c for c in cards if c["line_id"] == "north_exit")
    count = next(c for c in cards if c["track_id"] == north["track_id"] and c["line_id"] == "count_line")
    return count, north


def _counted(database: Path, track_id: int) -> dict[str, tuple]:
    rows = _sql(database, "SELECT line_id, class, reviewed FROM counted_crossings WHERE track_id = ?", track_id)
    return {line: (cls, reviewed) for line, cls, reviewed in rows}


def _label(database: Path, track_id: int) -> list[tuple]:
    return _sql(database, "SELECT label FROM track_labels WHERE track_id = ?", track_id)


def test_a_decision_about_the_vehicle_holds_at_every_line_it_crossed(review_client, review_db):
    count, north = _two_line_track(review_client)
    track, stored = count["track_id"], count["counted_class"]
    assert stored == north["counted_class"] != "bus"
    assert _decide(review_client, count, "reclass", "bus").get_json()["counts_as"] == "bus"
    # the re-class at one line reaches the other: the vehicle counts as a bus at both, reviewed at one
    assert _counted(review_db, track) == {"count_line": ("bus", True), "north_exit": ("bus", False)}
    shown = {c["line_id"]: c for c in _cards(review_client)["cards"] if c["track_id"] == track}
    assert shown["north_exit"]["class"] == "bus" and shown["north_exit"]["verdict"] == "reclass"
    assert shown["north_exit"]["decision"] is None
    # "not a vehicle" at the other line takes it out of both; the label follows the newest verdict
    assert _decide(review_client, north, "not_vehicle").get_json()["counts_as"] == stored
    assert _counted(review_db, track) == {} and _label(review_db, track) == [("other",)]
    assert _sql(review_db, "SELECT count(*) FROM counted_crossings")[0][0] == 15
    # a tab still showing the re-classed bus, or the car before any decision, confirms nothing: the vehicle was
    # judged not a vehicle since
    for verdict, cls in (("reclass", "bus"), (None, stored)):
        refused = _decide(review_client, count, "confirm", shown_verdict=verdict, shown_class=cls)
        assert refused.status_code == 409 and "(it is not a vehicle now): reload" in refused.get_json()["error"]
    assert _sql(review_db, "SELECT decision FROM crossing_reviews WHERE line_id = 'count_line'") == [("reclass",)]
    # confirming what the tile shows now makes it a vehicle again, at both lines
    now = _decide(review_client, count, "confirm", shown_verdict="not_vehicle", shown_class=stored)
    assert now.status_code == 200
    assert _counted(review_db, track) == {"count_line": (stored, True), "north_exit": (stored, True)}
    assert _label(review_db, track) == [(stored,)]


def test_right_is_stored_for_a_crossing_of_unknown_class(review_client, review_db):
    card = _cards(review_client)["cards"][0]
    _sql(review_db, "UPDATE line_crossings SET class = 'unknown' WHERE track_id = ?", card["track_id"])
    saved = _decide(review_client, card, "confirm", shown_verdict=None, shown_class="unknown")
    assert saved.status_code == 200 and saved.get_json()["class"] == "unknown"


def test_the_o_d_matrix_follows_the_verdict_on_the_vehicle(review_client, review_db):
    [(track, moved_as)] = _sql(review_db, "SELECT m.track_id, m.class FROM movements AS m JOIN line_crossings AS c "
                               "USING (video_id, track_id) ORDER BY m.track_id LIMIT 1")  # fmt: skip
    card = next(c for c in _cards(review_client)["cards"] if c["track_id"] == track)
    new_class = "bus" if moved_as != "bus" else "truck"

    def matrix() -> dict[str, int]:
        rows = _sql(review_db, "SELECT class, sum(vehicles) FROM od_matrix GROUP BY class")
        return {cls: int(n) for cls, n in rows}

    before = matrix()
    _decide(review_client, card, "reclass", new_class)
    after = matrix()
    assert after.get(new_class, 0) == before.get(new_class, 0) + 1 and after.get(moved_as, 0) == before[moved_as] - 1
    _decide(review_client, card, "not_vehicle")
    assert sum(matrix().values()) == sum(before.values()) - 1
    _decide(review_client, card, "duplicate")  # counted twice at that line: the vehicle is real, its movement counts
    assert matrix() == before


def test_counted_twice_after_a_verdict_gives_the_label_back(review_client, review_db):
    count, north = _two_line_track(review_client)
    track = count["track_id"]
    _decide(review_client, north, "reclass", "van")
    _decide(review_client, count, "not_vehicle")
    assert _label(review_db, track) == [("other",)]
    # that "not a vehicle" was a duplicate crossing after all: the label is the remaining verdict's again
    assert _decide(review_client, count, "duplicate").get_json()["verdict"] == "reclass"
    assert _label(review_db, track) == [("van",)]
    assert _counted(review_db, track) == {"north_exit": ("van", True)}
    # with no verdict left the label is removed, not left as the class of a decision taken back
    _decide(review_client, north, "duplicate")
    assert _label(review_db, track) == [] and _counted(review_db, track) == {}
    # a label set on the labelling page is not touched by "counted twice"
    _decide(review_client, north, "reclass", "truck")
    _sql(review_db, "UPDATE track_labels SET label = 'bus', labelled_at = labelled_at + INTERVAL 1 SECOND")
    _decide(review_client, north, "duplicate")
    assert _label(review_db, track) == [("bus",)]


def test_crops_show_the_track_at_its_crossing_frame(review_client):
    card = _cards(review_client)["cards"][0]
    url = f"/api/review/crop/{card['video_id']}/{card['track_id']}/{card['frame']}.jpg"
    jpeg = review_client.get(url)
    assert jpeg.status_code == 200 and jpeg.mimetype == "image/jpeg" and jpeg.data[:2] == b"\xff\xd8"
    assert review_client.get(f"/api/review/crop/{card['video_id']}/999999/{card['frame']}.jpg").status_code == 404
    assert review_client.get(f"/api/review/crop/{card['video_id']}/{card['track_id']}/5000.jpg").status_code == 404
    assert review_client.get("/api/review/crop/1/1/0.jpg").status_code == 404


def _tally_body(video: dict, **changes) -> dict:
    body = {"video_id": video["video_id"], "line_id": "count_line", "start_frame": 20, "end_frame": 120,
            "directions": ["eastbound", "westbound"],
            "counts": {"eastbound": {"car": 3, "van": 1}, "westbound": {"car": 2}}}  # fmt: skip
    body.update(changes)
    return body


def _manual_counts(database: Path) -> list[tuple]:
    return _sql(database, "SELECT camera_id, line_id, direction, class, start_ts, end_ts, count, source "
                "FROM manual_counts ORDER BY direction, class")  # fmt: skip


def test_a_tally_is_stored_as_manual_counts_with_zeros(review_client, review_db):
    videos = review_client.get("/api/tally/videos").get_json()["videos"]
    assert len(videos) == 1
    video = videos[0]
    assert video["fps"] == 10.0 and video["frame_count"] == 200
    assert {line["line_id"]: line["directions"] for line in video["lines"]}["count_line"] == ["eastbound", "westbound"]
    frame = review_client.get(f"/api/tally/frame/{video['video_id']}/37.jpg")
    assert frame.status_code == 200 and frame.data[:2] == b"\xff\xd8"
    assert review_client.get(f"/api/tally/frame/{video['video_id']}/5.jpg").status_code == 200  # backwards
    plain, lined = (cv2.imdecode(np.frombuffer(review_client.get(f"/api/tally/frame/{video['video_id']}/37.jpg"
                                                                 f"{q}").data, np.uint8), cv2.IMREAD_COLOR)
                    for q in ("", "?line=count_line"))  # fmt: skip
    changed = np.abs(plain.astype(int) - lined.astype(int)).max(axis=2) > 60
    assert 500 < changed.sum() < 0.05 * changed.size  # the line is drawn, and only the line
    assert review_client.get(f"/api/tally/frame/{video['video_id']}/37.jpg?line=nowhere").status_code == 404
    assert review_client.get(f"/api/tally/frame/{video['video_id']}/200.jpg").status_code == 404
    assert review_client.get("/api/tally/frame/1/0.jpg").status_code == 404
    assert review_client.post("/api/tally", json=_tally_body(video)).status_code == 403
    saved = review_client.post("/api/tally", json=_tally_body(video), headers=AUTH)
    assert saved.status_code == 200, saved.get_json()
    assert saved.get_json()["saved"] == 12 and saved.get_json()["vehicles"] == 6
    start, end = datetime(2024, 1, 1, 8, 0, 2), datetime(2024, 1, 1, 8, 0, 12)
    rows = _manual_counts(review_db)
    assert len(rows) == 12 and all(r[:2] == ("synth", "count_line") and r[4:6] == (start, end) for r in rows)
    assert all(r[7] == "tally" for r in rows)
    counts = {(r[2], r[3]): r[6] for r in rows}
    assert counts == {("eastbound", "car"): 3, ("eastbound", "van"): 1, ("westbound", "car"): 2,
                      **{(d, c): 0 for d in ("eastbound", "westbound") for c in ("bus", "truck", "motorcycle",
                                                                                 "bicycle")},
                      ("eastbound", "bus"): 0, ("westbound", "van"): 0}  # fmt: skip
    again = _tally_body(video, directions=["westbound"], counts={"westbound": {"car": 4}})
    assert review_client.post("/api/tally", json=again, headers=AUTH).status_code == 200
    rows = _manual_counts(review_db)
    assert len(rows) == 12 and {(r[2], r[3]): r[6] for r in rows}[("westbound", "car")] == 4
    assert {(r[2], r[3]): r[6] for r in rows}[("eastbound", "car")] == 3


@pytest.mark.parametrize(
    "change, status",
    [
        ({"line_id": "nowhere"}, 400),
        ({"line_id": ["count_line"]}, 400),  # not a string (unhashable: was a 500)
        ({"directions": ["up"]}, 400),
        ({"directions": []}, 400),
        ({"directions": ["eastbound", "eastbound"]}, 400),
        ({"directions": ["eastbound"]}, 400),  # counts of a direction not tallied
        ({"counts": {"eastbound": {"lorry": 1}, "westbound": {}}}, 400),
        ({"counts": {"eastbound": {"car": -1}, "westbound": {}}}, 400),
        ({"counts": {"eastbound": {"car": 1.5}, "westbound": {}}}, 400),
        ({"counts": [1, 2]}, 400),
        ({"start_frame": 120, "end_frame": 120}, 400),
        ({"end_frame": 201}, 400),
        ({"start_frame": -1}, 400),
        ({"video_id": "1"}, 404),
    ],
)
def test_bad_tallies_are_refused_and_store_nothing(review_client, review_db, change, status):
    video = review_client.get("/api/tally/videos").get_json()["videos"][0]
    response = review_client.post("/api/tally", json=_tally_body(video, **change), headers=AUTH)
    assert response.status_code == status and response.get_json()["error"]
    assert _manual_counts(review_db) == []


def _request(url: str, token: str | None = None, body: dict | None = None) -> tuple[int, bytes]:
    headers = {"Content-Type": "application/json", "X-Traffic-Job-Token": token} if token else {}
    data = json.dumps(body).encode() if body is not None else None
    request = urllib.request.Request(url, data=data, headers=headers, method="POST" if body else "GET")
    with urllib.request.urlopen(request, timeout=60) as response:
        return response.status, response.read()


def test_a_killed_server_loses_no_decision_it_answered_as_saved(review_db, ui_dirs):
    command = [sys.executable, "-m", "app", "ui", "--db", str(review_db), "--zones", str(ui_dirs[1]), "--port", "0",
               "--user", "killed"]  # fmt: skip
    server = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              cwd=Path(__file__).resolve().parents[2])  # fmt: skip
    try:
        line = server.stdout.readline()
        url = re.search(r"http://127\.0\.0\.1:\d+", line)
        assert url, line
        base = url.group(0)
        token = re.search(r'name="traffic-job-token" content="([^"]+)"', _request(base + "/review")[1].decode())[1]
        cards = json.loads(_request(base + "/api/review/crossings?limit=200")[1])["cards"]
        answered = []
        for card, decision in zip(cards, ("confirm", "duplicate", "not_vehicle", "confirm", "reclass") * 3):
            body = {k: card[k] for k in ("video_id", "track_id", "line_id", "frame", "first_frame", "last_frame")}
            body.update(decision=decision, **({"class": "bus"} if decision == "reclass" else {}))
            status, answer = _request(base + "/api/review", token, body)
            assert status == 200 and json.loads(answer)["saved"] is True
            answered.append((card["track_id"], card["line_id"], card["frame"], decision))
        os.kill(server.pid, signal.SIGKILL)
        server.wait(30)
    finally:
        if server.poll() is None:
            server.kill()
            server.wait(30)
        server.stdout.close()
    assert server.returncode == -signal.SIGKILL
    stored = _sql(review_db, "SELECT track_id, line_id, frame, decision FROM crossing_reviews")
    assert sorted(stored) == sorted(answered) and len(answered) == 15
