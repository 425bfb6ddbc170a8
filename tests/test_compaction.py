"""stage_runs stays a few files however many runs append to it; a merge killed half-way shows
no row twice and the next merge cleans up."""

from __future__ import annotations

import multiprocessing
import os
import uuid
from pathlib import Path

import pyarrow as pa

from tasks.warehouse.catalog import connect, refresh_catalog
from tasks.warehouse.compaction import MERGE_ABOVE_FILES, merge_partition
from tasks.warehouse.failpoints import ENV_VAR
from tasks.warehouse.location import RemoteWarehouse, WarehouseRoot, open_warehouse
from tasks.warehouse.stages import StageKey, StageOutcome, record_stage_run
from tasks.warehouse.store import partition_dir, read_table, table_files, write_partition

VALUES = {"env_id": "home", "stage": "segment"}


def _record(root: WarehouseRoot, i: int) -> None:
    outcome = StageOutcome("segment", f"{i:064d}", cached=i % 2 == 1, n_rows=i)
    record_stage_run(root, StageKey("home", "r1", "log1"), outcome, {"p": i}, {"frames": "f"},
                     0, started_ns=1_000 + i)


def _files(root: Path) -> list[Path]:
    return sorted(partition_dir(root, "stage_runs", VALUES).glob("part-*.parquet"))


def _view_count(root: Path) -> int:
    refresh_catalog(root)
    con = connect(root)
    try:
        row = con.execute("SELECT count(*) FROM stage_runs").fetchone()
        assert row is not None
        return int(row[0])
    finally:
        con.close()


def test_many_runs_stay_few_files_with_every_row_once(tmp_path: Path) -> None:
    n = MERGE_ABOVE_FILES + 9
    for i in range(n):
        _record(tmp_path, i)
    assert len(_files(tmp_path)) <= MERGE_ABOVE_FILES
    runs = read_table(tmp_path, "stage_runs")
    assert sorted(runs["n_rows"].to_pylist()) == list(range(n))
    assert _view_count(tmp_path) == n
    some = read_table(tmp_path, "stage_runs", columns=["status"])
    assert some.column_names == ["status"] and some.num_rows == n


def _merge_and_die(root: str) -> None:
    os.environ[ENV_VAR] = "merge:stage_runs:written"
    merge_partition(Path(root), "stage_runs", VALUES, above=3)


def test_a_merge_killed_before_removing_its_inputs_shows_no_row_twice(tmp_path: Path) -> None:
    for i in range(6):
        _record(tmp_path, i)
    assert len(_files(tmp_path)) == 6
    child = multiprocessing.get_context("fork").Process(target=_merge_and_die,
                                                       args=(str(tmp_path),))
    child.start()
    child.join()
    assert child.exitcode == -9
    assert len(_files(tmp_path)) == 7  # the merged file beside all of its inputs
    assert read_table(tmp_path, "stage_runs").num_rows == 6
    assert _view_count(tmp_path) == 6
    assert merge_partition(tmp_path, "stage_runs", VALUES, above=3) == 7
    assert len(_files(tmp_path)) == 1 and read_table(tmp_path, "stage_runs").num_rows == 6


def test_identical_rows_written_twice_read_once(tmp_path: Path) -> None:
    _record(tmp_path, 1)
    row = read_table(tmp_path, "stage_runs")
    write_partition(tmp_path, "stage_runs", row, "x" * 64, replace=False)
    assert len(_files(tmp_path)) == 2
    assert read_table(tmp_path, "stage_runs").num_rows == 1
    assert pa.Table.equals(read_table(tmp_path, "stage_runs"), row)


def test_an_object_store_partition_is_merged_too(tmp_path: Path) -> None:
    root = open_warehouse(f"memory://merge-{uuid.uuid4().hex}", tmp_path / "state")
    assert isinstance(root, RemoteWarehouse)
    for i in range(5):
        _record(root, i)
    assert merge_partition(root, "stage_runs", VALUES, above=3) == 5
    assert len(table_files(root, "stage_runs")) == 1
    assert sorted(read_table(root, "stage_runs")["n_rows"].to_pylist()) == list(range(5))
