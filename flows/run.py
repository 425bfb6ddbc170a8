"""Flow ``run``: logs from raw to crops (ingest, poses, deblur, segment, map, crops)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import flow

from tasks.crops.task import crops_task
from tasks.deblur.task import deblur_task, train_deblur_task
from tasks.ingest.task import ingest_task
from tasks.logs.manifest import LogEntry
from tasks.mapping.task import map_task
from tasks.poses.task import poses_task
from tasks.segment.task import segment_task
from tasks.stage_specs import PIPELINE_ORDER
from tasks.warehouse.catalog import refresh_catalog


def forced(stage: str, force_from: str | None) -> bool:
    """`--force STAGE` recomputes that stage and everything after it."""
    if force_from is None:
        return False
    if force_from not in PIPELINE_ORDER:
        raise ValueError(f"unknown stage {force_from!r}; stages: {', '.join(PIPELINE_ORDER)}")
    return PIPELINE_ORDER.index(stage) >= PIPELINE_ORDER.index(force_from)


@flow(name="run")
def run_flow(
    warehouse: Path,
    logs: list[LogEntry],
    options: dict[str, Any] | None = None,
    pose_method: str = "auto",
    deblur: str = "none",
    segment_params: dict[str, Any] | None = None,
    map_params: dict[str, Any] | None = None,
    crop_params: dict[str, Any] | None = None,
    force_from: str | None = None,
    seed: int = 0,
    progress: bool = True,
) -> dict[str, Any]:
    summary: dict[str, Any] = {"logs": {}, "maps": {}}
    try:
        per_log: dict[str, dict[str, Any]] = {}
        for e in logs:
            ing = ingest_task(warehouse, e, options or {}, forced("ingest", force_from), progress)
            pos = poses_task(
                warehouse, e, ing["fingerprint"], pose_method, forced("poses", force_from), progress
            )
            per_log[e.log_id] = {"entry": e, "ingest": ing, "poses": pos}
        for env_id in sorted({e.env_id for e in logs}):
            env_logs = [e for e in logs if e.env_id == env_id]
            summary["maps"][env_id] = _perceive_env(
                warehouse,
                env_id,
                env_logs,
                per_log,
                deblur,
                segment_params or {},
                map_params or {},
                crop_params or {},
                force_from,
                seed,
                progress,
            )
        summary["logs"] = {
            k: {s: v for s, v in d.items() if s != "entry"} for k, d in per_log.items()
        }
    finally:
        refresh_catalog(warehouse)
    return summary


def _perceive_env(
    warehouse: Path,
    env_id: str,
    logs: list[LogEntry],
    per_log: dict[str, dict[str, Any]],
    deblur: str,
    segment_params: dict[str, Any],
    map_params: dict[str, Any],
    crop_params: dict[str, Any],
    force_from: str | None,
    seed: int,
    progress: bool,
) -> dict[str, Any]:
    model = None
    if deblur == "learned":
        fps = {e.log_id: per_log[e.log_id]["ingest"]["fingerprint"] for e in logs}
        model = train_deblur_task(warehouse, env_id, logs, fps, seed, progress)
    map_inputs: dict[str, str] = {}
    for e in logs:
        d = per_log[e.log_id]
        base = {"frames": d["ingest"]["fingerprint"], "poses": d["poses"]["fingerprint"]}
        if deblur != "none":
            d["deblur"] = deblur_task(
                warehouse, e, base["frames"], deblur, model, forced("deblur", force_from), progress
            )
            base["deblurred"] = d["deblur"]["fingerprint"]
        d["segment"] = segment_task(
            warehouse, e, base, deblur, segment_params, forced("segment", force_from), progress
        )
        d["inputs"] = base
        map_inputs[e.log_id] = d["segment"]["fingerprint"] + ":" + base["poses"]
    built = map_task(
        warehouse, env_id, logs, map_inputs, deblur, map_params, forced("map", force_from), progress
    )
    for e in logs:
        d = per_log[e.log_id]
        inputs = {**d.pop("inputs"), "map": built["fingerprint"]}
        d["crops"] = crops_task(
            warehouse,
            e,
            inputs,
            deblur,
            built["map_version"],
            map_params,
            crop_params,
            forced("crops", force_from),
            progress,
        )
    return {"deblur_model": model, **built}
