"""Finding a camera's file in the zones folder."""

from __future__ import annotations

import pytest

from app.camera_file import find_camera_zones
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
