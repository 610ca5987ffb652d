"""Content hashes of files: videos are keyed by them, models are identified by them."""

from __future__ import annotations

import hashlib
from pathlib import Path


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes, read in 1 MiB blocks (videos can be many GB)."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class FileHashes:
    """:func:`file_sha256` of files, each read once while its size, modification time and inode stay the same:
    a run hashes every video (and the weights) before it decides what to load, and again when it claims them."""

    def __init__(self) -> None:
        self._known: dict[Path, tuple[tuple[int, int, int], str]] = {}

    def sha256(self, path: Path) -> str:
        """Hex SHA-256 of ``path`` (OSError when it cannot be read)."""
        path = Path(path)
        stat = path.stat()
        signature = (stat.st_size, stat.st_mtime_ns, stat.st_ino)
        known = self._known.get(path)
        if known is not None and known[0] == signature:
            return known[1]
        digest = file_sha256(path)
        self._known[path] = (signature, digest)
        return digest
