"""Result shards: one video's finished rows in a staging folder, written by any worker, ingested by the driver.

A shard is a folder ``<sha256>-<config_hash[:16]>-<model_sha256[:16]>`` holding one Parquet file per table
(``tracks``, ``track_points``, ``line_crossings``, ``zone_visits``, ``movements``, shaped exactly like the store's
tables, video_id and absolute timestamps included) and ``manifest.json``, a :class:`Shard` (the video with its
stream facts, the row count of every file, timings), which the worker writes and the driver reads back with the
same dataclass: a manifest with a field missing, unknown or of the wrong type is refused. It is built under a
temporary name and renamed into place when complete, so a shard that exists is whole; a worker killed mid-write
leaves only a ``.tmp-`` folder that :func:`remove_stale_temporaries` clears. Shards never open the database: the
driver alone ingests them (:func:`app.store.results.write_video_tables`), each in one transaction.

Neither side holds a long video whole: a :class:`ShardWriter` appends the rows of each window of tracks as a
Parquet row group, and a shard read back gives each table as a :class:`ShardTable`, whose row groups are read
one at a time as they are ingested.

``staging`` is a local folder or a pyarrow filesystem URI (``s3://bucket/prefix``, ``gs://...``,
``hdfs://...``); every node that runs workers must see the same location.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import types
import uuid
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, fields, is_dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Union, get_args, get_origin, get_type_hints

import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq

from app.errors import ConfigError
from app.store.schema import EVENT_TABLES
from app.values import Video

SHARD_FORMAT = 2
"""Version of ``manifest.json``; a shard of another version is recomputed."""
TABLE_NAMES = ("tracks", "track_points", *EVENT_TABLES)
_TEMP_PREFIX = ".tmp-"


def shard_name(video: Video) -> str:
    """The folder name of ``video``'s shard: what its rows depend on, the content, the processing config (its
    tracks' and its events' hashes) and the model."""
    both = hashlib.sha256(f"{video.config_hash}:{video.analytics_hash}".encode()).hexdigest()
    return f"{video.sha256}-{both[:16]}-{(video.model_sha256 or 'none')[:16]}"


class ShardManifestError(ValueError):
    """A ``manifest.json`` that is not a :class:`Shard` of this version."""


@dataclass(frozen=True)
class Shard:
    """A result shard's manifest: the video (with its stream facts and ``frames_decoded``), the rows of each
    table file (name -> count), the worker's wall seconds per stage (:attr:`app.job.lifecycle.VideoOutcome.seconds`)
    and who computed it (``host:pid``)."""

    video: Video
    rows: dict[str, int]
    seconds: dict[str, float]
    worker: str
    format: int = SHARD_FORMAT

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True, default=_encode)

    @classmethod
    def from_json(cls, text: str | bytes) -> Shard:
        """The manifest in ``text``; :class:`ShardManifestError` names the first field missing, unknown or of the
        wrong type (or another format version)."""
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ShardManifestError(f"manifest is not JSON: {exc}") from exc
        if isinstance(data, dict) and data.get("format") != SHARD_FORMAT:
            raise ShardManifestError(f"manifest format {data.get('format')!r}, expected {SHARD_FORMAT}")
        shard = _decode(cls, data, "manifest")
        assert isinstance(shard, Shard)
        return shard


def _encode(value: object) -> str:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, datetime):
        return value.isoformat()
    raise TypeError(f"{type(value).__name__} is not a manifest value")


def _decode(kind: Any, value: Any, where: str) -> Any:
    """``value`` (parsed JSON) as ``kind`` (a dataclass, a ``dict[str, X]``, ``X | None`` or a scalar type)."""
    if isinstance(kind, type) and is_dataclass(kind):
        if not isinstance(value, dict):
            raise ShardManifestError(f"{where}: expected an object, got {type(value).__name__}")
        hints = get_type_hints(kind)
        names = [f.name for f in fields(kind)]
        missing = [name for name in names if name not in value]
        unknown = sorted(set(value) - set(names))
        if missing or unknown:
            raise ShardManifestError(f"{where}: missing fields {missing}, unknown fields {unknown}")
        return kind(**{name: _decode(hints[name], value[name], f"{where}.{name}") for name in names})
    origin = get_origin(kind)
    if origin in (Union, types.UnionType):
        options = get_args(kind)
        if value is None and type(None) in options:
            return None
        (kind,) = [option for option in options if option is not type(None)]
        return _decode(kind, value, where)
    if origin is dict:
        key_kind, value_kind = get_args(kind)
        if not isinstance(value, dict):
            raise ShardManifestError(f"{where}: expected an object, got {type(value).__name__}")
        return {
            _decode(key_kind, k, f"{where}[{k!r}]"): _decode(value_kind, v, f"{where}[{k!r}]") for k, v in value.items()
        }
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind in (Path, datetime) and isinstance(value, str):
        try:
            return Path(value) if kind is Path else datetime.fromisoformat(value)
        except ValueError as exc:
            raise ShardManifestError(f"{where}: {exc}") from exc
    if kind in (str, int, float, bool) and type(value) is kind:
        return value
    raise ShardManifestError(f"{where}: expected {getattr(kind, '__name__', kind)}, got {value!r}")


@dataclass(frozen=True)
class ShardTable:
    """One table of a finished shard, read a row group at a time: iterate for Arrow tables of at most one row
    group each (one window of tracks), in the order they were written."""

    path: str
    filesystem: pafs.FileSystem
    num_rows: int

    def __iter__(self) -> Iterator[pa.Table]:
        with self.filesystem.open_input_file(self.path) as source:
            parquet = pq.ParquetFile(source)
            for group in range(parquet.num_row_groups):
                yield parquet.read_row_group(group)

    def read(self) -> pa.Table:
        """The whole table at once."""
        return pq.read_table(self.path, filesystem=self.filesystem)


def check_staging(staging: str | None, source: str = "scale") -> None:
    """ConfigError, before anything is written, for a staging place no shard could be written to: a URI pyarrow
    cannot open (an unknown scheme, a bucket it cannot reach), or a path that is a file. None: the default.
    ``source``: where the setting came from, for the message (the job file, or the command line)."""
    if staging is None:
        return
    if "://" in staging:
        try:
            pafs.FileSystem.from_uri(staging)
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise ConfigError(f"{source}: scale.staging: {staging!r} cannot be opened: {exc}") from None
    elif Path(staging).exists() and not Path(staging).is_dir():
        raise ConfigError(f"{source}: scale.staging: {staging} is a file, expected a folder for the result shards")


def _filesystem(staging: str) -> tuple[pafs.FileSystem, str]:
    if "://" in str(staging):
        return pafs.FileSystem.from_uri(str(staging))
    return pafs.LocalFileSystem(), os.path.abspath(os.fspath(staging))


class ShardWriter:
    """One video's shard, written as its rows come: :meth:`append` the tables of each window of tracks, then
    :meth:`close` with the video and its timings (or :meth:`abort`).

    Written under a unique temporary name, then renamed at once: readers see a whole shard or none. A shard
    already there (a retried task) is replaced by the new, identical one.
    """

    def __init__(self, staging: str, video: Video) -> None:
        name = shard_name(video)
        self._fs, root = _filesystem(staging)
        self._fs.create_dir(root, recursive=True)
        self._final = f"{root}/{name}"
        self._temp = f"{root}/{_TEMP_PREFIX}{name}-{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self._fs.create_dir(self._temp, recursive=True)
        self._writers: dict[str, pq.ParquetWriter] = {}
        self._counts: dict[str, int] = {}

    def append(self, tables: dict[str, pa.Table]) -> None:
        """Add rows to the shard's tables (name -> Arrow table; a table's first rows fix its schema)."""
        for name in TABLE_NAMES:
            table = tables.get(name)
            if table is None:
                continue
            if name not in self._writers:
                path = f"{self._temp}/{name}.parquet"
                self._writers[name] = pq.ParquetWriter(path, table.schema, filesystem=self._fs)
                self._counts[name] = 0
            writer = self._writers[name]
            writer.write_table(table.cast(writer.schema))
            self._counts[name] += table.num_rows

    def close(self, video: Video, seconds: dict[str, float], worker: str) -> str:
        """Finish the files, write the manifest (``video`` with its stream facts) and move the shard into place;
        returns its location."""
        for writer in self._writers.values():
            writer.close()
        shard = Shard(video, dict(self._counts), seconds, worker)
        with self._fs.open_output_stream(f"{self._temp}/manifest.json") as out:
            out.write(shard.to_json().encode())
        if self._fs.get_file_info(self._final).type != pafs.FileType.NotFound:
            self._fs.delete_dir(self._final)
        self._fs.move(self._temp, self._final)
        return self._final

    def abort(self) -> None:
        """Drop the half-written shard."""
        for writer in self._writers.values():
            try:
                writer.close()
            except (OSError, pa.ArrowException):
                pass
        try:
            self._fs.delete_dir(self._temp)
        except (OSError, FileNotFoundError):
            pass


def write_shard(staging: str, video: Video, tables: dict[str, pa.Table], worker: str = "") -> str:
    """Write one video's tables and manifest as a shard under ``staging`` at once; returns its location."""
    writer = ShardWriter(staging, video)
    writer.append(tables)
    return writer.close(video, {}, worker)


def read_shard(staging: str, video: Video) -> tuple[Shard, dict[str, ShardTable]] | None:
    """The finished shard of ``video`` under ``staging`` (its manifest, and its tables by name), or None when
    there is none or it does not match.

    A shard is only used when its manifest is a :class:`Shard` of this format naming the same content, config,
    camera file and model, and every Parquet file holds the rows the manifest lists (by its footer: the rows
    themselves are read as they are ingested); anything else is deleted, to be recomputed.
    """
    if not shard_exists(staging, video):
        return None
    fs, _ = _filesystem(staging)
    location = shard_location(staging, video)
    try:
        with fs.open_input_stream(f"{location}/manifest.json") as source:
            shard = Shard.from_json(source.read())
        made = shard.video
        if (made.sha256, made.config_hash, made.analytics_hash, made.model_sha256) != (
            video.sha256,
            video.config_hash,
            video.analytics_hash,
            video.model_sha256,
        ):
            raise ValueError("the shard is of another video, config or model")
        tables = {}
        for name, rows in shard.rows.items():
            path = f"{location}/{name}.parquet"
            with fs.open_input_file(path) as source:
                stored = pq.ParquetFile(source).metadata.num_rows
            if stored != rows:
                raise ValueError(f"{name}: {stored} rows, manifest says {rows}")
            tables[name] = ShardTable(path, fs, rows)
    except (OSError, ValueError, pa.ArrowException):
        delete_shard(location, staging)
        return None
    return shard, tables


def shard_exists(staging: str, video: Video) -> bool:
    """Whether ``video``'s shard folder is under ``staging`` (any file system :func:`read_shard` reads)."""
    fs, _ = _filesystem(staging)
    return fs.get_file_info(shard_location(staging, video)).type == pafs.FileType.Directory


def shard_location(staging: str, video: Video) -> str:
    """Where the shard of ``video`` is (or would be) under ``staging``."""
    _, root = _filesystem(staging)
    return f"{root}/{shard_name(video)}"


def delete_shard(location: str, staging: str) -> None:
    """Remove an ingested (or invalid) shard."""
    fs, _ = _filesystem(staging)
    try:
        fs.delete_dir(location)
    except (OSError, FileNotFoundError):
        pass


def remove_stale_temporaries(staging: str, owner_alive: Callable[[int, str], bool]) -> int:
    """Delete half-written shards whose writer (``owner_alive(pid, host)`` says) died; returns how many went."""
    fs, root = _filesystem(staging)
    if fs.get_file_info(root).type != pafs.FileType.Directory:
        return 0
    removed = 0
    for info in fs.get_file_info(pafs.FileSelector(root)):
        if not info.base_name.startswith(_TEMP_PREFIX):
            continue
        # .tmp-<shard name>-<host>-<pid>-<random>; the shard name has exactly two dashes, hosts may have more.
        parts = info.base_name[len(_TEMP_PREFIX) :].split("-")
        host, pid = "-".join(parts[3:-2]), parts[-2]
        if len(parts) < 6 or not pid.isdigit() or owner_alive(int(pid), host):
            continue
        fs.delete_dir(info.path)
        removed += 1
    return removed
