"""Prefect task: fuse an environment's segmented logs into a versioned instance map."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.logs.manifest import LogEntry
from tasks.mapping.build import LogForMap, build_map
from tasks.mapping.config import MapConfig
from tasks.mapping.persist import map_tables
from tasks.stage_specs import MAP
from tasks.warehouse.stages import StageKey, run_stage, stage_fingerprint
from tasks.warehouse.store import read_partition


def map_version_for(fingerprint: str) -> str:
    return f"map-{fingerprint[:12]}"


@task(name="build-map", cache_policy=NO_CACHE)
def map_task(
    warehouse: Path,
    env_id: str,
    logs: list[LogEntry],
    inputs: dict[str, str],
    deblur: str,
    params: dict[str, Any],
    force: bool,
    progress: bool,
) -> dict[str, Any]:
    config = MapConfig(**params)
    dumped = {**config.model_dump(mode="json"), "deblur": deblur}
    version = map_version_for(stage_fingerprint(MAP, inputs, dumped, None))
    values = {"env_id": env_id, "map_version": version}

    def compute(fp: str) -> tuple[dict[str, pa.Table], dict[str, Any]]:
        parts = []
        for e in logs:
            keys = {"env_id": env_id, "log_id": e.log_id, "deblur": deblur}
            parts.append(
                LogForMap(
                    e.log_id,
                    read_partition(warehouse, "frames", keys),
                    read_partition(warehouse, "poses", keys),
                    read_partition(warehouse, "segments", keys),
                )
            )
        m = build_map(parts, config, progress=progress)
        voxels, instances = map_tables(m, env_id, version, fp)
        return {"voxels": voxels, "instances": instances}, {"instances": instances.num_rows}

    outcome = run_stage(
        warehouse,
        MAP,
        StageKey(env_id),
        inputs=inputs,
        params=dumped,
        seed=None,
        compute=compute,
        force=force,
        partition=values,
    )
    return outcome.summary(map_version=version)
