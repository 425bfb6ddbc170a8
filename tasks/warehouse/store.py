"""Atomic Parquet partitions under ``<root>/tables/<table>/<key>=<value>/...``.

A partition is one Parquet file written to a temporary name and renamed into place, so a killed
writer never leaves a half file where readers look.  Replacing a partition writes the new file
first and only then removes the old ones; readers see the old or the new rows, never neither.
"""

from __future__ import annotations

import json
import os
import re
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from schemas.tables import SchemaError, get_spec, validate

_SAFE = re.compile(r"[^A-Za-z0-9._-]")


def safe_key(value: object) -> str:
    """A partition value as a path component: no separators, no dot-dot."""
    text = _SAFE.sub("_", str(value))
    return text if text not in {"", ".", ".."} else f"_{text}_"


def table_dir(root: Path, table: str) -> Path:
    return root / "tables" / table


def partition_dir(root: Path, table: str, values: Mapping[str, object]) -> Path:
    spec = get_spec(table)
    d = table_dir(root, table)
    for col in spec.partition_by:
        d = d / f"{col}={safe_key(values[col])}"
    return d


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
    root: Path,
    table_name: str,
    table: pa.Table,
    fingerprint: str,
    *,
    metadata: Mapping[str, Any] | None = None,
    replace: bool = True,
    values: Mapping[str, object] | None = None,
) -> Path:
    """Validate ``table`` and write it as the partition its key columns name.

    With ``replace`` the partition's previous files are removed after the new one is in place;
    without it the file is added beside them (append-only tables such as ``stage_runs``).
    ``values`` gives the partition keys of an empty table.
    """
    table = validate(table_name, table)
    vals = dict(values) if values is not None else _partition_values(table_name, table)
    out_dir = partition_dir(root, table_name, vals)
    out_dir.mkdir(parents=True, exist_ok=True)
    name = f"part-{fingerprint[:16]}.parquet" if replace else f"part-{uuid.uuid4().hex}.parquet"
    final = out_dir / name
    meta = {
        b"bridgenav.fingerprint": fingerprint.encode(),
        **{
            f"bridgenav.{k}".encode(): json.dumps(v, default=str).encode()
            for k, v in (metadata or {}).items()
        },
    }
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **meta})
    tmp = out_dir / f".{name}.{uuid.uuid4().hex}.tmp"
    try:
        pq.write_table(table, tmp, compression="zstd")
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)
    if replace:
        for old in out_dir.glob("part-*.parquet"):
            if old != final:
                old.unlink(missing_ok=True)
    return final


def partition_fingerprint(root: Path, table_name: str, values: Mapping[str, object]) -> str | None:
    """Fingerprint recorded in a partition's file, or None when the partition does not exist."""
    d = partition_dir(root, table_name, values)
    files = sorted(d.glob("part-*.parquet")) if d.is_dir() else []
    if not files:
        return None
    meta = pq.read_schema(files[0]).metadata or {}
    fp = meta.get(b"bridgenav.fingerprint")
    return fp.decode() if fp else None


def read_partition(root: Path, table_name: str, values: Mapping[str, object]) -> pa.Table:
    """All rows of one partition, as the declared schema; empty when it does not exist."""
    spec = get_spec(table_name)
    d = partition_dir(root, table_name, values)
    files = sorted(d.glob("part-*.parquet")) if d.is_dir() else []
    if not files:
        return spec.arrow_schema.empty_table()
    return pa.concat_tables([pq.read_table(f, schema=spec.arrow_schema) for f in files])


def read_table(
    root: Path, table_name: str, filters: Any = None, columns: list[str] | None = None
) -> pa.Table:
    """Every partition of a table (optionally filtered with pyarrow's DNF filters), optionally
    only some columns."""
    spec = get_spec(table_name)
    schema = spec.arrow_schema
    files = sorted(table_dir(root, table_name).rglob("part-*.parquet"))
    if not files:
        empty = schema.empty_table()
        return empty.select(columns) if columns else empty
    parts = [pq.read_table(f, schema=schema, filters=filters, columns=columns) for f in files]
    return pa.concat_tables(parts)
