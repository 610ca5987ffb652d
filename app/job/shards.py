"""Result shards: one video's finished rows in a staging folder, written by any worker, ingested by the driver.

A shard is a folder ``<sha256>-<config_hash[:16]>-<model_sha256[:16]>`` holding one Parquet file per table
(``tracks``, ``track_points``, ``line_crossings``, ``zone_visits``, ``movements``, shaped exactly like the store's
tables, video_id and absolute timestamps included) and ``manifest.json`` (the video's ``videos`` row facts, the
row count of every file, timings). It is built under a temporary name and renamed into place when complete, so a
shard that exists is whole; a worker killed mid-write leaves only a ``.tmp-`` folder that
:func:`remove_stale_temporaries` clears. Shards never open the database: the driver alone ingests them
(:func:`app.store.results.write_video_tables`), each in one transaction.

Neither side holds a long video whole: a :class:`ShardWriter` appends the rows of each window of tracks as a
Parquet row group, and a shard read back gives each table as a :class:`ShardTable`, whose row groups are read
one at a time as they are ingested.

``staging`` is a local folder or a pyarrow filesystem URI (``s3://bucket/prefix``, ``gs://...``,
``hdfs://...``); every node that runs workers must see the same location.
"""

from __future__ import annotations

import json
import os
import socket
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq

from app.store.schema import EVENT_TABLES

SHARD_FORMAT = 1
TABLE_NAMES = ("tracks", "track_points", *EVENT_TABLES)
_TEMP_PREFIX = ".tmp-"


@dataclass(frozen=True)
class ShardKey:
    """What a shard's result depends on: the video's content, the processing config and the model."""

    sha256: str
    config_hash: str
    model_sha256: str

    @property
    def name(self) -> str:
        return f"{self.sha256}-{self.config_hash[:16]}-{(self.model_sha256 or 'none')[:16]}"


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


@dataclass(frozen=True)
class Shard:
    """A finished shard as read back: its manifest and its tables (name -> :class:`ShardTable`)."""

    location: str
    manifest: dict[str, Any]
    tables: dict[str, ShardTable]

    @property
    def rows(self) -> int:
        return sum(t.num_rows for t in self.tables.values())


def _filesystem(staging: str) -> tuple[pafs.FileSystem, str]:
    if "://" in str(staging):
        return pafs.FileSystem.from_uri(str(staging))
    return pafs.LocalFileSystem(), os.path.abspath(os.fspath(staging))


class ShardWriter:
    """One video's shard, written as its rows come: :meth:`append` the tables of each window of tracks, then
    :meth:`close` with the manifest (or :meth:`abort`).

    Written under a unique temporary name, then renamed at once: readers see a whole shard or none. A shard
    already there (a retried task) is replaced by the new, identical one.
    """

    def __init__(self, staging: str, key: ShardKey) -> None:
        self.key = key
        self._fs, root = _filesystem(staging)
        self._fs.create_dir(root, recursive=True)
        self._final = f"{root}/{key.name}"
        self._temp = f"{root}/{_TEMP_PREFIX}{key.name}-{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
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

    def close(self, manifest: dict[str, Any]) -> str:
        """Finish the files, write the manifest and move the shard into place; returns its location."""
        for writer in self._writers.values():
            writer.close()
        document = {
            "format": SHARD_FORMAT,
            "sha256": self.key.sha256,
            "config_hash": self.key.config_hash,
            "model_sha256": self.key.model_sha256,
            "rows": self._counts,
            **manifest,
        }
        with self._fs.open_output_stream(f"{self._temp}/manifest.json") as out:
            out.write(json.dumps(document, sort_keys=True, default=str).encode())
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


def write_shard(staging: str, key: ShardKey, manifest: dict[str, Any], tables: dict[str, pa.Table]) -> str:
    """Write one video's tables and manifest as a shard under ``staging`` at once; returns its location."""
    writer = ShardWriter(staging, key)
    writer.append(tables)
    return writer.close(manifest)


def read_shard(staging: str, key: ShardKey) -> Shard | None:
    """The finished shard of ``key`` under ``staging``, or None when there is none or it does not match.

    A shard is only used when its manifest names the same video, config and model and every Parquet file
    holds the rows the manifest lists (by its footer: the rows themselves are read as they are ingested);
    anything else is deleted, to be recomputed.
    """
    fs, root = _filesystem(staging)
    location = f"{root}/{key.name}"
    if fs.get_file_info(location).type != pafs.FileType.Directory:
        return None
    try:
        with fs.open_input_stream(f"{location}/manifest.json") as source:
            manifest = json.loads(source.read())
        if manifest.get("format") != SHARD_FORMAT or (
            manifest.get("sha256"),
            manifest.get("config_hash"),
            manifest.get("model_sha256"),
        ) != (key.sha256, key.config_hash, key.model_sha256):
            raise ValueError("the shard is of another video, config or model")
        tables = {}
        for name, rows in manifest["rows"].items():
            path = f"{location}/{name}.parquet"
            with fs.open_input_file(path) as source:
                stored = pq.ParquetFile(source).metadata.num_rows
            if stored != rows:
                raise ValueError(f"{name}: {stored} rows, manifest says {rows}")
            tables[name] = ShardTable(path, fs, rows)
    except (OSError, ValueError, KeyError, pa.ArrowException):
        delete_shard(location, staging)
        return None
    return Shard(location, manifest, tables)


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
