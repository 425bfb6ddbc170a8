"""Prefect task: segment one log's frames (raw or deblurred) into object candidates."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.logs.manifest import LogEntry
from tasks.segment.config import SegmentConfig
from tasks.segment.log import segment_log
from tasks.stage_specs import SEGMENT
from tasks.warehouse.stages import StageKey, run_stage
from tasks.warehouse.store import read_partition


def deblurred_rgb(warehouse: Path, entry: LogEntry, deblur: str) -> dict[int, bytes] | None:
    if deblur == "none":
        return None
    t = read_partition(
        warehouse, "deblurred", {"env_id": entry.env_id, "log_id": entry.log_id, "deblur": deblur}
    )
    return dict(zip(t["frame_idx"].to_pylist(), t["rgb"].to_pylist(), strict=True))


@task(name="segment-log", cache_policy=NO_CACHE)
def segment_task(
    warehouse: Path,
    entry: LogEntry,
    inputs: dict[str, str],
    deblur: str,
    params: dict[str, Any],
    force: bool,
    progress: bool,
) -> dict[str, Any]:
    config = SegmentConfig(**params)
    values = {"env_id": entry.env_id, "log_id": entry.log_id, "deblur": deblur}

    def compute(fp: str) -> tuple[dict[str, pa.Table], dict[str, Any]]:
        frames = read_partition(warehouse, "frames", values)
        poses = read_partition(warehouse, "poses", values)
        table = segment_log(
            frames,
            poses,
            config,
            fp,
            deblur=deblur,
            rgb_override=deblurred_rgb(warehouse, entry, deblur),
            progress=progress,
        )
        return {"segments": table}, {"segments": int(sum(table["n_segments"].to_pylist()))}

    outcome = run_stage(
        warehouse,
        SEGMENT,
        StageKey(entry.env_id, entry.robot_id, entry.log_id),
        inputs=inputs,
        params=config.model_dump(mode="json"),
        seed=None,
        compute=compute,
        force=force,
        partition=values,
    )
    return outcome.summary()
