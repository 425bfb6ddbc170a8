"""Prefect task: the ingest stage of one log, cached on the log's content and the options."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.ingest import IngestOptions, LogMeta, ingest_log
from tasks.logs.manifest import LogEntry
from tasks.stage_specs import INGEST
from tasks.warehouse.fingerprint import fingerprint_paths
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.stages import StageKey, run_stage


@task(name="ingest-log", cache_policy=NO_CACHE)
def ingest_task(
    warehouse: WarehouseRoot, entry: LogEntry, options: dict[str, Any], force: bool, progress: bool
) -> dict[str, Any]:
    opts = IngestOptions(**options)
    meta = LogMeta(robot_id=entry.robot_id, env_id=entry.env_id, log_id=entry.log_id)
    inputs = {"log": fingerprint_paths([entry.path])}

    def compute(fp: str) -> tuple[dict[str, Any], dict[str, Any]]:
        result = ingest_log(entry.path, meta, opts, fp, progress=progress)
        return {"frames": result.frames, "scans": result.scans}, asdict(result.report)

    outcome = run_stage(
        warehouse,
        INGEST,
        StageKey(entry.env_id, entry.robot_id, entry.log_id),
        inputs=inputs,
        params=_params(opts),
        seed=None,
        compute=compute,
        force=force,
    )
    return outcome.summary()


def _params(opts: IngestOptions) -> dict[str, Any]:
    dump = getattr(opts, "model_dump", None)
    return dict(dump()) if dump is not None else asdict(opts)  # type: ignore[call-overload]
