"""The DuckDB catalog: one view per table over its Parquet files, for analysts and metrics SQL.

The catalog file is machine-local state (``<state dir>/bridgenav.duckdb``; for a local
warehouse that is the warehouse itself).  For an object-store warehouse its views read
``<protocol>://...`` globs through fsspec, so every connection needs the warehouse's
filesystem registered: open it with :func:`connect`, e.g. ``connect("s3://bucket/wh")``.
"""

from __future__ import annotations

from pathlib import Path

import duckdb
import pyarrow as pa

from schemas.tables import TABLES, TableSpec
from tasks.warehouse.location import RemoteWarehouse, WarehouseRoot, open_warehouse, state_dir
from tasks.warehouse.store import PART_GLOB, table_dir, table_files

CATALOG_NAME = "bridgenav.duckdb"


def duckdb_type(t: pa.DataType) -> str:
    if pa.types.is_string(t):
        return "VARCHAR"
    if pa.types.is_binary(t):
        return "BLOB"
    if pa.types.is_int64(t):
        return "BIGINT"
    if pa.types.is_int32(t):
        return "INTEGER"
    if pa.types.is_float32(t):
        return "FLOAT"
    if pa.types.is_float64(t):
        return "DOUBLE"
    if pa.types.is_boolean(t):
        return "BOOLEAN"
    if pa.types.is_fixed_size_list(t):
        return f"{duckdb_type(t.value_type)}[{t.list_size}]"
    if pa.types.is_list(t):
        return f"{duckdb_type(t.value_type)}[]"
    raise TypeError(f"no DuckDB type for {t}")


def _glob(root: WarehouseRoot, table: str) -> str | None:
    """The read_parquet glob of a table's files, or None when it has none yet."""
    if isinstance(root, RemoteWarehouse):
        return root.uri("tables", table, "**", PART_GLOB) if table_files(root, table) else None
    d = table_dir(root, table)
    if d.is_dir() and any(d.rglob(PART_GLOB)):
        return (d / "**" / PART_GLOB).as_posix()
    return None


def create_view(con: duckdb.DuckDBPyConnection, root: WarehouseRoot, spec: TableSpec) -> None:
    """The table's view with the current schema's columns and types. A column none of the
    table's files has yet (files written under an older schema version, before the stage that
    writes them ran again) reads as NULL rather than breaking the view."""
    glob = _glob(root, spec.name)
    if glob is None:
        cols = ", ".join(f"CAST(NULL AS {duckdb_type(f.type)}) AS {f.name}" for f in spec.schema)
        con.execute(f"CREATE OR REPLACE VIEW {spec.name} AS SELECT {cols} WHERE false")
        return
    quoted = glob.replace("'", "''")
    source = f"read_parquet('{quoted}', hive_partitioning = false, union_by_name = true)"
    present = {row[0] for row in con.execute(f"DESCRIBE SELECT * FROM {source}").fetchall()}
    casts = ", ".join(
        f"CAST({f.name if f.name in present else 'NULL'} AS {duckdb_type(f.type)}) AS {f.name}"
        for f in spec.schema
    )
    distinct = "DISTINCT " if spec.append_only else ""
    con.execute(f"CREATE OR REPLACE VIEW {spec.name} AS SELECT {distinct}{casts} FROM {source}")


def attach_filesystem(con: duckdb.DuckDBPyConnection, root: WarehouseRoot) -> None:
    """Let ``con`` read a remote warehouse's files (a no-op for a local one)."""
    if isinstance(root, RemoteWarehouse):
        con.register_filesystem(root.fs)


def catalog_path(root: WarehouseRoot) -> Path:
    return state_dir(root) / CATALOG_NAME


def refresh_catalog(root: WarehouseRoot) -> Path:
    """Create or refresh every view; tables with no files yet get an empty, typed view."""
    state_dir(root).mkdir(parents=True, exist_ok=True)
    path = catalog_path(root)
    con = duckdb.connect(str(path))
    try:
        attach_filesystem(con, root)
        for spec in TABLES.values():
            create_view(con, root, spec)
    finally:
        con.close()
    return path


def connect(root: WarehouseRoot | str, read_only: bool = True) -> duckdb.DuckDBPyConnection:
    """A connection to the catalog; ``root`` may be a path or a warehouse URL."""
    where = open_warehouse(root) if isinstance(root, str) else root
    path = catalog_path(where)
    if not path.exists():
        refresh_catalog(where)
    con = duckdb.connect(str(path), read_only=read_only)
    attach_filesystem(con, where)
    return con
