"""The page against hostile or odd camera files and requests (issue 30): strict YAML only, the CLI's validation on
the bytes written, modes and owners kept, printable ids, one-line 400s, every-interface serving, a busy port."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from click.testing import CliRunner

from app.camera_file.strict_yaml import MAX_BYTES
from app.cli import main
from app.config import UiConfig
from app.store.database import Database
from app.ui.server import create_app

TOKEN = "hardening-token"
AUTH = {"X-Traffic-Job-Token": TOKEN}
SAOYAN = Path(__file__).resolve().parents[2] / "zones" / "saoyan.yaml"
ALIAS_BOMB = (
    "camera: bomb\nframe_size: [640, 360]\na0: &a0 [x, x, x, x, x, x, x, x, x]\n"
    + "".join(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 7))
    + "name: *a6\n"
)
"""Under 1 KB whose ``name`` is 9**7 (4.8 million) strings to a plain YAML loader: printing it in the error
message took seconds and hundreds of MB (one level more: nine times that)."""


@pytest.fixture()
def zones_dir(tmp_path: Path) -> Path:
    folder = tmp_path / "zones"
    folder.mkdir()
    shutil.copy(SAOYAN, folder / "saoyan.yaml")
    return folder


@pytest.fixture()
def database(tmp_path: Path) -> Path:
    path = tmp_path / "traffic.duckdb"
    Database(path).ensure_schema()
    return path


@pytest.fixture()
def client(database: Path, zones_dir: Path):
    return create_app(UiConfig(database, zones_dir, None, "tester", token=TOKEN)).test_client()


def _edited_saoyan(client) -> dict:
    body = client.get("/api/zones/saoyan").get_json()
    body["lines"][0]["directions"] = ["down", "up"]
    return body


def test_alias_bomb_in_a_camera_file_is_refused_quickly_by_every_route(client, zones_dir):
    (zones_dir / "bomb.yaml").write_text(ALIAS_BOMB)
    assert len(ALIAS_BOMB) < 1000
    shown = client.get("/api/zones/bomb").get_json()
    assert "aliases (*a0) are not allowed" in shown["invalid"]
    assert client.get("/api/frame/bomb.jpg").status_code == 404  # no video stored; the file is not expanded
    saved = client.post("/api/zones/bomb", json={"frame_size": [640, 360]}, headers=AUTH)
    assert saved.status_code == 400 and "aliases" in saved.get_json()["error"]
    assert (zones_dir / "bomb.yaml").read_text() == ALIAS_BOMB


def test_save_keeps_the_camera_file_mode_and_owner(client, zones_dir):
    path = zones_dir / "saoyan.yaml"
    path.chmod(0o644)
    if os.geteuid() == 0:
        os.chown(path, 4242, 4343)
    response = client.post("/api/zones/saoyan", json=_edited_saoyan(client), headers=AUTH)
    assert response.status_code == 200 and response.get_json()["saved"] is True
    assert "[down, up]" in path.read_text()
    assert path.stat().st_mode & 0o7777 == 0o644
    if os.geteuid() == 0:  # only root can hand a file to another owner, so only then is there one to keep
        assert (path.stat().st_uid, path.stat().st_gid) == (4242, 4343)
    assert [p.name for p in zones_dir.iterdir()] == ["saoyan.yaml"]  # no temporary file left


def test_a_new_camera_file_gets_the_mode_of_the_umask(client, zones_dir):
    old = os.umask(0o027)
    try:
        response = client.post("/api/zones/newcam", json={"frame_size": [640, 360]}, headers=AUTH)
    finally:
        os.umask(old)
    assert response.status_code == 200
    assert (zones_dir / "newcam.yaml").stat().st_mode & 0o7777 == 0o640


def test_save_runs_the_cli_validation_on_the_bytes_written_size_included(client, zones_dir):
    """JSON ``1E300`` becomes a 301-digit YAML integer: a body far under the 1 MiB request limit gives a file over
    the 1 MiB a camera file may have, which ``zones validate`` refuses, so the page must too (it
    is refused for its size before its out-of-frame points are looked at)."""
    points = ",".join(f"[{k}E300,{k}E300]" for k in range(1, 10))
    lines = ",".join(f'{{"id":"l{i}","points":[{points}],"directions":["a","b"]}}' for i in range(200))
    body = f'{{"frame_size":[640,360],"lines":[{lines}]}}'
    assert len(body) < MAX_BYTES // 10
    response = client.post("/api/zones/big", data=body, content_type="application/json", headers=AUTH)
    assert response.status_code == 400
    assert f"more than the {MAX_BYTES:,} bytes" in response.get_json()["error"]
    assert not (zones_dir / "big.yaml").exists()


@pytest.mark.parametrize("bad_id", ["\ud800", "\u0000", "main\nroad", "a\x1bb", "del\x7f"])
def test_unprintable_line_ids_are_refused_on_save(client, zones_dir, bad_id):
    body = _edited_saoyan(client)
    body["lines"][0]["id"] = bad_id
    before = (zones_dir / "saoyan.yaml").read_bytes()
    response = client.post("/api/zones/saoyan", data=json.dumps(body), content_type="application/json", headers=AUTH)
    assert response.status_code == 400
    error = response.get_json()["error"]
    assert "lines[0].id" in error and "unprintable character" in error and "\n" not in error
    assert (zones_dir / "saoyan.yaml").read_bytes() == before


def test_a_camera_name_with_a_trailing_newline_is_refused(client):
    response = client.get("/api/zones/saoyan%0A")
    assert response.status_code == 400 and "camera file name" in response.get_json()["error"]
    assert client.post("/api/zones/x%0A", json={"frame_size": [10, 10]}, headers=AUTH).status_code == 400


def test_deeply_nested_json_is_a_one_line_400(client):
    body = "[" * 100_000 + "]" * 100_000
    for url in ("/api/zones/deep", "/api/labels"):
        response = client.post(url, data=body, content_type="application/json", headers=AUTH)
        assert response.status_code == 400, url
        assert response.get_json() == {"error": "the request body is nested too deeply"}


def test_unreadable_camera_files_and_folders_give_one_line_400s_not_500(client, zones_dir):
    (zones_dir / "latin.yaml").write_bytes(b"camera: caf\xe9\nframe_size: [10, 10]\n")
    (zones_dir / "twice.yaml").write_text("camera: twice\nframe_size: [10, 10]\nframe_size: [20, 20]\n")
    (zones_dir / "x.yaml").mkdir()
    assert "not a UTF-8 text file" in client.get("/api/zones/latin").get_json()["invalid"]
    cases = {
        "latin": "not a UTF-8 text file (byte 11)",
        "twice": "line 3: key 'frame_size' is given twice",
        "x": "is not a file",
    }
    for name, message in cases.items():
        response = client.post(f"/api/zones/{name}", json={"frame_size": [10, 10]}, headers=AUTH)
        assert response.status_code == 400, name
        error = response.get_json()["error"]
        assert message in error and "\n" not in error, name
    assert client.get("/api/zones/x").status_code == 400
    assert client.get("/api/cameras").get_json()["files"] == ["latin", "saoyan", "twice"]
    assert (zones_dir / "x.yaml").is_dir()


def _get(url: str, host: str | None = None) -> int:
    request = urllib.request.Request(url, headers={"Host": host} if host else {})
    try:
        with urllib.request.urlopen(request, timeout=10) as response:
            return response.status
    except urllib.error.HTTPError as exc:
        return exc.code


@pytest.mark.parametrize("every", ["0.0.0.0", "::"])
def test_serving_on_every_interface_answers_the_machines_own_addresses_but_not_other_names(database, zones_dir, every):
    """127.0.0.2 stands for the machine's real address: a local address that is not in the loopback list (on
    ``::`` it arrives as ``::ffff:127.0.0.2``)."""
    if every == "::" and not socket.has_dualstack_ipv6():
        pytest.skip("no dual-stack IPv6 here")
    server = subprocess.Popen(
        [sys.executable, "-m", "app", "ui", "--db", str(database), "--zones", str(zones_dir), "--host", every,
         "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    try:
        line = server.stdout.readline()
        shown = f"[{every}]" if ":" in every else every
        assert f"traffic-job ui on http://{shown}:" in line, line
        port = int(line.split(f"{shown}:", 1)[1].split("/", 1)[0])
        assert _get(f"http://127.0.0.2:{port}/zones") == 200
        assert _get(f"http://127.0.0.1:{port}/zones") == 200
        assert _get(f"http://127.0.0.2:{port}/zones", host=f"rebound.example:{port}") == 403
        assert _get(f"http://127.0.0.2:{port}/zones", host=f"127.0.0.3:{port}") == 403  # not where it arrived
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_a_port_already_in_use_is_a_one_line_error_with_exit_2(database, zones_dir):
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    try:
        port = busy.getsockname()[1]
        result = CliRunner().invoke(main, ["ui", "--db", str(database), "--zones", str(zones_dir), "--port", str(port)])
    finally:
        busy.close()
    assert result.exit_code == 2, result.output
    assert f"cannot serve on 127.0.0.1 port {port}" in result.output
    assert "Traceback" not in result.output
