"""Stage bookkeeping: content-addressed cache checks and the stage_runs audit table.

A stage's fingerprint hashes its input fingerprints, its parameters, its seed and the source of
the code that computes it.  Its output partitions record that fingerprint; when they already
hold it the stage is skipped.  Every execution, computed or cached, appends a stage_runs row.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import pyarrow as pa

from tasks.warehouse.compaction import merge_partition
from tasks.warehouse.failpoints import failpoint
from tasks.warehouse.fingerprint import code_version, fingerprint_json, source_fingerprint
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.store import partition_fingerprint, read_table, write_partition


@dataclass(frozen=True)
class StageKey:
    """Who a stage run belongs to: a log of a robot in an environment, or a whole environment."""

    env_id: str
    robot_id: str | None = None
    log_id: str | None = None


@dataclass(frozen=True)
class StageSpec:
    name: str
    code: tuple[str, ...]  # source paths whose edits invalidate the stage, e.g. "tasks/ingest"
    outputs: tuple[str, ...]  # tables it writes


@dataclass
class StageOutcome:
    stage: str
    fingerprint: str
    cached: bool
    n_rows: int = 0
    wall_s: float = 0.0
    detail: dict[str, Any] = field(default_factory=dict)

    def summary(self, **extra: Any) -> dict[str, Any]:
        """What a task returns to its flow: cache state, size, time and the stage's details."""
        return {"fingerprint": self.fingerprint, "cached": self.cached, "rows": self.n_rows,
                "wall_s": round(self.wall_s, 3), **extra, **self.detail}


def stage_fingerprint(
    spec: StageSpec, inputs: Mapping[str, str], params: Mapping[str, Any], seed: int | None
) -> str:
    return fingerprint_json(
        {
            "stage": spec.name,
            "code": source_fingerprint(*spec.code),
            "inputs": dict(inputs),
            "params": dict(params),
            "seed": seed,
        }
    )


def is_cached(
    root: WarehouseRoot,
    spec: StageSpec,
    partitions: Sequence[Mapping[str, object]],
    fingerprint: str,
) -> bool:
    """True when every output partition already holds rows made from this fingerprint."""
    return all(
        partition_fingerprint(root, table, values) == fingerprint
        for table in spec.outputs
        for values in partitions
    )


def record_stage_run(
    root: WarehouseRoot,
    key: StageKey,
    outcome: StageOutcome,
    params: Mapping[str, Any],
    inputs: Mapping[str, str],
    seed: int | None,
    started_ns: int,
    status: str | None = None,
    partition: Mapping[str, object] | None = None,
) -> None:
    finished = time.time_ns()
    row = {
        "robot_id": [key.robot_id],
        "env_id": [key.env_id],
        "log_id": [key.log_id],
        "stage": [outcome.stage],
        "partition_json": [json.dumps(dict(partition or {}), sort_keys=True, default=str)],
        "params_json": [json.dumps(dict(params), sort_keys=True, default=str)],
        "input_fingerprints_json": [json.dumps(dict(inputs), sort_keys=True)],
        "seed": [seed],
        "code_version": [code_version()],
        "status": [status or ("cached" if outcome.cached else "done")],
        "started_ns": [started_ns],
        "finished_ns": [finished],
        "wall_s": [(finished - started_ns) / 1e9],
        "n_rows": [outcome.n_rows],
        "detail_json": [json.dumps(outcome.detail, sort_keys=True, default=str)],
        "fingerprint": [outcome.fingerprint],
    }
    values = {"env_id": key.env_id, "stage": outcome.stage}
    write_partition(root, "stage_runs", pa.table(row), outcome.fingerprint, replace=False,
                    values=values)
    merge_partition(root, "stage_runs", values)


def run_stage(
    root: WarehouseRoot,
    spec: StageSpec,
    key: StageKey,
    *,
    inputs: Mapping[str, str],
    params: Mapping[str, Any],
    seed: int | None,
    compute: Any,
    force: bool = False,
    partition: Mapping[str, object] | None = None,
) -> StageOutcome:
    """Run ``compute(fingerprint) -> (tables, detail)`` unless its outputs already hold it.

    ``tables`` maps each output table name to the rows of this key's partition, whose key
    values are ``partition`` (default: the key's env_id and log_id).  Outputs are written one
    partition file each (atomically), then the run is recorded in stage_runs.
    """
    started = time.time_ns()
    fp = stage_fingerprint(spec, inputs, params, seed)
    values = (
        dict(partition) if partition is not None else {"env_id": key.env_id, "log_id": key.log_id}
    )
    if not force and is_cached(root, spec, [values], fp):
        outcome = StageOutcome(spec.name, fp, cached=True)
    else:
        tables, detail = compute(fp)
        failpoint(f"stage:{spec.name}:computed")
        meta = {
            "inputs": dict(inputs),
            "params": dict(params),
            "seed": seed,
            "code_version": code_version(),
            "stage": spec.name,
        }
        n_rows = 0
        for name in spec.outputs:
            table = tables[name]
            write_partition(root, name, table, fp, metadata=meta, values=values)
            n_rows += table.num_rows
        outcome = StageOutcome(spec.name, fp, cached=False, n_rows=n_rows, detail=detail)
    outcome.wall_s = (time.time_ns() - started) / 1e9
    record_stage_run(root, key, outcome, params, inputs, seed, started, partition=values)
    return outcome


def last_run_fingerprint(root: WarehouseRoot, env_id: str, stage: str) -> str | None:
    """Fingerprint of the newest successful run of an environment-level stage."""
    runs = read_table(root, "stage_runs", filters=[("env_id", "=", env_id), ("stage", "=", stage)])
    done = [
        r
        for r in runs.select(["status", "finished_ns", "fingerprint"]).to_pylist()
        if r["status"] in ("done", "cached")
    ]
    return max(done, key=lambda r: r["finished_ns"])["fingerprint"] if done else None
