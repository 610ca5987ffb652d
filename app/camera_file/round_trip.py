"""Camera files as the zone editor reads and writes them: only the nodes it changed, comments and the rest kept.

The page sends the whole editable content (frame size, anchor, lines, polygons); :func:`edit_camera_text` applies
it to a ruamel.yaml round-trip tree of the file, touching a node only where its value differs, and dumps it with
the file's own indentation. So a save with no edit gives back the file byte for byte, and blocks the page does not
edit (``calibration``, ``name``, comments) stay as they were. The file is read through the one strict YAML reader
first (:func:`camera_text`: no aliases, no repeated keys, UTF-8, bounded), so the round trip never parses what
``traffic-job zones validate`` refuses, and :func:`save_edit` checks the bytes to write with the very validation
that command runs (:func:`app.camera_file.parse.parse_camera_bytes`) before it writes them, atomically, inside
the zones folder, keeping the file's mode and owner (:func:`app.camera_file.folder.write_atomically`).

Example::

    old = camera_text(read_camera_bytes(path), str(path))
    text = edit_camera_text(old, {"frame_size": [640, 360], "lines": [...], "polygons": [...]})
    zones = parse_camera_bytes(text.encode(), "zones/synth.yaml")      # ConfigError with the same message as the CLI
    zones, changed = save_edit(camera_path(zones_dir, "synth"), content, "synth")     # all of the above, written
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq
from ruamel.yaml.util import load_yaml_guess_indent

from app.analytics.zones import CameraZones
from app.camera_file.folder import write_atomically
from app.camera_file.parse import parse_camera_bytes, read_camera_bytes, strict_data
from app.errors import ConfigError

_LINE_FIELDS = ("id", "points", "directions", "classes")
_POLYGON_FIELDS = ("id", "points", "roles", "classes")


def _round_trip(text: str) -> tuple[YAML, Any]:
    """A round-trip YAML instance set to the indentation ``text`` uses, and the tree of ``text`` (parsed once: the
    indentation is guessed from the lines while that same instance loads them)."""
    handler = YAML()
    handler.preserve_quotes = True
    handler.width = 4096
    tree, indent, block_seq_indent = load_yaml_guess_indent(text, yaml=handler) if text.strip() else (None, 2, 0)
    indent, block_seq_indent = indent or 2, block_seq_indent or 0
    handler.indent(mapping=max(2, indent - block_seq_indent), sequence=indent, offset=block_seq_indent)
    return handler, tree


def _number(value: Any) -> int | float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"expected a finite number, got {value!r}")
    return int(value) if float(value).is_integer() else float(value)


def _flow(items: list[Any]) -> CommentedSeq:
    seq = CommentedSeq(items)
    seq.fa.set_flow_style()
    return seq


def _points_node(points: list[Any]) -> CommentedSeq:
    return _flow([_flow([_number(x), _number(y)]) for x, y in points])


def _same(node: Any, value: Any) -> bool:
    """Whether a YAML node holds ``value`` (numbers compared as numbers: 80 equals 80.0)."""
    if isinstance(value, list):
        return isinstance(node, list) and len(node) == len(value) and all(_same(n, v) for n, v in zip(node, value))
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return isinstance(node, (int, float)) and not isinstance(node, bool) and float(node) == float(value)
    return node == value


def _set(mapping: CommentedMap, key: str, value: Any, as_node: Callable[[Any], Any]) -> None:
    """Set ``mapping[key]`` unless it already holds ``value``; None removes the key."""
    if value is None:
        if key in mapping:
            del mapping[key]
        return
    if key in mapping and _same(mapping[key], value):
        return
    mapping[key] = as_node(value)


def _entries(tree: CommentedMap, key: str, wanted: list[dict[str, Any]], fields: tuple[str, ...]) -> None:
    """Make ``tree[key]`` the list ``wanted``, reusing (and so keeping the comments of) entries with the same id.

    An entry renamed in place (a new id where the file's entry at that position has an id the page no longer
    sends) is the same entry under its new name, and keeps its comments too."""
    if not wanted:
        if key in tree and tree[key]:
            del tree[key]
        return
    existing = tree.get(key) if isinstance(tree.get(key), list) else []
    by_id = {e.get("id"): e for e in existing if isinstance(e, CommentedMap)}  # the round trip's mappings
    wanted_ids = {item["id"] for item in wanted}
    entries = []
    for index, item in enumerate(wanted):
        entry = by_id.pop(item["id"], None)  # pop: a repeated id gets a new entry, which validation then names
        if entry is None and index < len(existing):
            in_place = existing[index]
            old_id = in_place.get("id") if isinstance(in_place, CommentedMap) else None
            if old_id not in wanted_ids and by_id.get(old_id) is in_place:
                entry = by_id.pop(old_id)
        if entry is None:
            entry = CommentedMap()
        for field_name in fields:
            value = item.get(field_name)
            if field_name == "points":
                try:
                    _set(entry, field_name, value, _points_node)
                except ConfigError as exc:
                    raise ConfigError(f"{key}[{index}].points: {exc}") from None
            elif field_name == "id":
                _set(entry, field_name, value, str)
            else:
                _set(entry, field_name, value, lambda names: _flow([str(n) for n in names]))
        entries.append(entry)
    if len(existing) == len(entries) and all(a is b for a, b in zip(existing, entries)):
        return
    if isinstance(tree.get(key), CommentedSeq):
        seq = tree[key]
        del seq[:]
        seq.extend(entries)
    else:
        tree[key] = CommentedSeq(entries)


def edit_camera_text(text: str, content: dict[str, Any], camera: str | None = None) -> str:
    """``text`` (a camera file, or "" for a new one named ``camera``) with the editable ``content`` applied.

    content: ``frame_size`` [w, h], ``anchor`` (optional), ``lines`` [{id, points, directions, classes}],
    ``polygons`` [{id, points, roles, classes}] (``classes`` None: every class). Keys the page does not send
    and nodes whose value is unchanged are left exactly as they were.
    """
    handler, tree = _round_trip(text)
    if tree is None:
        tree = CommentedMap()
        tree["camera"] = camera or "camera"
    if not isinstance(tree, CommentedMap):
        raise ConfigError("the camera file is not a mapping at its top level; fix it by hand first")
    try:
        _set(tree, "frame_size", content.get("frame_size"), lambda v: _flow([_number(x) for x in v]))
    except ConfigError as exc:
        raise ConfigError(f"frame_size: {exc}") from None
    anchor = content.get("anchor")
    if anchor is not None and ("anchor" in tree or anchor != "bottom_center"):
        _set(tree, "anchor", anchor, str)
    _entries(tree, "lines", content.get("lines") or [], _LINE_FIELDS)
    _entries(tree, "polygons", content.get("polygons") or [], _POLYGON_FIELDS)
    out = io.StringIO()
    handler.dump(tree, out)
    return out.getvalue()


def camera_text(content: bytes, source: str) -> str:
    """The text of camera-file bytes the strict YAML reader accepts (the round trip then parses only plain,
    bounded YAML); ConfigError naming ``source`` with that reader's message."""
    strict_data(content, source)
    return content.decode("utf-8")


def save_edit(path: Path, content: dict[str, Any], camera: str) -> tuple[CameraZones, bool]:
    """Apply the page's ``content`` to the camera file ``path`` (a new file for ``camera`` when there is none),
    and write it when the validation of ``traffic-job zones validate`` accepts the very bytes to write and they
    differ from the file's. Returns the zones saved and whether the file changed; ConfigError, with nothing
    written, for content the validation refuses."""
    old = camera_text(read_camera_bytes(path), str(path)) if path.is_file() else ""
    text = edit_camera_text(old, content, camera=camera)
    data = text.encode("utf-8")  # ruamel writes any unprintable character as an escape: always encodable
    zones = parse_camera_bytes(data, str(path))
    if text != old:
        write_atomically(path, data)
    return zones, text != old
