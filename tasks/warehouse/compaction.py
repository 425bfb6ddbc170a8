"""Merging an append-only partition's files, so that a table written one row a run (stage_runs:
every stage of every nightly run) stays a few files instead of one per row.

The merged file is written whole and renamed into place before its inputs are removed; a merge
killed in between leaves rows twice on disk, which readers and views do not show (append-only
tables are read as distinct rows) and the next merge removes.  Callers hold the writer lock or
are the workers of a run that holds it; a row appended meanwhile is a file the merge did not
list, so it stays.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from schemas.tables import get_spec
from tasks.warehouse.failpoints import failpoint
from tasks.warehouse.location import RemoteWarehouse, WarehouseRoot
from tasks.warehouse.store import distinct_rows, partition_files, write_partition

#: An append-only partition holding more files than this is merged into one.
MERGE_ABOVE_FILES = 32


def merge_partition(
    root: WarehouseRoot,
    table_name: str,
    values: Mapping[str, object],
    above: int = MERGE_ABOVE_FILES,
) -> int:
    """Merge the partition's files into one when there are more than ``above``; returns how
    many files were merged (0: left as it was)."""
    spec = get_spec(table_name)
    if not spec.append_only:
        raise ValueError(f"table {table_name} is replaced by partition, not appended to")
    files, fs = partition_files(root, table_name, values)
    if len(files) <= above:
        return 0
    rows = distinct_rows(
        pa.concat_tables(
            [pq.read_table(f, schema=spec.arrow_schema, filesystem=fs) for f in files]
        )
    )
    write_partition(root, table_name, rows, f"merged-{len(files)}", replace=False, values=values)
    failpoint(f"merge:{table_name}:written")
    for f in files:
        if isinstance(root, RemoteWarehouse):
            root.fs.rm_file(f)
        else:
            Path(f).unlink(missing_ok=True)
    return len(files)
