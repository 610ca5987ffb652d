"""The ONNX Runtime graphs of ``.pt`` weights, exported once and kept on disk for every later run.

Exporting a model to ONNX takes seconds (torch's exporter, then ``onnx`` to add the metadata); ``process`` on a
CPU without bfloat16 runs every video on ONNX Runtime, so each run used to pay that before its first frame. Here
an export is stored under a key of everything the graph depends on (:func:`export_key`: the weights file's
sha256, the letterbox size asked for, the graph's format, the torch and onnx versions, and the source of the
modules that build and export the network, where the opset and the other export settings are written), so a
changed file or setting exports anew and an unchanged one loads the stored graph.

Where (:func:`cache_dir`): ``$TRAFFIC_JOB_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/traffic-job``, else
``~/.cache/traffic-job``; graphs are ``onnx/<key>.<digest>.onnx``, where ``digest`` begins the sha256 of the
file's own bytes. Deleting the folder is always safe (the next run exports again).

Safe to share: a graph is written to a temporary file in the same folder and renamed into place, so no reader
sees half a file; a file whose bytes do not match its digest (truncated or damaged later) is deleted and
exported again; and an exclusive lock per key (``<key>.lock``, ``flock``) makes a second process that wants
the same graph wait for the first one's export instead of doing it twice. A cache folder that cannot be
written (a read-only home) is no error: the graph is exported in memory, as without a cache.

Bounded: each use of a graph sets its file's mtime, and each new export deletes the graphs no run has used for
:data:`UNUSED_DAYS` days (and temporary files left by an export killed a day ago or more), so new weights or a
torch upgrade do not leave the old graphs behind for ever. A graph deleted that a run still wanted is exported
again.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import IO

ENV = "TRAFFIC_JOB_CACHE_DIR"
FORMAT = "raw-maps-1"
"""The graph's contract with :mod:`app.detect.decode` (it ends at the head's raw maps); bumped when that changes."""
DIGEST_CHARS = 16
UNUSED_DAYS = 30
"""A stored graph no run has used for this long is deleted by the next export."""
_DAY_S = 86400.0
_GRAPH_SOURCES = (
    "architectures.py",
    "aifi.py",
    "blocks.py",
    "checkpoint.py",
    "head.py",
    "model.py",
    "onnx_export.py",
    "yolov5_import.py",
)
"""The modules of this package whose code decides what an exported graph computes."""


def cache_dir() -> Path:
    """Where traffic-job keeps what it can rebuild: ``$TRAFFIC_JOB_CACHE_DIR``, ``$XDG_CACHE_HOME/traffic-job``
    or ``~/.cache/traffic-job``."""
    if os.environ.get(ENV):
        return Path(os.environ[ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser() / "traffic-job"


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "none"


def export_key(weights_sha256: str, img_size: int | None) -> str:
    """The cache key of the graph of the weights with this sha256, exported for ``img_size`` (None: the weights'
    own size): hex sha256 of those, :data:`FORMAT`, the torch and onnx versions, and the source of the modules
    that build and export the network (the opset and every export setting are written there). Reads no weights
    and imports neither torch nor onnx."""
    here = Path(__file__).resolve().parent
    source = hashlib.sha256(b"".join((here / name).read_bytes() for name in _GRAPH_SOURCES)).hexdigest()
    fields = {
        "weights": weights_sha256, "img_size": img_size, "format": FORMAT, "torch": _version("torch"),
        "onnx": _version("onnx"), "source": source,
    }  # fmt: skip
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()


def cached_graph(key: str, export: Callable[[], bytes], folder: Path | None = None) -> bytes:
    """The serialised graph stored under ``key`` in ``folder`` (default ``cache_dir() / "onnx"``), or
    ``export()``'s, which is then stored; ``export`` runs at most once across the processes asking at once."""
    folder = Path(folder) if folder is not None else cache_dir() / "onnx"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        lock = (folder / f"{key}.lock").open("a")
    except OSError:
        return export()  # nowhere to keep it: as without a cache
    with lock:
        _lock(lock)
        graph = _stored(folder, key)
        if graph is None:
            graph = export()
            _store(folder, key, graph)
            _prune(folder)
        return graph


def _lock(handle: IO[str]) -> None:
    """Wait for an exclusive ``flock`` on the open file, held until it is closed; none where there is no fcntl
    (Windows: the rename in :func:`_store` still keeps readers from half-written files)."""
    try:
        import fcntl
    except ImportError:
        return
    fcntl.flock(handle, fcntl.LOCK_EX)


def _stored(folder: Path, key: str) -> bytes | None:
    """The stored graph of ``key`` whose bytes match its digest; damaged files are deleted on the way."""
    for path in sorted(folder.glob(f"{key}.*.onnx")):
        try:
            graph = path.read_bytes()
        except OSError:
            continue
        if hashlib.sha256(graph).hexdigest()[:DIGEST_CHARS] == path.name.split(".")[1]:
            with contextlib.suppress(OSError):
                os.utime(path)  # its last use, which keeps it from :func:`_prune`
            return graph
        with contextlib.suppress(OSError):
            path.unlink()
    return None


def _store(folder: Path, key: str, graph: bytes) -> None:
    """Write ``graph`` under its key and digest through a temporary file and a rename; a failure (disk full,
    read-only folder) leaves the cache as it was."""
    final = folder / f"{key}.{hashlib.sha256(graph).hexdigest()[:DIGEST_CHARS]}.onnx"
    try:
        handle, temporary = tempfile.mkstemp(dir=folder, prefix=f".{key}.", suffix=".tmp")
    except OSError:
        return
    try:
        with os.fdopen(handle, "wb") as out:
            out.write(graph)
            out.flush()
            os.fsync(out.fileno())
        os.replace(temporary, final)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(temporary)


def _prune(folder: Path, now: float | None = None) -> None:
    """Delete the graphs in ``folder`` unused for :data:`UNUSED_DAYS` days and export leftovers a day old; the
    lock files stay (empty, and another process may hold one)."""
    now = time.time() if now is None else now
    for pattern, age_s in (("*.onnx", UNUSED_DAYS * _DAY_S), (".*.tmp", _DAY_S)):
        for path in folder.glob(pattern):
            with contextlib.suppress(OSError):
                if now - path.stat().st_mtime > age_s:
                    path.unlink()
