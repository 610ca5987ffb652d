"""Result shards: one video's finished rows in a staging folder, written by any worker, ingested by the driver.

A shard is a folder ``<sha256>-<config_hash[:16]>-<model_sha256[:16]>`` holding one Parquet file per table
(``tracks``, ``track_points``, ``line_crossings``, ``zone_visits``, ``movements``, shaped exactly like the store's
tables, video_id and absolute timestamps included) and ``manifest.json`` (the video's ``videos`` row facts, the
row count of every file, timings). It is built under a temporary name and renamed into place when complete, so a
shard that exists is whole; a worker killed mid-write leaves only a ``.tmp-`` folder that
:func:`remove_stale_temporaries` clears. Shards never open the database: the driver alone ingests them
(:func:`app.store.results.write_video_tables`), each in one transaction.

``staging`` is a local folder or a pyarrow filesystem URI (``s3://bucket/prefix``, ``gs://...``,
``hdfs://...``); every node that runs workers must see the same location.
"""

from __future__ import annotations

import json
import os
import socket
import uuid
from collections.abc import Callable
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
class Shard:
    """A finished shard as read back: its manifest and its tables (name -> Arrow table)."""

    location: str
    manifest: dict[str, Any]
    tables: dict[str, pa.Table]

    @property
    def rows(self) -> int:
        return sum(t.num_rows for t in self.tables.values())


def _filesystem(staging: str) -> tuple[pafs.FileSystem, str]:
    if "://" in str(staging):
        return pafs.FileSystem.from_uri(str(staging))
    return pafs.LocalFileSystem(), os.path.abspath(os.fspath(staging))


def write_shard(staging: str, key: ShardKey, manifest: dict[str, Any], tables: dict[str, pa.Table]) -> str:
    """Write one video's tables and manifest as a shard under ``staging``; returns its location.

    Written under a unique temporary name, then renamed at once: readers see a whole shard or none. A shard
    already there (a retried task) is replaced by the new, identical one.
    """
    fs, root = _filesystem(staging)
    fs.create_dir(root, recursive=True)
    final = f"{root}/{key.name}"
    temp = f"{root}/{_TEMP_PREFIX}{key.name}-{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    fs.create_dir(temp, recursive=True)
    counts = {}
    for name in TABLE_NAMES:
        table = tables.get(name)
        if table is None:
            continue
        pq.write_table(table, f"{temp}/{name}.parquet", filesystem=fs)
        counts[name] = table.num_rows
    document = {
        "format": SHARD_FORMAT,
        "sha256": key.sha256,
        "config_hash": key.config_hash,
        "model_sha256": key.model_sha256,
        "rows": counts,
        **manifest,
    }
    with fs.open_output_stream(f"{temp}/manifest.json") as out:
        out.write(json.dumps(document, sort_keys=True, default=str).encode())
    if fs.get_file_info(final).type != pafs.FileType.NotFound:
        fs.delete_dir(final)
    fs.move(temp, final)
    return final


def read_shard(staging: str, key: ShardKey) -> Shard | None:
    """The finished shard of ``key`` under ``staging``, or None when there is none or it does not match.

    A shard is only used when its manifest names the same video, config and model and every Parquet file
    holds the rows the manifest lists; anything else is deleted, to be recomputed.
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
            tables[name] = pq.read_table(f"{location}/{name}.parquet", filesystem=fs)
            if tables[name].num_rows != rows:
                raise ValueError(f"{name}: {tables[name].num_rows} rows, manifest says {rows}")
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
        parts = info.base_name[len(_TEMP_PREFIX):].split("-")
        host, pid = "-".join(parts[3:-2]), parts[-2]
        if len(parts) < 6 or not pid.isdigit() or owner_alive(int(pid), host):
            continue
        fs.delete_dir(info.path)
        removed += 1
    return removed
