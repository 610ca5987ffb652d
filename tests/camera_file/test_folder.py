"""Finding a camera's file in the zones folder."""

from __future__ import annotations

import pytest

from app.camera_file import camera_path, find_camera_zones, write_atomically
from app.errors import ConfigError
from tests.camera_file.helpers import write


def test_a_camera_id_that_is_a_path_reads_no_file(tmp_path, example):
    write(tmp_path, example, "c010.yaml")
    inner = tmp_path / "zones"
    inner.mkdir()
    with pytest.raises(ConfigError, match=r"camera '\.\./c010' is not a valid camera id"):
        find_camera_zones(inner, "../c010")


def test_find_camera_zones(tmp_path, example):
    assert find_camera_zones(tmp_path, "c010") is None
    write(tmp_path, example, "c010.yaml")
    assert find_camera_zones(tmp_path, "c010").camera == "c010"
    write(tmp_path, example, "c011.yaml")
    with pytest.raises(ConfigError, match=r"c011\.yaml: camera: is 'c010'"):
        find_camera_zones(tmp_path, "c011")


@pytest.mark.parametrize("name", ["../c010", ".hidden", "a/b", "a..b", "", "x" * 101, "c010\n"])
def test_the_editors_file_names_cannot_leave_the_zones_folder(tmp_path, name):
    with pytest.raises(ConfigError, match="camera file name"):
        camera_path(tmp_path, name)


def test_a_name_too_long_is_refused_as_too_long(tmp_path):
    with pytest.raises(ConfigError, match=r"is 300 characters, at most 100"):
        camera_path(tmp_path, "x" * 300)


def test_a_folder_named_like_a_camera_file_is_refused_and_a_plain_name_is_inside(tmp_path):
    assert camera_path(tmp_path, "cam_1.v2") == (tmp_path / "cam_1.v2.yaml").resolve()
    (tmp_path / "taken.yaml").mkdir()
    with pytest.raises(ConfigError, match="is not a file"):
        camera_path(tmp_path, "taken")


def test_write_atomically_replaces_the_file_and_keeps_its_mode(tmp_path):
    path = tmp_path / "c010.yaml"
    path.write_text("old")
    path.chmod(0o640)
    write_atomically(path, b"new")
    assert path.read_bytes() == b"new" and path.stat().st_mode & 0o777 == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["c010.yaml"]
