"""A YAML reader for files people write by hand (camera files): plain data only, bounded, unambiguous.

On top of ``yaml.SafeLoader`` (no Python objects), it refuses what such a file never needs and what lets a few
hundred bytes expand to gigabytes or hide a mistake:

- aliases (``*a``): nested anchors are the "billion laughs" bomb, and a camera file has nothing to repeat;
- a key given twice in one mapping (YAML keeps the last silently, so the first edit is lost);
- nesting deeper than :data:`MAX_DEPTH` levels and files over :data:`MAX_BYTES`.

Example::

    data = load_strict_yaml(Path("zones/c010.yaml").read_bytes())
"""

from __future__ import annotations

from typing import Any

import yaml

MAX_BYTES = 1 << 20
"""1 MiB: a camera file with hundreds of lines and polygons is a few KiB."""

MAX_DEPTH = 32
"""Levels of nested lists and mappings (a camera file needs 4: top, lines, a line, its points, a point)."""


class StrictYamlError(ValueError):
    """What is wrong with the document, with the line it is on when known (one line, no value printed)."""


class _StrictLoader(yaml.SafeLoader):
    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise StrictYamlError(f"line {event.start_mark.line + 1}: aliases (*{event.anchor}) are not allowed")
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise StrictYamlError(f"line {mark.line + 1}: nested more than {MAX_DEPTH} levels deep")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, (str, int, float, bool)) and key in seen:
                raise StrictYamlError(f"line {key_node.start_mark.line + 1}: key {str(key)[:40]!r} is given twice")
            seen.add(key if isinstance(key, (str, int, float, bool)) else id(key_node))
        return super().construct_mapping(node, deep)


def load_strict_yaml(content: bytes) -> Any:
    """The plain data of one YAML document (UTF-8). Raises :class:`StrictYamlError` for anything refused above,
    a text that is not UTF-8, or a document that is not valid YAML (the message never repeats the content)."""
    if len(content) > MAX_BYTES:
        raise StrictYamlError(f"more than the {MAX_BYTES:,} bytes a camera file may have")
    try:
        text = content.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise StrictYamlError(f"not a UTF-8 text file (byte {exc.start})") from None
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise StrictYamlError(f"not valid YAML{where}: {problem}") from None
