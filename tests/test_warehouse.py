"""Warehouse writes are validated, atomic, replace cleanly, and show up as DuckDB views."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from schemas import TABLES, validate
from schemas.tables import SchemaError
from tasks.warehouse.catalog import connect, refresh_catalog
from tasks.warehouse.fingerprint import fingerprint_json, source_fingerprint
from tasks.warehouse.stages import StageKey, StageSpec, run_stage
from tasks.warehouse.store import (
    STALE_TEMP_S,
    partition_dir,
    partition_fingerprint,
    read_partition,
    write_partition,
)


def _poses(log_id: str, n: int, x: float = 0.0) -> pa.Table:
    return pa.table(
        {
            "robot_id": ["r1"] * n,
            "env_id": ["home"] * n,
            "log_id": [log_id] * n,
            "frame_idx": list(range(n)),
            "stamp_ns": [i * 1_000_000 for i in range(n)],
            "x": [x] * n,
            "y": [0.0] * n,
            "z": [0.0] * n,
            "qx": [0.0] * n,
            "qy": [0.0] * n,
            "qz": [0.0] * n,
            "qw": [1.0] * n,
            "source": ["tf"] * n,
            "fingerprint": ["fp"] * n,
        }
    )


def test_every_required_table_has_a_versioned_schema_with_fleet_keys() -> None:
    required = {
        "frames",
        "poses",
        "instances",
        "voxels",
        "crops",
        "photos",
        "photo_links",
        "models",
        "embeddings",
        "eval_runs",
        "eval_ranks",
        "eval_results",
        "stage_runs",
    }
    assert required <= set(TABLES)
    for spec in TABLES.values():
        names = spec.schema.names
        assert {"robot_id", "env_id", "fingerprint"} <= set(names), spec.name
        assert spec.version >= 1
        assert spec.arrow_schema.metadata[b"bridgenav.table"] == spec.name.encode()
        for f in spec.schema:
            if "stamp" in f.name or f.name.endswith("_ns"):
                assert f.type == pa.int64(), (spec.name, f.name)


def test_validate_names_the_bad_column() -> None:
    t = _poses("a", 2).drop_columns(["qw"])
    with pytest.raises(SchemaError, match="qw"):
        validate("poses", t)
    bad = _poses("a", 2).set_column(5, "x", pa.array(["no", "no"]))
    with pytest.raises(SchemaError, match="column x"):
        validate("poses", bad)
    nulls = _poses("a", 2).set_column(0, "robot_id", pa.array([None, "r"], pa.string()))
    with pytest.raises(SchemaError, match="robot_id has 1 nulls"):
        validate("poses", nulls)


def test_write_replace_and_read_back(tmp_path: Path) -> None:
    write_partition(tmp_path, "poses", _poses("a", 3), "f" * 64)
    write_partition(tmp_path, "poses", _poses("a", 5, x=1.0), "e" * 64)
    d = partition_dir(tmp_path, "poses", {"env_id": "home", "log_id": "a"})
    files = sorted(d.iterdir())
    assert [f.name for f in files] == ["part-eeeeeeeeeeeeeeee.parquet"]
    back = read_partition(tmp_path, "poses", {"env_id": "home", "log_id": "a"})
    assert back.num_rows == 5 and back.column("x").to_pylist() == [1.0] * 5
    assert partition_fingerprint(tmp_path, "poses", {"env_id": "home", "log_id": "a"}) == "e" * 64
    meta = pq.read_schema(files[0]).metadata
    assert meta[b"bridgenav.schema_version"] == b"1"


def test_a_partition_reads_back_only_the_columns_asked_for(tmp_path: Path) -> None:
    write_partition(tmp_path, "poses", _poses("a", 4, x=2.0), "f" * 64)
    values = {"env_id": "home", "log_id": "a"}
    back = read_partition(tmp_path, "poses", values, ["x", "frame_idx"])
    assert back.column_names == ["x", "frame_idx"] and back.column("x").to_pylist() == [2.0] * 4
    assert back.schema.field("frame_idx").type == TABLES["poses"].arrow_schema.field(
        "frame_idx"
    ).type
    empty = read_partition(tmp_path, "poses", {"env_id": "home", "log_id": "b"}, ["x"])
    assert empty.num_rows == 0 and empty.column_names == ["x"]


def test_partition_keys_cannot_escape_the_warehouse(tmp_path: Path) -> None:
    d = partition_dir(tmp_path, "poses", {"env_id": "../../etc", "log_id": ".."})
    assert d.resolve().is_relative_to(tmp_path.resolve())


def test_catalog_views_exist_for_every_table_even_when_empty(tmp_path: Path) -> None:
    write_partition(tmp_path, "poses", _poses("a", 3), "a" * 64)
    write_partition(tmp_path, "poses", _poses("b", 4), "b" * 64)
    refresh_catalog(tmp_path)
    con = connect(tmp_path)
    try:
        assert con.execute("SELECT count(*) FROM poses").fetchone() == (7,)
        assert con.execute("SELECT count(*) FROM crops").fetchone() == (0,)
        views = {r[0] for r in con.execute("SELECT view_name FROM duckdb_views()").fetchall()}
        assert set(TABLES) <= views
        t = con.execute("SELECT typeof(stamp_ns) FROM poses LIMIT 1").fetchone()
        assert t == ("BIGINT",)
    finally:
        con.close()


def test_view_reads_a_column_older_files_lack_as_null(tmp_path: Path) -> None:
    """Files written before a schema version added a column keep the view working."""
    write_partition(tmp_path, "poses", _poses("a", 2), "a" * 64)
    old = partition_dir(tmp_path, "poses", {"env_id": "home", "log_id": "b"})
    old.mkdir(parents=True)
    pq.write_table(_poses("b", 3).drop_columns(["source"]), old / "part-old.parquet")
    refresh_catalog(tmp_path)
    con = connect(tmp_path)
    try:
        rows = con.execute("SELECT log_id, source FROM poses ORDER BY log_id, frame_idx").fetchall()
        assert rows == [("a", "tf"), ("a", "tf"), ("b", None), ("b", None), ("b", None)]
    finally:
        con.close()
    (partition_dir(tmp_path, "poses", {"env_id": "home", "log_id": "a"})).joinpath(
        "part-" + "a" * 16 + ".parquet"
    ).unlink()
    refresh_catalog(tmp_path)  # now no file has the column at all
    con = connect(tmp_path)
    try:
        assert con.execute("SELECT count(*), count(source) FROM poses").fetchone() == (3, 0)
    finally:
        con.close()


def test_a_killed_write_leaves_no_visible_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_partition(tmp_path, "poses", _poses("a", 3), "a" * 64)

    def boom(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr("tasks.warehouse.store.os.replace", boom)
    with pytest.raises(KeyboardInterrupt):
        write_partition(tmp_path, "poses", _poses("a", 9), "b" * 64)
    d = partition_dir(tmp_path, "poses", {"env_id": "home", "log_id": "a"})
    assert sorted(p.name for p in d.iterdir()) == ["part-aaaaaaaaaaaaaaaa.parquet"]
    assert read_partition(tmp_path, "poses", {"env_id": "home", "log_id": "a"}).num_rows == 3


def test_temp_files_of_killed_writers_are_removed_by_the_next_write(tmp_path: Path) -> None:
    write_partition(tmp_path, "poses", _poses("a", 3), "a" * 64)
    d = partition_dir(tmp_path, "poses", {"env_id": "home", "log_id": "a"})
    stale, live = d / ".part-old.parquet.1.tmp", d / ".part-new.parquet.2.tmp"
    stale.write_bytes(b"half a file")
    live.write_bytes(b"being written")
    past = time.time() - STALE_TEMP_S - 60
    os.utime(stale, (past, past))
    write_partition(tmp_path, "poses", _poses("a", 4), "b" * 64)
    assert sorted(p.name for p in d.iterdir()) == [live.name, "part-bbbbbbbbbbbbbbbb.parquet"]


def test_run_stage_caches_on_fingerprint(tmp_path: Path) -> None:
    spec = StageSpec("toy", ("tasks/warehouse",), ("poses",))
    key = StageKey("home", "r1", "a")
    calls: list[str] = []

    def compute(fp: str) -> tuple[dict[str, pa.Table], dict[str, int]]:
        calls.append(fp)
        return {"poses": _poses("a", 2)}, {"n": 2}

    first = run_stage(
        tmp_path, spec, key, inputs={"x": "1"}, params={"p": 1}, seed=0, compute=compute
    )
    again = run_stage(
        tmp_path, spec, key, inputs={"x": "1"}, params={"p": 1}, seed=0, compute=compute
    )
    changed = run_stage(
        tmp_path, spec, key, inputs={"x": "1"}, params={"p": 2}, seed=0, compute=compute
    )
    assert (first.cached, again.cached, changed.cached) == (False, True, False)
    assert len(calls) == 2 and first.fingerprint != changed.fingerprint
    refresh_catalog(tmp_path)
    con = connect(tmp_path)
    try:
        rows = con.execute("SELECT status FROM stage_runs ORDER BY started_ns").fetchall()
    finally:
        con.close()
    assert [r[0] for r in rows] == ["done", "cached", "done"]


def test_fingerprints_ignore_key_order_but_not_values() -> None:
    assert fingerprint_json({"a": 1, "b": [1, 2]}) == fingerprint_json({"b": [1, 2], "a": 1})
    assert fingerprint_json({"a": 1}) != fingerprint_json({"a": 2})
    assert len(source_fingerprint("tasks/warehouse")) == 16
