"""The DuckDB catalog: one view per table over its Parquet files, for analysts and metrics SQL."""

from __future__ import annotations

from pathlib import Path

import duckdb
import pyarrow as pa

from schemas.tables import TABLES, TableSpec
from tasks.warehouse.store import table_dir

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


def view_sql(root: Path, spec: TableSpec) -> str:
    d = table_dir(root, spec.name)
    cols = ", ".join(f"CAST(NULL AS {duckdb_type(f.type)}) AS {f.name}" for f in spec.schema)
    if d.is_dir() and any(d.rglob("part-*.parquet")):
        glob = (d / "**" / "part-*.parquet").as_posix().replace("'", "''")
        casts = ", ".join(
            f"CAST({f.name} AS {duckdb_type(f.type)}) AS {f.name}" for f in spec.schema
        )
        return (
            f"CREATE OR REPLACE VIEW {spec.name} AS SELECT {casts} FROM "
            f"read_parquet('{glob}', hive_partitioning = false, union_by_name = true)"
        )
    return f"CREATE OR REPLACE VIEW {spec.name} AS SELECT {cols} WHERE false"


def catalog_path(root: Path) -> Path:
    return root / CATALOG_NAME


def refresh_catalog(root: Path) -> Path:
    """Create or refresh every view; tables with no files yet get an empty, typed view."""
    root.mkdir(parents=True, exist_ok=True)
    path = catalog_path(root)
    con = duckdb.connect(str(path))
    try:
        for spec in TABLES.values():
            con.execute(view_sql(root, spec))
    finally:
        con.close()
    return path


def connect(root: Path, read_only: bool = True) -> duckdb.DuckDBPyConnection:
    path = catalog_path(root)
    if not path.exists():
        refresh_catalog(root)
    return duckdb.connect(str(path), read_only=read_only)
