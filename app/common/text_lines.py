"""The lines of a text annotation file, read one way for every format: MOTChallenge, KITTI, VisDrone, YOLO labels.

Each format splits and checks its own fields; what they share is here: the file streamed line by line (a large
MOT file is never held whole), 1-based line numbers for their ``file:line`` messages, blank lines (and, where the
format has them, comment lines) passed over, and a file that cannot be opened or decoded as one
:class:`InputFormatError` ``file: cannot read: ...``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from app.errors import InputFormatError


def text_lines(path: Path, comment: str | None = None) -> Iterator[tuple[int, str]]:
    """``(line number, line)`` of each line of ``path`` that holds something, stripped of surrounding white space;
    a line starting with ``comment`` (e.g. ``"#"``) is passed over too.

    >>> list(text_lines(Path("boxes.txt")))  # doctest: +SKIP
    [(1, '1,2,3,4'), (3, '5,6,7,8')]
    """
    path = Path(path)
    try:
        source = path.open()
    except OSError as exc:
        raise InputFormatError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    with source:
        try:
            for lineno, line in enumerate(source, start=1):
                line = line.strip()
                if line and not (comment and line.startswith(comment)):
                    yield lineno, line
        except (OSError, UnicodeDecodeError) as exc:
            raise InputFormatError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from exc
