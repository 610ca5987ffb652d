"""Camera files in their zones folder: ``<zones_dir>/<camera_id>.yaml`` found for a camera, named for the page's
editor without ever leaving the folder, and replaced atomically with the file's mode and owner kept.

Example::

    zones = find_camera_zones(Path("zones"), "c010")       # None when the camera has no file
    path = camera_path(Path("zones"), "c010")             # ConfigError for "../other"
    write_atomically(path, text.encode())
"""

from __future__ import annotations

import os
import re
import secrets
from pathlib import Path

from app.analytics.zones import CameraZones
from app.camera_file.parse import load_zones
from app.config import camera_id_problem
from app.errors import ConfigError

CAMERA_NAME_MAX = 100
CAMERA_NAME = re.compile(rf"^[A-Za-z0-9][A-Za-z0-9_.-]{{0,{CAMERA_NAME_MAX - 1}}}$")
"""File names (without ``.yaml``) the editor opens or creates: no separators, no leading dot, at most
:data:`CAMERA_NAME_MAX` characters."""


def find_camera_zones(zones_dir: str | Path, camera_id: str) -> CameraZones | None:
    """The zones of ``zones_dir/<camera_id>.yaml``, None when the camera has no file.

    The file's ``camera`` must be ``camera_id``: a copied file left with another camera's id is an error, and so
    is an id that is no file name (``../other``).
    """
    problem = camera_id_problem(camera_id)
    if problem:
        raise ConfigError(f"{zones_dir}: camera {camera_id[:60]!r} {problem}")
    path = Path(zones_dir) / f"{camera_id}.yaml"
    if not path.is_file():
        return None
    zones = load_zones(path)
    if zones.camera != camera_id:
        raise ConfigError(f"{path}: camera: is {zones.camera!r} but the file is named for camera {camera_id!r}")
    return zones


def camera_path(zones_dir: Path, name: str) -> Path:
    """``zones_dir/<name>.yaml`` for a valid ``name``; ConfigError for anything that could leave the folder, and
    for a name taken by something that is not a file (a folder ``x.yaml``)."""
    if isinstance(name, str) and len(name) > CAMERA_NAME_MAX:
        raise ConfigError(f"camera file name {name[:20]!r}... is {len(name)} characters, at most {CAMERA_NAME_MAX}")
    if not isinstance(name, str) or not CAMERA_NAME.fullmatch(name) or ".." in name:
        raise ConfigError(f"camera file name {name!r} must be letters, digits, '_', '-' or '.' (no leading dot)")
    root = Path(zones_dir).resolve()
    path = (root / f"{name}.yaml").resolve()
    if path.parent != root:
        raise ConfigError(f"camera file name {name!r} leaves the zones folder")
    if path.exists() and not path.is_file():
        raise ConfigError(f"{path} is not a file: a camera file cannot be read or written there")
    return path


def write_atomically(path: Path, content: bytes) -> None:
    """Replace ``path`` with ``content`` through a temporary file in the same folder.

    An existing file keeps its permission bits and, where this user may set them, its owner and group (the
    nightly may run as another user that reads it); a new file gets the mode the umask gives (0666 less umask).
    """
    try:
        old = path.stat()
    except FileNotFoundError:
        old = None
    partial = path.with_name(f".{path.name}.{secrets.token_hex(6)}.partial")
    handle = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(handle, "wb") as out:
            if old is not None:
                if (old.st_uid, old.st_gid) != (os.getuid(), os.getgid()):
                    _keep_owner(out.fileno(), old.st_uid, old.st_gid)
                os.fchmod(out.fileno(), old.st_mode & 0o7777)  # after the owner: chown clears set-id bits
            out.write(content)
        os.replace(partial, path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


def _keep_owner(fd: int, uid: int, gid: int) -> None:
    """Give the open file ``fd`` the owner and group ``uid``, ``gid``, or the group alone where only root could
    give it away; neither when this user may set neither (the file is then this user's, with the old mode)."""
    for owner in (uid, -1):
        try:
            os.fchown(fd, owner, gid)
            return
        except PermissionError:
            continue
