"""The real pages in headless Chromium (Debian's chromium + chromium-driver, driven by Selenium): label three
tracks with the keyboard, draw a count line, save it; the YAML validates and the labels are in DuckDB.

Screenshots of both pages go to the test's folder, and also to ``$UI_SCREENSHOTS`` when that is set (how the
README's docs/ui-*.png were made: ``UI_SCREENSHOTS=docs .venv/bin/pytest tests/ui/test_ui_browser.py``).
"""

from __future__ import annotations

import os
import shutil
import threading
from pathlib import Path

import pytest
import sqlalchemy as sa

from app.camera_file import load_zones
from app.config import UiConfig
from app.store.database import Database
from app.ui.server import create_app

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None or CHROMEDRIVER is None,
    reason="needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver; .ci/run does)",
)
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--no-first-run", "--window-size=1500,1100",
)  # fmt: skip


@pytest.fixture()
def served(ui_dirs):
    """The UI on a free loopback port, in a thread; yields (base URL, database, zones folder)."""
    from werkzeug.serving import make_server

    database, zones_dir = ui_dirs
    server = make_server("127.0.0.1", 0, create_app(UiConfig(database, zones_dir, None, "browser")), threaded=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_port}", database, zones_dir
    finally:
        server.shutdown()
        thread.join(10)


@pytest.fixture()
def browser():
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    driver = webdriver.Chrome(options=options, service=Service(executable_path=CHROMEDRIVER))
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()


def _screenshot(driver, tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    driver.save_screenshot(str(path))
    assert path.stat().st_size > 10_000
    if os.environ.get("UI_SCREENSHOTS"):
        shutil.copy(path, Path(os.environ["UI_SCREENSHOTS"]) / name)


def _wait(driver, condition, what: str, seconds: float = 60.0):
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(driver, seconds).until(condition, message=f"timed out waiting for {what}")


def _status(driver) -> str:
    return driver.find_element("id", "status").text


def test_label_three_tracks_with_the_keyboard(served, browser, tmp_path):
    url, database, _ = served
    browser.get(url + "/")
    _wait(browser, lambda d: len(d.find_elements("css selector", ".card")) >= 3, "the track cards")
    _wait(browser, lambda d: d.execute_script(
        "return [...document.querySelectorAll('.card img')].slice(0, 9).every(i => i.complete && i.naturalWidth > 0)"
    ), "the crops")  # fmt: skip
    cards = browser.find_elements("css selector", ".card")[:3]
    tracks = [int(c.get_attribute("data-track")) for c in cards]
    body = browser.find_element("tag name", "body")
    for key, label in (("v", "van"), ("c", "car"), ("t", "truck")):
        body.send_keys(key)
        _wait(browser, lambda d, label=label: _status(d).endswith(f": {label}"), f"the {label} label")
    _wait(browser, lambda d: "focused" in d.find_elements("css selector", ".card")[3].get_attribute("class"),
          "focus on the fourth card")  # fmt: skip
    _screenshot(browser, tmp_path, "ui-labels.png")
    # Through the app's own Database: the server thread, in this process, may still be reading crops, and DuckDB
    # refuses a read-only connection beside a read-write one of the same process.
    query = sa.text("SELECT track_id, label, labelled_by FROM track_labels ORDER BY labelled_at")
    rows = [tuple(row) for row in Database(database).run(lambda c: c.execute(query).all())]
    assert rows == [(tracks[0], "van", "browser"), (tracks[1], "car", "browser"), (tracks[2], "truck", "browser")]


def test_draw_a_line_and_save_it(served, browser, tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    url, _, zones_dir = served
    browser.get(url + "/zones")
    _wait(browser, lambda d: "opened" in _status(d), "the first camera file")
    Select(browser.find_element("id", "camera-file")).select_by_value("synth")
    _wait(browser, lambda d: _status(d) == "opened synth.yaml", "synth.yaml")
    canvas = browser.find_element("id", "frame")
    _wait(browser, lambda d: d.execute_script("return arguments[0].width", canvas) == 640, "the frame size")
    browser.find_element("id", "draw-line").click()
    ActionChains(browser).move_to_element_with_offset(canvas, -150, -40).click().perform()
    ActionChains(browser).move_to_element_with_offset(canvas, 150, -60).click().perform()
    browser.find_element("tag name", "body").send_keys(Keys.ENTER)
    _wait(browser, lambda d: "added" in _status(d), "the drawn line")

    def fill(field: str, text: str) -> None:
        box = browser.find_element("id", field)
        box.clear()
        box.send_keys(text)

    fill("zone-id", "count_line")  # already taken: the page must show the validator's error
    browser.find_element("id", "save").click()
    _wait(browser, lambda d: "duplicate id 'count_line'" in d.find_element("id", "zone-errors").text, "the error")
    fill("zone-id", "drawn_line")
    fill("direction-0", "southbound")
    fill("direction-1", "northbound")
    browser.find_element("id", "save").click()
    _wait(browser, lambda d: _status(d).startswith("saved synth.yaml"), "the save")
    assert browser.find_element("id", "zone-errors").text == ""
    _screenshot(browser, tmp_path, "ui-zones.png")

    zones = load_zones(zones_dir / "synth.yaml")  # what `traffic-job zones validate` runs
    drawn = next(line for line in zones.lines if line.id == "drawn_line")
    assert drawn.directions == ("southbound", "northbound")
    assert len(drawn.points) == 2
    (x0, y0), (x1, y1) = drawn.points
    assert x0 < x1 and all(0 <= v <= 640 for v in (x0, x1)) and all(0 <= v <= 360 for v in (y0, y1))
    assert [line.id for line in zones.lines][:3] == ["count_line", "north_exit", "south_exit"]


def test_the_pages_turn_past_labelled_tracks_without_skipping_any(served, browser):
    url, _, _ = served
    browser.get(url + "/")
    _wait(browser, lambda d: len(d.find_elements("css selector", ".card")) == 12, "the first page of 12 tracks")

    def shown() -> list[int]:  # read in one script: the grid may be redrawn between two WebDriver calls
        return browser.execute_script("return [...document.querySelectorAll('.card')].map((c) => +c.dataset.track)")

    first_page = shown()
    body = browser.find_element("tag name", "body")
    for n in range(3):
        body.send_keys("v")
        _wait(browser, lambda d, n=n: f"track {first_page[n]}: van" in _status(d), f"label {n + 1}")
    # the three labelled tracks left "unlabelled": the next page starts with the 13th track, not past it
    body.send_keys("n")
    _wait(browser, lambda d: shown() and shown()[0] not in first_page, "the next page")
    assert browser.find_element("id", "page-info").text.startswith("10–")
    body.send_keys("p")  # and back to the first page, which now starts at the 4th track
    _wait(browser, lambda d: shown() and shown()[0] == first_page[3], "the first page again")
    assert shown()[:9] == first_page[3:]
