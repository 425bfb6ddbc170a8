"""Atomic Parquet partitions under ``<root>/tables/<table>/<key>=<value>/...``.

A partition is one Parquet file written to a temporary name and renamed into place, so a killed
writer never leaves a half file where readers look.  Replacing a partition writes the new file
first and only then removes the old ones; readers see the old or the new rows, never neither.

A remote root (an fsspec URL) gets the same guarantees through fsspec: the file is made whole in
memory and written in one PUT, which object stores apply atomically (elsewhere: a temporary
name, then a rename).
"""

from __future__ import annotations

import json
import os
import re
import time
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from pyarrow.fs import FSSpecHandler, PyFileSystem

from schemas.tables import SchemaError, get_spec, validate
from tasks.warehouse.failpoints import failpoint
from tasks.warehouse.location import RemoteWarehouse, WarehouseRoot

_SAFE = re.compile(r"[^A-Za-z0-9._-]")
PART_GLOB = "part-*.parquet"

#: A temporary Parquet file this old was left by a killed writer.
STALE_TEMP_S = 3600.0


def safe_key(value: object) -> str:
    """A partition value as a path component: no separators, no dot-dot."""
    text = _SAFE.sub("_", str(value))
    return text if text not in {"", ".", ".."} else f"_{text}_"


def partition_parts(table: str, values: Mapping[str, object]) -> list[str]:
    """Path components of a partition below the root: tables, table, key=value ..."""
    spec = get_spec(table)
    return ["tables", table, *(f"{col}={safe_key(values[col])}" for col in spec.partition_by)]


def table_dir(root: Path, table: str) -> Path:
    return root / "tables" / table


def partition_dir(root: Path, table: str, values: Mapping[str, object]) -> Path:
    return root.joinpath(*partition_parts(table, values))


def _partition_values(table_name: str, table: pa.Table) -> dict[str, object]:
    spec = get_spec(table_name)
    values: dict[str, object] = {}
    for col in spec.partition_by:
        uniq = table.column(col).unique().to_pylist()
        if len(uniq) != 1:
            raise SchemaError(f"table {table_name}: a partition needs one {col}, got {uniq[:5]}")
        values[col] = uniq[0]
    return values


def write_partition(
    root: WarehouseRoot,
    table_name: str,
    table: pa.Table,
    fingerprint: str,
    *,
    metadata: Mapping[str, Any] | None = None,
    replace: bool = True,
    values: Mapping[str, object] | None = None,
) -> Path | str:
    """Validate ``table`` and write it as the partition its key columns name.

    With ``replace`` the partition's previous files are removed after the new one is in place;
    without it the file is added beside them (append-only tables such as ``stage_runs``).
    ``values`` gives the partition keys of an empty table.  Returns the file written (a URL
    for a remote root).
    """
    table = validate(table_name, table)
    vals = dict(values) if values is not None else _partition_values(table_name, table)
    name = f"part-{fingerprint[:16]}.parquet" if replace else f"part-{uuid.uuid4().hex}.parquet"
    meta = {
        b"bridgenav.fingerprint": fingerprint.encode(),
        **{
            f"bridgenav.{k}".encode(): json.dumps(v, default=str).encode()
            for k, v in (metadata or {}).items()
        },
    }
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **meta})
    if isinstance(root, RemoteWarehouse):
        return _write_remote(root, partition_parts(table_name, vals), name, table, replace)
    out_dir = partition_dir(root, table_name, vals)
    out_dir.mkdir(parents=True, exist_ok=True)
    final = out_dir / name
    tmp = out_dir / f".{name}.{uuid.uuid4().hex}.tmp"
    try:
        pq.write_table(table, tmp, compression="zstd")
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        failpoint(f"write:{table_name}:temp")
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)
    failpoint(f"write:{table_name}:renamed")
    if replace:
        for old in out_dir.glob(PART_GLOB):
            if old != final:
                old.unlink(missing_ok=True)
    remove_stale_temps(out_dir)
    return final


def remove_stale_temps(folder: Path, older_than_s: float = STALE_TEMP_S) -> int:
    """Delete temporary files a killed writer left behind (readers never see them; a live
    writer renames its own within seconds, so only old ones are taken)."""
    cutoff = time.time() - older_than_s
    removed = 0
    for tmp in folder.glob(".part-*.tmp"):
        try:
            if tmp.stat().st_mtime < cutoff:
                tmp.unlink()
                removed += 1
        except FileNotFoundError:
            continue
    return removed


def _write_remote(
    wh: RemoteWarehouse, parts: list[str], name: str, table: pa.Table, replace: bool
) -> str:
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf, compression="zstd")
    directory = wh.path(*parts)
    wh.put_bytes(f"{directory}/{name}", buf.getvalue().to_pybytes())
    if replace:
        for old in _remote_files(wh, directory):
            if old.rsplit("/", 1)[-1] != name:
                wh.fs.rm_file(old)
    return wh.uri(*parts, name)


def _remote_files(wh: RemoteWarehouse, directory: str, recursive: bool = False) -> list[str]:
    """Part files under ``directory`` (inside ``wh.fs``), listed afresh, sorted."""
    wh.fs.invalidate_cache(directory)
    pattern = f"{directory}/**/{PART_GLOB}" if recursive else f"{directory}/{PART_GLOB}"
    return sorted(str(p) for p in wh.fs.glob(pattern))


def _arrow_fs(wh: RemoteWarehouse) -> PyFileSystem:
    return PyFileSystem(FSSpecHandler(wh.fs))


def partition_files(
    root: WarehouseRoot, table_name: str, values: Mapping[str, object]
) -> tuple[list[str], PyFileSystem | None]:
    if isinstance(root, RemoteWarehouse):
        files = _remote_files(root, root.path(*partition_parts(table_name, values)))
        return files, _arrow_fs(root)
    d = partition_dir(root, table_name, values)
    return [str(f) for f in sorted(d.glob(PART_GLOB))] if d.is_dir() else [], None


def table_files(root: WarehouseRoot, table_name: str) -> list[str]:
    """Every part file of a table (paths inside the root's filesystem), sorted."""
    if isinstance(root, RemoteWarehouse):
        return _remote_files(root, root.path("tables", table_name), recursive=True)
    return [str(f) for f in sorted(table_dir(root, table_name).rglob(PART_GLOB))]


def partition_fingerprint(
    root: WarehouseRoot, table_name: str, values: Mapping[str, object]
) -> str | None:
    """Fingerprint recorded in a partition's files, or None when the partition does not exist
    or its files disagree (a replace killed before removing the old file: not current)."""
    files, fs = partition_files(root, table_name, values)
    found = {
        (pq.read_schema(f, filesystem=fs).metadata or {}).get(b"bridgenav.fingerprint")
        for f in files
    }
    fp = found.pop() if len(found) == 1 else None
    return fp.decode() if fp else None


def read_partition(
    root: WarehouseRoot,
    table_name: str,
    values: Mapping[str, object],
    columns: Sequence[str] | None = None,
) -> pa.Table:
    """All rows of one partition, as the declared schema (only ``columns`` of it when given);
    empty when it does not exist."""
    spec = get_spec(table_name)
    schema = spec.arrow_schema
    if columns is not None:
        schema = pa.schema([schema.field(c) for c in columns])
    files, fs = partition_files(root, table_name, values)
    if not files:
        return schema.empty_table()
    rows = pa.concat_tables(
        [
            pq.read_table(f, schema=spec.arrow_schema, columns=columns, filesystem=fs)
            for f in files
        ]
    )
    return distinct_rows(rows) if spec.append_only else rows


def distinct_rows(table: pa.Table) -> pa.Table:
    """Each distinct row once, in first-seen order (an append-only table's rows are unique, so
    only a merge killed before removing its inputs leaves copies)."""
    if table.num_rows < 2:
        return table
    uniq = table.group_by(table.column_names, use_threads=False).aggregate([])
    return uniq.select(table.column_names).cast(table.schema)


def _may_match(path: str, partition_by: tuple[str, ...], filters: Any) -> bool:
    """False when a file's partition folders contradict an equality or membership test of a
    conjunctive filter list, so reads skip the file instead of reading and dropping its rows."""
    if not filters or not all(isinstance(f, tuple) for f in filters):
        return True
    folders = dict(p.split("=", 1) for p in path.replace("\\", "/").split("/") if "=" in p)
    for col, op, value in filters:
        if col not in partition_by or col not in folders:
            continue
        if op in ("=", "==") and folders[col] != safe_key(value):
            return False
        if op == "in" and folders[col] not in {safe_key(v) for v in value}:
            return False
    return True


def read_table(
    root: WarehouseRoot, table_name: str, filters: Any = None, columns: list[str] | None = None
) -> pa.Table:
    """Every partition of a table (optionally filtered with pyarrow's DNF filters), optionally
    only some columns."""
    spec = get_spec(table_name)
    schema = spec.arrow_schema
    files = [f for f in table_files(root, table_name)
             if _may_match(f, spec.partition_by, filters)]
    if not files:
        empty = schema.empty_table()
        return empty.select(columns) if columns else empty
    fs = _arrow_fs(root) if isinstance(root, RemoteWarehouse) else None
    # An append-only table's rows are made distinct whole, then the columns asked for taken.
    read_columns = None if spec.append_only else columns
    rows = pa.concat_tables([
        pq.read_table(f, schema=schema, filters=filters, columns=read_columns, filesystem=fs)
        for f in files
    ])
    if not spec.append_only:
        return rows
    rows = distinct_rows(rows)
    return rows.select(columns) if columns else rows
