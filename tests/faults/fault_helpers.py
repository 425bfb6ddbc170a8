"""Shared parts of the fault suite: a small real log, warehouse invariants, and runs in a child
process that a failpoint can SIGKILL.

Runs are forked from a forkserver that imported the flows once (a fresh interpreter costs
seconds of imports per run) and report to the test session's Prefect server, so a killed
child leaves no ephemeral server of its own behind.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import multiprocessing.forkserver
import os
import shutil
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from schemas.tables import TABLES
from tasks.logs.discover import discover_logs
from tasks.logs.fixtures import sevenscenes_to_log
from tasks.warehouse.catalog import connect, refresh_catalog
from tasks.warehouse.failpoints import ENV_VAR
from tasks.warehouse.stages import StageKey, StageSpec, run_stage
from tasks.warehouse.store import read_table

#: One row per key; stage_runs is an append-only log and has none.
TABLE_KEYS: dict[str, tuple[str, ...]] = {
    "frames": ("env_id", "log_id", "frame_idx"),
    "scans": ("env_id", "log_id", "scan_idx"),
    "poses": ("env_id", "log_id", "frame_idx"),
    "deblurred": ("env_id", "log_id", "deblur", "frame_idx"),
    "segments": ("env_id", "log_id", "deblur", "frame_idx"),
    "instances": ("env_id", "map_version", "instance_id"),
    "voxels": ("env_id", "map_version", "log_id", "layer", "ix", "iy", "iz", "instance_id"),
    "instance_matches": ("env_id", "map_version", "instance_id", "previous_instance_id"),
    "crops": ("env_id", "map_version", "log_id", "crop_id"),
    "photos": ("env_id", "photo_id"),
    "photo_links": ("env_id", "map_version", "object_name"),
    "models": ("env_id", "model_version"),
    "embeddings": ("env_id", "model_version", "map_version", "item_kind", "item_id"),
    "photo_framing": ("env_id", "map_version", "photo_id"),
    "eval_runs": ("env_id", "run_id"),
    "eval_ranks": ("env_id", "run_id", "query_id"),
    "eval_results": ("env_id", "run_id"),
}
#: Columns that record when, how fast or under which checkout something ran, not what it
#: computed (the stage fingerprints already cover the code each stage depends on).
VOLATILE = {"created_ns", "added_ns", "wall_s", "started_ns", "finished_ns", "code_version"}
CHILD_TIMEOUT_S = 420


def keyed_tables() -> list[str]:
    return [name for name in TABLES if name != "stage_runs"]


def key_of(table: str) -> tuple[str, ...]:
    """The row key; a table this suite does not know yet is keyed by all its columns."""
    return TABLE_KEYS.get(table) or tuple(f.name for f in TABLES[table].schema)


def duplicate_keys(root: Path) -> dict[str, int]:
    """Table -> number of keys held by more than one row, read through the DuckDB views."""
    refresh_catalog(root)
    con = connect(root)
    try:
        out = {}
        for table in keyed_tables():
            cols = ", ".join(key_of(table))
            row = con.execute(
                f"SELECT count(*) FROM (SELECT {cols} FROM {table} GROUP BY ALL "
                "HAVING count(*) > 1)"
            ).fetchone()
            assert row is not None
            if row[0]:
                out[table] = int(row[0])
        return out
    finally:
        con.close()


def readers_agree(root: Path) -> dict[str, int]:
    """Row count per table, asserting that the DuckDB views and read_table see the same rows
    (a half-written file matched by the views' glob would fail to read)."""
    refresh_catalog(root)
    con = connect(root)
    try:
        counts = {}
        for table in TABLES:
            row = con.execute(f"SELECT count(*) FROM {table}").fetchone()
            assert row is not None
            assert row[0] == read_table(root, table).num_rows, table
            counts[table] = int(row[0])
        return counts
    finally:
        con.close()


def stray_files(root: Path) -> list[str]:
    """Files under tables/ that readers would pick up but are not finished partition files."""
    tables = root / "tables"
    return sorted(
        str(p.relative_to(root))
        for p in tables.rglob("*")
        if p.is_file() and not p.name.startswith(".")
        and not (p.name.startswith("part-") and p.suffix == ".parquet")
    ) if tables.is_dir() else []


def replaced_partitions_with_several_files(root: Path) -> list[str]:
    """Partitions (other than the append-only stage_runs) holding more than one part file."""
    out = []
    for table in keyed_tables():
        d = root / "tables" / table
        dirs = {p.parent for p in d.rglob("part-*.parquet")} if d.is_dir() else set()
        out += [str(p.relative_to(root)) for p in sorted(dirs) if len(list(p.glob("part-*"))) > 1]
    return out


def _content_hash(table: pa.Table, keys: tuple[str, ...]) -> str:
    keep = [c for c in table.column_names if c not in VOLATILE]
    t = table.select(keep).sort_by([(k, "ascending") for k in keys if k in keep])
    t = t.replace_schema_metadata(None).combine_chunks()
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, t.schema) as writer:
        writer.write_table(t)
    return hashlib.sha256(sink.getvalue().to_pybytes()).hexdigest()


def warehouse_digest(root: Path) -> dict[str, list[tuple[str, str, int, str]]]:
    """Table -> (partition, fingerprint, rows, content hash) per part file.  Equal digests
    mean the same partitions, made by the same stage fingerprints, holding the same rows."""
    out: dict[str, list[tuple[str, str, int, str]]] = {}
    for table in keyed_tables():
        d = root / "tables" / table
        parts = []
        for f in sorted(d.rglob("part-*.parquet")) if d.is_dir() else []:
            pf = pq.read_table(f)
            fp = (pf.schema.metadata or {}).get(b"bridgenav.fingerprint", b"").decode()
            parts.append((str(f.parent.relative_to(d)), fp, pf.num_rows,
                          _content_hash(pf, key_of(table))))
        out[table] = parts
    return out


def stage_statuses(root: Path) -> list[tuple[str, str]]:
    runs = read_table(root, "stage_runs", columns=["stage", "status", "finished_ns"])
    rows = sorted(runs.to_pylist(), key=lambda r: r["finished_ns"])
    return [(r["stage"], r["status"]) for r in rows]


def prefect_api() -> str:
    """The API URL children report to: $PREFECT_API_URL, else this test session's ephemeral
    Prefect server (started here if no test has started it yet)."""
    from prefect.server.api.server import SubprocessASGIServer
    from prefect.settings import PREFECT_API_URL

    configured = PREFECT_API_URL.value()
    if configured:
        return str(configured)
    server = SubprocessASGIServer()  # one per process: the one Prefect's own client uses
    server.start()
    return str(server.api_url)


TINY_TRAINING = {"epochs": 1, "input_size": 64, "augment_copies": 1}


def kitchen_logs(out_dir: Path, src: Path, n_frames: int) -> Path:
    """A folder holding one small real log (7-Scenes frames as a ROS1 bag) and its manifest."""
    out_dir.mkdir(parents=True)
    sevenscenes_to_log(src, out_dir / "kitchen.bag", "ros1", with_tf=True, n_frames=n_frames,
                       compressed=True)
    (out_dir / "manifest.csv").write_text("path,robot_id,env_id,log_id\n"
                                          "kitchen.bag,robot1,kitchen,kitchen\n")
    return out_dir


def run_pipeline(warehouse: Path, logs_dir: Path) -> None:
    """`bridgenav run --deblur classical` through the Python API."""
    from flows.run import run_flow

    run_flow(warehouse=warehouse, logs=discover_logs(logs_dir), deblur="classical",
             progress=False)


def run_nightly(warehouse: Path, logs_dir: Path, photos_dir: Path, links_csv: Path) -> None:
    """`bridgenav nightly` through the Python API: a one-epoch CrossIA, evaluated."""
    from flows.nightly import nightly_flow

    nightly_flow(warehouse=warehouse, logs_dir=logs_dir, photos_dir=photos_dir,
                 links_csv=links_csv, train_overrides=TINY_TRAINING,
                 evaluate_methods=("crossia",), deblur="classical", progress=False)


_CTX = multiprocessing.get_context("forkserver")


def _child(api: str | None, failpoint: str | None, error_file: str,
           fn: Callable[..., Any], kwargs: dict[str, Any]) -> None:
    import torch

    torch.set_num_threads(1)  # the same arithmetic in every run (and two OpenMP threads thrash)
    if failpoint is not None:
        os.environ[ENV_VAR] = failpoint
    try:
        if api is None:
            fn(**kwargs)
        else:
            from prefect.settings import PREFECT_API_URL, temporary_settings

            with temporary_settings(updates={PREFECT_API_URL: api}):
                fn(**kwargs)
    except BaseException:
        Path(error_file).write_text(traceback.format_exc())
        raise


def start_forkserver() -> None:
    """Start the forkserver now (it imports the flows once, which takes a while) so that its
    imports overlap with other set-up; the first child otherwise waits for them."""
    _CTX.set_forkserver_preload(["fault_helpers", "flows.run", "flows.nightly"])
    multiprocessing.forkserver.ensure_running()


def run_child(fn: Callable[..., Any], *, error_dir: Path, api: str | None = None,
              failpoint: str | None = None, **kwargs: Any) -> int:
    """Run ``fn(**kwargs)`` in a fresh child process (armed at ``failpoint``); its exit code,
    negative for the signal that ended it.  A failure's traceback is in the assertion."""
    start_forkserver()
    error_dir.mkdir(parents=True, exist_ok=True)
    error_file = error_dir / f"child-{time.monotonic_ns()}.txt"
    p = _CTX.Process(target=_child, args=(api, failpoint, str(error_file), fn, kwargs))
    p.start()
    p.join(CHILD_TIMEOUT_S)
    if p.exitcode is None:
        p.kill()
        p.join()
        raise AssertionError(f"child running {fn.__name__} did not finish in {CHILD_TIMEOUT_S} s")
    code = int(p.exitcode)
    if code > 0:
        detail = error_file.read_text() if error_file.exists() else "(no traceback)"
        raise AssertionError(f"child running {fn.__name__} failed ({code}):\n{detail}")
    return code


TOY_STAGE = StageSpec("toy", ("tasks/warehouse",), ("poses",))


def _toy_poses(n: int, fp: str) -> pa.Table:
    return pa.table({
        "robot_id": ["robot"] * n, "env_id": ["home"] * n, "log_id": ["log"] * n,
        "frame_idx": list(range(n)), "stamp_ns": list(range(n)),
        **{c: [0.0] * n for c in ("x", "y", "z", "qx", "qy", "qz")}, "qw": [1.0] * n,
        "source": ["tf"] * n, "fingerprint": [fp] * n,
    })


def toy_stage(warehouse: Path, version: int) -> None:
    """A one-table stage whose rows depend on ``version``."""
    run_stage(warehouse, TOY_STAGE, StageKey("home", "robot", "log"), inputs={},
              params={"version": version}, seed=None,
              compute=lambda fp: ({"poses": _toy_poses(3 + version, fp)}, {}))


def copy_warehouse(src: Path, dst: Path) -> Path:
    """A copy of a warehouse's data (tables, models, runs), without its catalog or Prefect state."""
    skip = shutil.ignore_patterns(".prefect", "*.duckdb*", ".writer.lock")
    shutil.copytree(src, dst, ignore=skip)
    return dst
