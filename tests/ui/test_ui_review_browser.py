"""The review and tally pages in headless Chromium (as tests/ui/test_ui_browser.py starts it): review three
crossings (confirm one, re-class a van as a bus, mark one counted twice) and the flows show it; tally a window, and
the manual_counts rows are stored and ``report accuracy`` shows them.

Screenshots go to the test's folder, and also to ``$UI_SCREENSHOTS`` when that is set (how docs/ui-review.png and
docs/ui-tally.png were made: ``UI_SCREENSHOTS=docs .venv/bin/pytest tests/ui/test_ui_review_browser.py``).
"""

from __future__ import annotations

import threading
from datetime import datetime

import pytest
import sqlalchemy as sa

from app.config import UiConfig
from app.report.accuracy import accuracy_report
from app.report.html_report import write_html
from app.store import report_queries
from app.store.database import Database
from app.ui.server import create_app
from tests.ui.test_ui_browser import CHROMEDRIVER, CHROMIUM, _screenshot, _status, _wait, browser

pytestmark = pytest.mark.skipif(
    CHROMIUM is None or CHROMEDRIVER is None,
    reason="needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver; .ci/run does)",
)
__all__ = ["browser"]  # the fixture, imported to be used here


@pytest.fixture()
def served_review(review_db, ui_dirs):
    """The UI over the review database on a free loopback port, in a thread; yields (base URL, database)."""
    from werkzeug.serving import make_server

    app = create_app(UiConfig(review_db, ui_dirs[1], None, "browser"))
    server = make_server("127.0.0.1", 0, app, threaded=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_port}", review_db
    finally:
        server.shutdown()
        thread.join(10)


def _totals(db: Database) -> dict[str, int]:
    totals: dict[str, int] = {}
    for row in db.run(report_queries.flow_counts, 60):
        totals[row["class"]] = totals.get(row["class"], 0) + row["vehicles"]
    return totals


def test_review_three_crossings_and_the_flows_change(served_review, browser, tmp_path):
    url, database = served_review
    db = Database(database)
    assert _totals(db) == {"car": 14, "van": 1, "bus": 1, "truck": 1}
    browser.get(url + "/review")
    _wait(browser, lambda d: len(d.find_elements("css selector", ".tile")) >= 12, "the crossing tiles")
    _wait(browser, lambda d: d.execute_script(
        "return [...document.querySelectorAll('.tile img')].slice(0, 12).every(i => i.complete && i.naturalWidth > 0)"
    ), "the crops")  # fmt: skip
    tiles = browser.find_elements("css selector", ".tile")
    shown = [t.find_element("css selector", ".class").text for t in tiles[:4]]
    assert shown == ["van", "bus", "truck", "car"]  # heavy classes first
    body = browser.find_element("tag name", "body")
    body.send_keys("b")  # the van is a bus
    _wait(browser, lambda d: _status(d).endswith("re-classed: bus"), "the re-class")
    body.send_keys("y")  # the bus is right
    _wait(browser, lambda d: _status(d).endswith("confirmed: bus"), "the confirmation")
    third = browser.find_elements("css selector", ".tile")[2]
    third.find_element("css selector", 'button[data-action="duplicate"]').click()  # the truck was counted twice
    _wait(browser, lambda d: _status(d).endswith("counted twice"), "the duplicate")
    verdicts = [t.find_element("css selector", ".verdict").text for t in browser.find_elements("css selector", ".tile")]
    assert verdicts[:4] == ["re-classed: bus", "confirmed: bus", "counted twice", "not reviewed"]
    _screenshot(browser, tmp_path, "ui-review.png")
    assert _totals(db) == {"car": 14, "bus": 2}
    query = sa.text("SELECT decision, class, reviewed_by FROM crossing_reviews ORDER BY reviewed_at")
    rows = [tuple(r) for r in db.run(lambda c: c.execute(query).all())]
    assert rows == [("reclass", "bus", "browser"), ("confirm", "bus", "browser"), ("duplicate", None, "browser")]
    html = write_html(db, tmp_path / "flows.html", kind="flows").read_text()
    assert "Reviewed by a person: 2 of the 16 counted crossings" in html


def test_a_re_class_shows_on_every_tile_of_the_vehicle(served_review, browser):
    url, database = served_review
    browser.get(url + "/review")
    _wait(browser, lambda d: len(d.find_elements("css selector", ".tile")) == 17, "the crossing tiles")

    def tile(line: str):
        return browser.find_element("css selector", f'.tile[data-track="{track}"][data-line="{line}"]')

    track = browser.find_element("css selector", '.tile[data-line="north_exit"]').get_attribute("data-track")
    tile("north_exit").find_element("css selector", 'button[data-action="bus"]').click()
    _wait(browser, lambda d: _status(d).endswith("re-classed: bus"), "the re-class")
    other = tile("count_line")
    assert other.find_element("css selector", ".class").text == "bus"
    assert other.find_element("css selector", ".verdict").text == "not reviewed here; the vehicle was re-classed: bus"
    query = sa.text("SELECT line_id, class FROM counted_crossings WHERE track_id = :track ORDER BY line_id")
    rows = Database(database).run(lambda c: c.execute(query, {"track": int(track)}).all())
    assert [tuple(r) for r in rows] == [("count_line", "bus"), ("north_exit", "bus")]


def test_tally_a_window_and_the_manual_counts_are_stored(served_review, browser, tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    url, database = served_review
    browser.get(url + "/tally")
    _wait(browser, lambda d: "ready" in _status(d), "the first video")
    browser.execute_script("""
        const set = (id, value) => { const e = document.getElementById(id); e.value = value;
                                     e.dispatchEvent(new Event('change')); };
        set('t-line', 'count_line'); set('t-start', '1'); set('t-end', '7'); set('t-speed', '4');""")
    _wait(browser, lambda d: "window 1.0–7.0 s" in _status(d), "the window")
    _wait(browser, lambda d: d.execute_script("return document.getElementById('tally-frame').naturalWidth") == 640,
          "the first frame")  # fmt: skip
    body = browser.find_element("tag name", "body")
    body.send_keys(" ")
    for key in ("c", "c", "v"):
        body.send_keys(key)
    ActionChains(browser).key_down(Keys.SHIFT).send_keys("c").key_up(Keys.SHIFT).perform()
    body.send_keys("t")
    body.send_keys("z")  # the truck was a mistake
    _wait(browser, lambda d: "window played" in _status(d), "the end of the window")
    _screenshot(browser, tmp_path, "ui-tally.png")
    browser.find_element("id", "t-save").click()
    _wait(browser, lambda d: _status(d).startswith("saved 4 vehicles of count_line"), "the save")
    query = sa.text("SELECT direction, class, count, start_ts, end_ts, source FROM manual_counts")
    rows = [tuple(r) for r in Database(database).run(lambda c: c.execute(query).all())]
    assert len(rows) == 12
    assert {r[3:] for r in rows} == {(datetime(2024, 1, 1, 8, 0, 1), datetime(2024, 1, 1, 8, 0, 7), "tally")}
    counts = {(r[0], r[1]): r[2] for r in rows if r[2]}
    assert counts == {("eastbound", "car"): 2, ("eastbound", "van"): 1, ("westbound", "car"): 1}
    audited = {(w["direction"], w["class"]): w for w in accuracy_report(database).windows.records()}
    assert {key: w["manual"] for key, w in audited.items() if w["manual"]} == counts
    assert len(audited) == 12 and {w["source"] for w in audited.values()} == {"tally"}


def test_a_tally_counts_only_a_window_played_and_keeps_unsaved_counts_unless_told(served_review, browser):
    from selenium.webdriver.support import expected_conditions

    url, database = served_review
    browser.get(url + "/tally")
    _wait(browser, lambda d: "ready" in _status(d), "the first video")
    set_inputs = """const set = (id, value) => { const e = document.getElementById(id); e.value = value;
                                                 e.dispatchEvent(new Event('change')); };
                    for (const [id, value] of arguments[0]) set(id, value);"""
    browser.execute_script(set_inputs, [["t-line", "count_line"], ["t-start", "1"], ["t-end", "3"], ["t-speed", "4"]])
    _wait(browser, lambda d: "window 1.0–3.0 s" in _status(d), "the window")
    body = browser.find_element("tag name", "body")

    def counted() -> int:
        cells = browser.find_elements("css selector", "#tally-counts td")
        return sum(int(c.text) for c in cells)

    body.send_keys("c")  # before play: no vehicle is crossing "now"
    assert "press space to play" in _status(browser) and counted() == 0
    assert browser.find_element("id", "t-save").get_attribute("disabled")
    browser.execute_script(set_inputs, [["t-start", "40"], ["t-end", "25"]])
    _wait(browser, lambda d: "the window must lie in" in _status(d), "the refused window")
    body.send_keys("c")
    assert "no window to tally" in _status(browser) and counted() == 0
    browser.execute_script(set_inputs, [["t-start", "1"], ["t-end", "3"]])
    _wait(browser, lambda d: "window 1.0–3.0 s" in _status(d), "the window again")
    body.send_keys(" ")
    body.send_keys("c")
    body.send_keys("c")
    _wait(browser, lambda d: "window played" in _status(d), "the end of the window")
    assert counted() == 2 and not browser.find_element("id", "t-save").get_attribute("disabled")
    body.send_keys(" ")  # play again would start a new tally: the page asks, and "no" keeps the counts
    _wait(browser, expected_conditions.alert_is_present(), "the question")
    assert "Throw away the counts tallied here" in browser.switch_to.alert.text
    browser.switch_to.alert.dismiss()
    assert counted() == 2
    browser.execute_script(set_inputs, [["t-start", "2"]])
    _wait(browser, expected_conditions.alert_is_present(), "the question on a new window")
    browser.switch_to.alert.dismiss()
    assert counted() == 2 and browser.find_element("id", "t-start").get_attribute("value") == "1"
    browser.find_element("id", "t-save").click()
    _wait(browser, lambda d: _status(d).startswith("saved 2 vehicles of count_line"), "the save")
    query = sa.text("SELECT min(start_ts), max(end_ts), sum(count) FROM manual_counts")
    rows = Database(database).run(lambda c: c.execute(query).all())
    assert [tuple(r) for r in rows] == [(datetime(2024, 1, 1, 8, 0, 1), datetime(2024, 1, 1, 8, 0, 3), 2)]
    body.send_keys("r")  # saved: nothing to lose, so no question
    _wait(browser, lambda d: "ready" in _status(d) and counted() == 0, "the window reset")


def test_a_video_being_detected_again_keeps_its_crossings_on_the_page(served_review, browser, tmp_path):
    """A reprocess keeps a video's rows, counted by the reports, until the new ones land; the grid showed done
    videos only, so a night's `process --force` emptied it for as long as it ran."""
    url, database = served_review
    db = Database(database)
    tiles_before = db.run(lambda c: c.execute(sa.text("SELECT count(*) FROM line_crossings")).scalar_one())
    db.run(lambda c: c.execute(sa.text("UPDATE videos SET status = 'processing', owner_pid = 1, owner_host = 'x'")))
    browser.get(url + "/review")
    _wait(browser, lambda d: len(d.find_elements("css selector", ".tile")) >= min(tiles_before, 12), "the tiles")
    _wait(browser, lambda d: d.execute_script(
        "return [...document.querySelectorAll('.tile img')].slice(0, 12).every(i => i.complete && i.naturalWidth > 0)"
    ), "the crops")  # fmt: skip
    _screenshot(browser, tmp_path, "ui-review-reprocess.png")
    assert _totals(db) == {"car": 14, "van": 1, "bus": 1, "truck": 1}  # the reports count it all the while
